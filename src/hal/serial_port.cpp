#include "hal/serial_port.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace vn::hal {

Result<unsigned> baud_constant(int baud) {
  switch (baud) {
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 500000:
      return B500000;
    case 576000:
      return B576000;
    case 921600:
      return B921600;
    case 1000000:
      return B1000000;
    case 1500000:
      return B1500000;
    case 2000000:
      return B2000000;
    case 3000000:
      return B3000000;
    case 4000000:
      return B4000000;
    default:
      return fail(ErrorCode::kInvalidArgument, "serial: unsupported baud rate {}", baud);
  }
}

Result<std::unique_ptr<TermiosSerialPort>> TermiosSerialPort::open(const std::string& path,
                                                                   SerialOptions options) {
  auto speed = baud_constant(options.baud);
  if (!speed) return tl::unexpected(speed.error());
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return fail(err == ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo, "serial: open {}: {}", path,
                std::strerror(err));
  }
  auto close_with = [&](std::string_view step) {
    const int err = errno;
    ::close(fd);
    return fail(ErrorCode::kIo, "serial: {} {}: {}", step, path, std::strerror(err));
  };
  if (options.exclusive && ::ioctl(fd, TIOCEXCL) != 0) return close_with("TIOCEXCL");
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) return close_with("tcgetattr");
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | PARENB | CRTSCTS);
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  // VMIN=0/VTIME=0: read() returns what is there; the wait is done by poll() so the timeout is
  // exact in ms rather than termios' tenths of a second.
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (::cfsetispeed(&tio, *speed) != 0 || ::cfsetospeed(&tio, *speed) != 0) {
    return close_with("cfsetspeed");
  }
  // TCSANOW, not TCSAFLUSH: bytes already waiting are data the caller wants (a listening probe).
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) return close_with("tcsetattr");
  return std::unique_ptr<TermiosSerialPort>(new TermiosSerialPort(fd, path, options.baud));
}

TermiosSerialPort::~TermiosSerialPort() {
  if (fd_ >= 0) ::close(fd_);
}

Result<size_t> TermiosSerialPort::read(std::span<uint8_t> out, int timeout_ms) {
  if (out.empty()) return size_t{0};
  pollfd pfd{fd_, POLLIN, 0};
  int rc = 0;
  do {
    rc = ::poll(&pfd, 1, timeout_ms < 0 ? 0 : timeout_ms);
  } while (rc < 0 && errno == EINTR);
  if (rc < 0) return fail(ErrorCode::kIo, "serial: poll {}: {}", path_, std::strerror(errno));
  if (rc == 0) return size_t{0};
  if ((pfd.revents & POLLIN) == 0 && (pfd.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) {
    return fail(ErrorCode::kIo, "serial: {}: hang-up or error", path_);
  }
  const ssize_t n = ::read(fd_, out.data(), out.size());
  if (n < 0) {
    if (errno == EAGAIN || errno == EINTR) return size_t{0};
    return fail(ErrorCode::kIo, "serial: read {}: {}", path_, std::strerror(errno));
  }
  if (n == 0) return fail(ErrorCode::kIo, "serial: {}: end of file (device gone)", path_);
  return static_cast<size_t>(n);
}

Status TermiosSerialPort::write(std::span<const uint8_t> data, int timeout_ms) {
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd_, data.data() + done, data.size() - done);
    if (n > 0) {
      done += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EINTR) {
      return fail(ErrorCode::kIo, "serial: write {}: {}", path_, std::strerror(errno));
    }
    pollfd pfd{fd_, POLLOUT, 0};
    const int rc = ::poll(&pfd, 1, timeout_ms);
    if (rc == 0) return fail(ErrorCode::kTimeout, "serial: write {}: timed out", path_);
    if (rc < 0 && errno != EINTR) {
      return fail(ErrorCode::kIo, "serial: poll {}: {}", path_, std::strerror(errno));
    }
  }
  return ok();
}

}  // namespace vn::hal
