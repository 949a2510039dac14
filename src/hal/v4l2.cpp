#include "hal/v4l2.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace vn::hal {

namespace {
std::string from_fixed(const uint8_t* bytes, size_t n) {
  size_t len = 0;
  while (len < n && bytes[len] != 0) ++len;
  return std::string(reinterpret_cast<const char*>(bytes), len);
}
}  // namespace

Result<VideoCaps> LinuxVideoDeviceQuery::query_caps(const std::string& host_path) const {
  const int fd = ::open(host_path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    return fail(ErrorCode::kIo, "v4l2: open {}: {}", host_path, std::strerror(errno));
  }
  v4l2_capability cap{};
  int rc = 0;
  do {
    rc = ::ioctl(fd, VIDIOC_QUERYCAP, &cap);
  } while (rc < 0 && errno == EINTR);
  const int err = errno;
  ::close(fd);
  if (rc < 0)
    return fail(ErrorCode::kIo, "v4l2: VIDIOC_QUERYCAP {}: {}", host_path, std::strerror(err));
  VideoCaps caps;
  caps.driver = from_fixed(cap.driver, sizeof(cap.driver));
  caps.card = from_fixed(cap.card, sizeof(cap.card));
  caps.bus_info = from_fixed(cap.bus_info, sizeof(cap.bus_info));
  caps.capabilities =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  return caps;
}

Result<VideoCaps> FakeVideoDeviceQuery::query_caps(const std::string& host_path) const {
  auto it = caps_.find(host_path);
  if (it == caps_.end()) {
    return fail(ErrorCode::kIo, "v4l2: VIDIOC_QUERYCAP {}: Inappropriate ioctl for device",
                host_path);
  }
  return it->second;
}

}  // namespace vn::hal

static_assert(vn::hal::kCapVideoCapture == V4L2_CAP_VIDEO_CAPTURE);
static_assert(vn::hal::kCapVideoCaptureMplane == V4L2_CAP_VIDEO_CAPTURE_MPLANE);
static_assert(vn::hal::kCapMetaCapture == V4L2_CAP_META_CAPTURE);
static_assert(vn::hal::kCapStreaming == V4L2_CAP_STREAMING);
