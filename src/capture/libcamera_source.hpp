#pragma once
// libcamera source for CSI cameras (built only when pkg-config finds libcamera; then
// VN_HAVE_LIBCAMERA is defined for users of vn_capture). Same interface as the V4L2 source.
//
// Timestamps: controls::SensorTimestamp of each completed request, the start of exposure of the
// first row (libcamera documents it on CLOCK_BOOTTIME; its pipelines take it from the V4L2
// buffer, CLOCK_MONOTONIC; the two agree unless the machine suspended — a stamp more than 1 s
// from our monotonic clock is flagged in format().warning). Without that metadata the buffer's
// own timestamp is used (kEndOfFrame). Drops come from the buffer sequence numbers.
//
// Tested only by compiling: there is no CSI camera or virtual libcamera pipeline on the build
// machine. The pure parts it shares (FrameSequencer, gray conversions) are unit-tested.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/base.hpp"
#include "core/time.hpp"

namespace vn::capture {

/// Options of a libcamera source.
struct LibcameraOptions {
  std::string camera;                      ///< libcamera camera id; empty = the first camera found
  int width{640};                          ///< requested width [px]
  int height{480};                         ///< requested height [px]
  double fps{30.0};                        ///< requested rate [Hz] (FrameDurationLimits)
  uint32_t buffer_count{4};                ///< requests in flight
  int camera_id{0};                        ///< copied into every Frame
  std::optional<int32_t> exposure_us;      ///< manual exposure [us]; unset = auto exposure
  std::optional<float> analogue_gain;      ///< manual analogue gain; unset = auto
  int64_t reopen_backoff_initial_ms{200};  ///< first retry delay after a disconnect
  int64_t reopen_backoff_max_ms{2000};     ///< retry delay cap
};

/// Ids of the cameras libcamera sees (starts and stops a CameraManager).
Result<std::vector<std::string>> list_libcamera_cameras();

/// A libcamera camera behind the CameraSource interface.
class LibcameraSource final : public CameraSource {
 public:
  explicit LibcameraSource(LibcameraOptions options, const Clock* clock = nullptr);
  ~LibcameraSource() override;

  [[nodiscard]] std::string name() const override;
  Status open() override;
  Result<std::optional<Frame>> next(int timeout_ms) override;
  void close() override;
  [[nodiscard]] NegotiatedFormat format() const override;
  [[nodiscard]] CaptureStats stats() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vn::capture
