#pragma once
// V4L2 camera source (USB/UVC and any capture node with mmap streaming): negotiates GREY, YUYV
// or MJPEG, streams through a small mmap buffer queue, stamps frames from the driver's monotonic
// buffer timestamps, counts drops from buffer sequence numbers and survives unplug/replug.
//
// Timestamps: with V4L2_BUF_FLAG_TSTAMP_SRC_SOE the buffer stamp is the start of exposure and is
// used as is (uvcvideo sets it). Otherwise (end of frame, many CSI bridges) the source subtracts
// the exposure time when it set a manual exposure itself, plus V4l2Options::eof_readout_ns, and
// reports kEndOfFrameCorrected; with neither known the stamp is kEndOfFrame (late by exposure +
// readout; the camera-IMU timeshift calibration absorbs a constant part). A driver without
// monotonic stamps gets our clock at dequeue (kDequeueTime, with a warning).

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/base.hpp"
#include "capture/convert.hpp"
#include "core/time.hpp"
#include "hal/v4l2.hpp"

namespace vn::capture {

/// Options of a V4L2 source.
struct V4l2Options {
  std::string device{"/dev/video0"};  ///< device node
  int width{640};                     ///< requested width [px]; the driver may pick another
  int height{480};                    ///< requested height [px]
  double fps{30.0};                   ///< requested frame rate [Hz]
  std::vector<PixelFormat> formats{PixelFormat::kGrey, PixelFormat::kYuyv,
                                   PixelFormat::kMjpeg};  ///< preference order (cheapest first)
  uint32_t buffer_count{4};               ///< mmap buffers: few keeps latency low, 2 is the minimum
  int camera_id{0};                       ///< copied into every Frame
  std::optional<int32_t> exposure_100us;  ///< manual exposure [100 us units]; unset = camera auto
  std::optional<int32_t> gain;            ///< manual gain (device units); unset = leave as is
  int64_t eof_readout_ns{0};  ///< extra end-of-frame → start-of-exposure correction [ns]
  int64_t reopen_backoff_initial_ms{100};  ///< first retry delay after the device is lost
  int64_t reopen_backoff_max_ms{2000};     ///< retry delay cap (doubles up to this)
};

/// What QUERYCAP and ENUM_FMT say about a node.
struct V4l2Probe {
  std::string driver;                ///< e.g. "uvcvideo"
  std::string card;                  ///< e.g. "HD USB Camera"
  std::string bus_info;              ///< e.g. "usb-0000:01:00.0-1.2"
  uint32_t device_caps{0};           ///< V4L2_CAP_* of this node
  bool video_capture{false};         ///< single-planar capture supported
  bool streaming{false};             ///< mmap/userptr streaming supported
  std::vector<std::string> fourccs;  ///< capture formats offered, in driver order
};

/// Opens `path`, runs QUERYCAP + ENUM_FMT, closes it again.
Result<V4l2Probe> probe_v4l2(hal::V4l2Device& device, const std::string& path);

/// Four-character code as text ("YUYV"); non-printable bytes become '?'.
std::string fourcc_to_string(uint32_t fourcc);

/// One V4L2 capture node behind the CameraSource interface.
class V4l2Source final : public CameraSource {
 public:
  /// Sleeps for the given ns; injected so tests with a FakeClock do not wait.
  using Sleeper = std::function<void(int64_t)>;

  /// `device` defaults to the real syscalls; `clock` stamps drivers without monotonic stamps
  /// and paces reopen attempts.
  explicit V4l2Source(V4l2Options options, std::unique_ptr<hal::V4l2Device> device = nullptr,
                      const Clock* clock = nullptr, Sleeper sleeper = {});
  ~V4l2Source() override;

  [[nodiscard]] std::string name() const override;
  Status open() override;
  Result<std::optional<Frame>> next(int timeout_ms) override;
  void close() override;
  [[nodiscard]] NegotiatedFormat format() const override { return format_; }
  [[nodiscard]] CaptureStats stats() const override;

  /// True while the device is open and streaming (false between an unplug and the reopen).
  [[nodiscard]] bool streaming() const { return fd_ >= 0; }
  /// Sets a V4L2 control after checking it exists, is enabled and `value` is in its range.
  Status set_control(uint32_t id, int32_t value);
  /// Reads a V4L2 control.
  Result<int32_t> get_control(uint32_t id);
  /// Manual exposure in 100 us units (switches auto exposure to manual); remembered across
  /// reopens and used to correct end-of-frame stamps.
  Status set_exposure_100us(int32_t exposure);
  /// Manual gain; remembered across reopens.
  Status set_gain(int32_t gain);

 private:
  struct Buffer {
    void* data{nullptr};
    size_t length{0};
  };
  Status open_device();
  Status negotiate();
  Status apply_controls();
  Status start_streaming();
  void teardown();
  void on_lost(const char* what, int error);
  Result<std::optional<Frame>> try_reopen(int timeout_ms);
  Result<cv::Mat> convert(const Buffer& buffer, size_t bytesused);

  V4l2Options options_;
  std::unique_ptr<hal::V4l2Device> device_;
  const Clock* clock_;
  Sleeper sleeper_;
  int fd_{-1};
  bool opened_once_{false};  // open() succeeded at least once; later losses are reopened
  bool lost_{false};
  int64_t next_retry_ns_{0};
  int64_t backoff_ms_{0};
  std::vector<Buffer> buffers_;
  uint32_t pixfmt_{0};
  int stride_{0};
  std::optional<int64_t> exposure_ns_;  // known exposure (we set it manually)
  NegotiatedFormat format_;
  FrameSequencer sequencer_;
  JpegGrayDecoder jpeg_;
  CaptureStats stats_;
};

}  // namespace vn::capture
