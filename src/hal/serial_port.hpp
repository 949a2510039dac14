#pragma once
// The serial seam (DESIGN §8): a raw termios port with read timeouts. Works on real UARTs,
// USB-serial adapters and pseudo-terminals (which is how tests drive it).

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "core/result.hpp"

namespace vn::hal {

/// Options for opening a serial port.
struct SerialOptions {
  int baud{115200};      ///< line rate; must be one termios supports (9600 … 4000000)
  bool exclusive{true};  ///< TIOCEXCL so a second opener (another prober) is refused
};

/// A byte stream with timeouts.
class SerialPort {
 public:
  virtual ~SerialPort() = default;
  /// Reads up to `out.size()` bytes, waiting at most `timeout_ms` for the first one. Returns the
  /// count read (0 = timeout, never blocks longer). kIo when the port is gone (hang-up).
  virtual Result<size_t> read(std::span<uint8_t> out, int timeout_ms) = 0;
  /// Writes all of `data` (blocking up to `timeout_ms` for buffer space).
  virtual Status write(std::span<const uint8_t> data, int timeout_ms) = 0;
  /// The path it was opened from.
  [[nodiscard]] virtual std::string path() const = 0;
};

/// The termios speed constant for a baud rate, or kInvalidArgument.
Result<unsigned> baud_constant(int baud);

/// A termios serial port: raw mode (no echo, no line discipline, no flow control), 8N1,
/// VMIN=0/VTIME=0 with poll() for timeouts, O_NONBLOCK so nothing ever blocks past a timeout.
class TermiosSerialPort final : public SerialPort {
 public:
  /// Opens and configures `path`; errors name the path and the failing step.
  static Result<std::unique_ptr<TermiosSerialPort>> open(const std::string& path,
                                                         SerialOptions options = {});
  ~TermiosSerialPort() override;
  TermiosSerialPort(const TermiosSerialPort&) = delete;
  TermiosSerialPort& operator=(const TermiosSerialPort&) = delete;

  Result<size_t> read(std::span<uint8_t> out, int timeout_ms) override;
  Status write(std::span<const uint8_t> data, int timeout_ms) override;
  [[nodiscard]] std::string path() const override { return path_; }
  /// The configured baud rate.
  [[nodiscard]] int baud() const { return baud_; }
  /// The open descriptor, for an owner that waits on it in its own poll() together with other
  /// fds (the MAVLink link's I/O thread); valid until this port is destroyed.
  [[nodiscard]] int native_handle() const { return fd_; }

 private:
  TermiosSerialPort(int fd, std::string path, int baud)
      : fd_(fd), path_(std::move(path)), baud_(baud) {}
  int fd_{-1};
  std::string path_;
  int baud_{0};
};

}  // namespace vn::hal
