#pragma once
// The V4L2 seam: just the queries autodetect needs (VIDIOC_QUERYCAP), behind an interface so
// tests answer them without a kernel driver.

#include <cstdint>
#include <map>
#include <string>

#include "core/result.hpp"

namespace vn::hal {

/// What VIDIOC_QUERYCAP says about a video node.
struct VideoCaps {
  std::string driver;        ///< kernel driver ("uvcvideo", "unicam", "rkisp1", "bcm2835-isp")
  std::string card;          ///< device name ("HD Webcam C270")
  std::string bus_info;      ///< "usb-0000:01:00.0-1.2", "platform:fe801000.csi"
  uint32_t capabilities{0};  ///< the node's own caps (device_caps when V4L2_CAP_DEVICE_CAPS)
};

/// Capability bits autodetect looks at (same values as linux/videodev2.h).
inline constexpr uint32_t kCapVideoCapture = 0x00000001;
inline constexpr uint32_t kCapVideoCaptureMplane = 0x00001000;
inline constexpr uint32_t kCapMetaCapture = 0x00800000;
inline constexpr uint32_t kCapStreaming = 0x04000000;

/// Asks a video node what it is.
class VideoDeviceQuery {
 public:
  virtual ~VideoDeviceQuery() = default;
  /// VIDIOC_QUERYCAP on `host_path` (already resolved through the DeviceTree).
  [[nodiscard]] virtual Result<VideoCaps> query_caps(const std::string& host_path) const = 0;
};

/// The real ioctl, opening the node non-blocking and closing it again.
class LinuxVideoDeviceQuery final : public VideoDeviceQuery {
 public:
  [[nodiscard]] Result<VideoCaps> query_caps(const std::string& host_path) const override;
};

/// Canned answers keyed by host path; unknown paths answer kIo like a node with no driver.
class FakeVideoDeviceQuery final : public VideoDeviceQuery {
 public:
  /// Registers the answer for a path.
  void set(const std::string& host_path, VideoCaps caps) { caps_[host_path] = std::move(caps); }
  [[nodiscard]] Result<VideoCaps> query_caps(const std::string& host_path) const override;

 private:
  std::map<std::string, VideoCaps> caps_;
};

}  // namespace vn::hal
