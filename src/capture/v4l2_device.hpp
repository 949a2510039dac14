#pragma once
// The OS seam of the V4L2 source: every open/ioctl/mmap/poll/close goes through V4l2Device so
// tests drive the source with a fake device (tests/unit/capture/fake_v4l2.hpp). Kept inside
// capture/ for now; autodetect's QUERYCAP enumeration can share it later.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace vn::capture {

/// Thin virtual wrapper over the syscalls V4L2 capture needs. Errors are returned as negative
/// errno values (never via the global errno), so fakes stay simple and thread-safe.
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

}  // namespace vn::capture
