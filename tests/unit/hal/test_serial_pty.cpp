// SerialPort against a real pseudo-terminal (openpty): the same termios code path as a UART.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <pty.h>
#include <unistd.h>

#include <array>
#include <string>
#include <vector>

#include "hal/serial_port.hpp"

namespace vn::hal {
namespace {

struct Pty {
  int master{-1};
  int slave{-1};
  std::string slave_path;
  Pty() {
    std::array<char, 128> name{};
    EXPECT_EQ(::openpty(&master, &slave, name.data(), nullptr, nullptr), 0);
    slave_path = name.data();
  }
  ~Pty() {
    if (master >= 0) ::close(master);
    if (slave >= 0) ::close(slave);
  }
  void close_master() {
    ::close(master);
    master = -1;
  }
};

TEST(SerialPort, BaudConstants) {
  EXPECT_TRUE(baud_constant(115200));
  EXPECT_TRUE(baud_constant(921600));
  auto bad = baud_constant(12345);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("12345"), std::string::npos);
}

TEST(SerialPort, OpenMissingPathNamesIt) {
  auto port = TermiosSerialPort::open("/nonexistent/ttyX");
  ASSERT_FALSE(port);
  EXPECT_EQ(port.error().code, ErrorCode::kNotFound);
  EXPECT_NE(port.error().message.find("/nonexistent/ttyX"), std::string::npos);
}

TEST(SerialPort, ReadsRawBytesFromPty) {
  Pty pty;
  auto port = TermiosSerialPort::open(pty.slave_path, {.baud = 115200, .exclusive = false});
  ASSERT_TRUE(port) << port.error().describe();
  // Bytes that a cooked tty would mangle: CR, NUL, ^C, ^D, 0xFF.
  const std::vector<uint8_t> sent{0x59, 0x59, 0x0D, 0x00, 0x03, 0x04, 0xFF, 0x0A};
  ASSERT_EQ(::write(pty.master, sent.data(), sent.size()), static_cast<ssize_t>(sent.size()));
  std::vector<uint8_t> got;
  std::array<uint8_t, 64> buf{};
  while (got.size() < sent.size()) {
    auto n = (*port)->read(buf, 1000);
    ASSERT_TRUE(n) << n.error().describe();
    ASSERT_GT(*n, 0u) << "timed out with " << got.size() << " bytes";
    got.insert(got.end(), buf.begin(), buf.begin() + static_cast<long>(*n));
  }
  EXPECT_EQ(got, sent);
}

TEST(SerialPort, TimeoutReturnsZeroBytes) {
  Pty pty;
  auto port = TermiosSerialPort::open(pty.slave_path, {.baud = 115200, .exclusive = false});
  ASSERT_TRUE(port);
  std::array<uint8_t, 8> buf{};
  auto n = (*port)->read(buf, 10);
  ASSERT_TRUE(n);
  EXPECT_EQ(*n, 0u);
}

TEST(SerialPort, WritesReachTheOtherEnd) {
  Pty pty;
  auto port = TermiosSerialPort::open(pty.slave_path, {.baud = 921600, .exclusive = false});
  ASSERT_TRUE(port);
  const std::array<uint8_t, 4> msg{0xFD, 0x00, 0x0A, 0x0D};
  ASSERT_TRUE((*port)->write(msg, 100));
  std::array<uint8_t, 4> got{};
  size_t have = 0;
  while (have < got.size()) {
    const ssize_t n = ::read(pty.master, got.data() + have, got.size() - have);
    ASSERT_GT(n, 0);
    have += static_cast<size_t>(n);
  }
  EXPECT_EQ(got, msg);  // no NL→CRNL translation in raw mode
}

TEST(SerialPort, HangUpIsAnError) {
  Pty pty;
  auto port = TermiosSerialPort::open(pty.slave_path, {.baud = 115200, .exclusive = false});
  ASSERT_TRUE(port);
  pty.close_master();
  std::array<uint8_t, 8> buf{};
  auto n = (*port)->read(buf, 100);
  ASSERT_FALSE(n);
  EXPECT_EQ(n.error().code, ErrorCode::kIo);
}

}  // namespace
}  // namespace vn::hal
