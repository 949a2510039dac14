#include "capture/v4l2_device.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>

namespace vn::capture {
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

}  // namespace

std::unique_ptr<V4l2Device> make_system_v4l2_device() {
  return std::make_unique<SystemV4l2Device>();
}

}  // namespace vn::capture
