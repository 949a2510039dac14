#include "hal/v4l2.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace vn::hal {
namespace {

class SystemV4l2Device final : public V4l2Device {
 public:
  int open(const std::string& path) override {
    const int fd = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    return fd >= 0 ? fd : -errno;
  }
  int close(int fd) override { return ::close(fd) == 0 ? 0 : -errno; }
  int ioctl(int fd, unsigned long request, void* arg) override {
    for (;;) {
      if (::ioctl(fd, request, arg) == 0) return 0;
      if (errno != EINTR) return -errno;
    }
  }
  void* mmap(int fd, size_t length, int64_t offset, int* error) override {
    void* p =
        ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, static_cast<off_t>(offset));
    if (p == MAP_FAILED) {  // NOLINT(cppcoreguidelines-pro-type-cstyle-cast): libc macro
      if (error != nullptr) *error = -errno;
      return nullptr;
    }
    return p;
  }
  int munmap(void* address, size_t length) override {
    return ::munmap(address, length) == 0 ? 0 : -errno;
  }
  int poll(int fd, int timeout_ms) override {
    pollfd p{fd, POLLIN | POLLPRI, 0};
    for (;;) {
      const int n = ::poll(&p, 1, timeout_ms);
      if (n >= 0) return n == 0 ? 0 : p.revents;
      if (errno != EINTR) return -errno;
    }
  }
};

std::string from_fixed(const uint8_t* bytes, size_t n) {
  const auto* end = std::find(bytes, bytes + n, uint8_t{0});
  return std::string(bytes, end);
}

}  // namespace

std::unique_ptr<V4l2Device> make_system_v4l2_device() {
  return std::make_unique<SystemV4l2Device>();
}

std::string errno_text(int neg_errno) {
  char buf[128];
  return ::strerror_r(-neg_errno, buf, sizeof buf);
}

Result<VideoCaps> query_caps(V4l2Device& device, int fd, const std::string& path) {
  v4l2_capability cap{};
  if (const int r = device.ioctl(fd, VIDIOC_QUERYCAP, &cap); r != 0) {
    return fail(ErrorCode::kIo, "{}: VIDIOC_QUERYCAP: {}", path, errno_text(r));
  }
  VideoCaps caps;
  caps.driver = from_fixed(cap.driver, sizeof(cap.driver));
  caps.card = from_fixed(cap.card, sizeof(cap.card));
  caps.bus_info = from_fixed(cap.bus_info, sizeof(cap.bus_info));
  caps.capabilities =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  return caps;
}

Result<VideoCaps> query_caps(V4l2Device& device, const std::string& path) {
  const int fd = device.open(path);
  if (fd < 0) {
    return fail(fd == -ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo, "{}: cannot open: {}", path,
                errno_text(fd));
  }
  auto caps = query_caps(device, fd, path);
  (void)device.close(fd);
  return caps;
}

}  // namespace vn::hal

static_assert(vn::hal::kCapVideoCapture == V4L2_CAP_VIDEO_CAPTURE);
static_assert(vn::hal::kCapVideoCaptureMplane == V4L2_CAP_VIDEO_CAPTURE_MPLANE);
static_assert(vn::hal::kCapMetaCapture == V4L2_CAP_META_CAPTURE);
static_assert(vn::hal::kCapStreaming == V4L2_CAP_STREAMING);
