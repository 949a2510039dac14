#pragma once
// A pseudo-terminal pair for serial tests: the driver opens the slave path through the real
// termios code; the test writes what the sensor would send into the master.

#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <span>
#include <string>

namespace vn::testing {

struct Pty {
  int master{-1};
  int slave{-1};
  std::string slave_path;
  Pty() {
    std::array<char, 128> name{};
    // Raw from the start: a cooked pty would echo bytes sent before the driver configures it
    // back to the master and hold them for a newline.
    termios raw{};
    ::cfmakeraw(&raw);
    if (::openpty(&master, &slave, name.data(), &raw, nullptr) == 0) slave_path = name.data();
  }
  ~Pty() {
    close_master();
    if (slave >= 0) ::close(slave);
  }
  Pty(const Pty&) = delete;
  Pty& operator=(const Pty&) = delete;
  bool send(std::span<const uint8_t> bytes) const {
    return ::write(master, bytes.data(), bytes.size()) == static_cast<ssize_t>(bytes.size());
  }
  void close_master() {
    if (master >= 0) ::close(master);
    master = -1;
  }
};

}  // namespace vn::testing
