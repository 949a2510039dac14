#pragma once
// The V4L2 seam (DESIGN §2 hal, §8): every open/ioctl/mmap/poll/close on a video node goes
// through V4l2Device, for capture's streaming (capture/v4l2_source) and autodetect's QUERYCAP
// enumeration alike, so tests drive both with one fake device (hal/fake_v4l2.hpp).

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "core/result.hpp"

namespace vn::hal {

/// Thin virtual wrapper over the syscalls V4L2 needs. Errors are returned as negative errno
/// values (never via the global errno), so fakes stay simple and thread-safe.
class V4l2Device {
 public:
  virtual ~V4l2Device() = default;
  /// open(path, O_RDWR | O_NONBLOCK | O_CLOEXEC): fd >= 0, or -errno.
  virtual int open(const std::string& path) = 0;
  /// close(fd): 0 or -errno.
  virtual int close(int fd) = 0;
  /// ioctl(fd, request, arg), retried on EINTR: 0 or -errno.
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;
  /// mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset): address or nullptr
  /// with *error = -errno.
  virtual void* mmap(int fd, size_t length, int64_t offset, int* error) = 0;
  /// munmap: 0 or -errno.
  virtual int munmap(void* address, size_t length) = 0;
  /// poll(fd, POLLIN | POLLPRI, timeout_ms): the revents bits (0 on timeout), or -errno.
  virtual int poll(int fd, int timeout_ms) = 0;
};

/// The real syscalls.
std::unique_ptr<V4l2Device> make_system_v4l2_device();

/// What VIDIOC_QUERYCAP says about a video node.
struct VideoCaps {
  std::string driver;        ///< kernel driver ("uvcvideo", "unicam", "rkisp1", "bcm2835-isp")
  std::string card;          ///< device name ("HD Webcam C270")
  std::string bus_info;      ///< "usb-0000:01:00.0-1.2", "platform:fe801000.csi"
  uint32_t capabilities{0};  ///< the node's own caps (device_caps when V4L2_CAP_DEVICE_CAPS)
};

/// Capability bits capture and autodetect look at (same values as linux/videodev2.h).
inline constexpr uint32_t kCapVideoCapture = 0x00000001;
inline constexpr uint32_t kCapVideoCaptureMplane = 0x00001000;
inline constexpr uint32_t kCapMetaCapture = 0x00800000;
inline constexpr uint32_t kCapStreaming = 0x04000000;

/// VIDIOC_QUERYCAP on an fd already open on `path` (path only names it in errors).
Result<VideoCaps> query_caps(V4l2Device& device, int fd, const std::string& path);

/// Opens `path` (kNotFound when it does not exist, kIo otherwise), runs VIDIOC_QUERYCAP and
/// closes it again.
Result<VideoCaps> query_caps(V4l2Device& device, const std::string& path);

/// Text of a negative errno value (thread-safe strerror_r).
std::string errno_text(int neg_errno);

}  // namespace vn::hal
