#include "hal/i2c_bus.hpp"

#include <fcntl.h>
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <vector>

namespace vn::hal {

Result<uint8_t> read_reg8(I2cBus& bus, uint8_t addr, uint8_t reg) {
  std::array<uint8_t, 1> value{};
  if (auto st = read_regs8(bus, addr, reg, value); !st) return tl::unexpected(st.error());
  return value[0];
}

Status read_regs8(I2cBus& bus, uint8_t addr, uint8_t reg, std::span<uint8_t> out) {
  const std::array<uint8_t, 1> reg_bytes{reg};
  return bus.write_read(addr, reg_bytes, out);
}

Status write_reg8(I2cBus& bus, uint8_t addr, uint8_t reg, uint8_t value) {
  const std::array<uint8_t, 2> bytes{reg, value};
  return bus.write(addr, bytes);
}

Status read_regs16(I2cBus& bus, uint8_t addr, uint16_t reg, std::span<uint8_t> out) {
  const std::array<uint8_t, 2> reg_bytes{static_cast<uint8_t>(reg >> 8),
                                         static_cast<uint8_t>(reg & 0xFF)};
  return bus.write_read(addr, reg_bytes, out);
}

Result<uint8_t> read_reg16_u8(I2cBus& bus, uint8_t addr, uint16_t reg) {
  std::array<uint8_t, 1> value{};
  if (auto st = read_regs16(bus, addr, reg, value); !st) return tl::unexpected(st.error());
  return value[0];
}

Result<uint16_t> read_reg16_u16(I2cBus& bus, uint8_t addr, uint16_t reg) {
  std::array<uint8_t, 2> value{};
  if (auto st = read_regs16(bus, addr, reg, value); !st) return tl::unexpected(st.error());
  return static_cast<uint16_t>((value[0] << 8) | value[1]);
}

Status write_regs16(I2cBus& bus, uint8_t addr, uint16_t reg, std::span<const uint8_t> data) {
  std::vector<uint8_t> bytes;
  bytes.reserve(data.size() + 2);
  bytes.push_back(static_cast<uint8_t>(reg >> 8));
  bytes.push_back(static_cast<uint8_t>(reg & 0xFF));
  bytes.insert(bytes.end(), data.begin(), data.end());
  return bus.write(addr, bytes);
}

Status write_reg16_u8(I2cBus& bus, uint8_t addr, uint16_t reg, uint8_t value) {
  const std::array<uint8_t, 1> data{value};
  return write_regs16(bus, addr, reg, data);
}

Result<std::unique_ptr<LinuxI2cBus>> LinuxI2cBus::open(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return fail(err == ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo, "i2c: open {}: {}", path,
                std::strerror(err));
  }
  return std::unique_ptr<LinuxI2cBus>(new LinuxI2cBus(fd, path));
}

LinuxI2cBus::~LinuxI2cBus() {
  if (fd_ >= 0) ::close(fd_);
}

namespace {
// The kernel reports a NACK on the address as ENXIO (or EREMOTEIO from some adapters) and a
// stuck bus as ETIMEDOUT; map them so callers can tell "absent" from "broken".
tl::unexpected<Error> i2c_errno(const std::string& path, uint8_t addr, int err) {
  if (err == ENXIO || err == EREMOTEIO) {
    return fail(ErrorCode::kNotFound, "i2c: {} addr 0x{:02x}: no acknowledge", path, addr);
  }
  if (err == ETIMEDOUT)
    return fail(ErrorCode::kTimeout, "i2c: {} addr 0x{:02x}: timeout", path, addr);
  return fail(ErrorCode::kIo, "i2c: {} addr 0x{:02x}: {}", path, addr, std::strerror(err));
}
}  // namespace

Status LinuxI2cBus::write(uint8_t addr, std::span<const uint8_t> data) {
  std::vector<uint8_t> buf(data.begin(), data.end());
  i2c_msg msg{};
  msg.addr = addr;
  msg.flags = 0;
  msg.len = static_cast<uint16_t>(buf.size());
  msg.buf = buf.data();
  i2c_rdwr_ioctl_data xfer{};
  xfer.msgs = &msg;
  xfer.nmsgs = 1;
  if (::ioctl(fd_, I2C_RDWR, &xfer) < 0) return i2c_errno(path_, addr, errno);
  return ok();
}

Status LinuxI2cBus::write_read(uint8_t addr, std::span<const uint8_t> out, std::span<uint8_t> in) {
  std::vector<uint8_t> wbuf(out.begin(), out.end());
  std::array<i2c_msg, 2> msgs{};
  msgs[0].addr = addr;
  msgs[0].flags = 0;
  msgs[0].len = static_cast<uint16_t>(wbuf.size());
  msgs[0].buf = wbuf.data();
  msgs[1].addr = addr;
  msgs[1].flags = I2C_M_RD;
  msgs[1].len = static_cast<uint16_t>(in.size());
  msgs[1].buf = in.data();
  i2c_rdwr_ioctl_data xfer{};
  xfer.msgs = msgs.data();
  xfer.nmsgs = 2;
  if (::ioctl(fd_, I2C_RDWR, &xfer) < 0) return i2c_errno(path_, addr, errno);
  return ok();
}

}  // namespace vn::hal
