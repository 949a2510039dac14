#pragma once
// The I2C seam (DESIGN §8): drivers talk to an I2cBus; Linux i2c-dev in production, a fake bus
// with device models in tests.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "core/result.hpp"

namespace vn::hal {

/// One I2C bus master. Implementations must be safe to call from one thread at a time per
/// transfer; the Linux and fake buses both serialise transfers internally.
class I2cBus {
 public:
  virtual ~I2cBus() = default;
  /// Writes `data` to the 7-bit address `addr` in one transaction (START, addr+W, data, STOP).
  /// kNotFound when nothing acknowledges the address, kTimeout when the bus hangs.
  virtual Status write(uint8_t addr, std::span<const uint8_t> data) = 0;
  /// Writes `out` then reads `in.size()` bytes with a repeated START in between (no STOP),
  /// which register-addressed chips such as the VL53L1X require.
  virtual Status write_read(uint8_t addr, std::span<const uint8_t> out, std::span<uint8_t> in) = 0;
  /// Human-readable name of the bus ("/dev/i2c-1", "fake").
  [[nodiscard]] virtual std::string name() const = 0;
};

/// Reads one byte from an 8-bit register.
Result<uint8_t> read_reg8(I2cBus& bus, uint8_t addr, uint8_t reg);
/// Reads `out.size()` consecutive bytes starting at an 8-bit register (auto-increment).
Status read_regs8(I2cBus& bus, uint8_t addr, uint8_t reg, std::span<uint8_t> out);
/// Writes one byte to an 8-bit register.
Status write_reg8(I2cBus& bus, uint8_t addr, uint8_t reg, uint8_t value);
/// Reads `out.size()` bytes starting at a 16-bit register address (sent MSB first).
Status read_regs16(I2cBus& bus, uint8_t addr, uint16_t reg, std::span<uint8_t> out);
/// Reads one byte at a 16-bit register address.
Result<uint8_t> read_reg16_u8(I2cBus& bus, uint8_t addr, uint16_t reg);
/// Reads a big-endian 16-bit value at a 16-bit register address.
Result<uint16_t> read_reg16_u16(I2cBus& bus, uint8_t addr, uint16_t reg);
/// Writes bytes starting at a 16-bit register address (sent MSB first).
Status write_regs16(I2cBus& bus, uint8_t addr, uint16_t reg, std::span<const uint8_t> data);
/// Writes one byte at a 16-bit register address.
Status write_reg16_u8(I2cBus& bus, uint8_t addr, uint16_t reg, uint8_t value);

/// Linux i2c-dev bus (/dev/i2c-N). Uses I2C_RDWR so a write-then-read is one combined
/// transaction with a repeated start; no I2C_SLAVE binding is needed.
class LinuxI2cBus final : public I2cBus {
 public:
  /// Opens the character device; kNotFound / kIo name the path and errno.
  static Result<std::unique_ptr<LinuxI2cBus>> open(const std::string& path);
  ~LinuxI2cBus() override;
  LinuxI2cBus(const LinuxI2cBus&) = delete;
  LinuxI2cBus& operator=(const LinuxI2cBus&) = delete;

  Status write(uint8_t addr, std::span<const uint8_t> data) override;
  Status write_read(uint8_t addr, std::span<const uint8_t> out, std::span<uint8_t> in) override;
  [[nodiscard]] std::string name() const override { return path_; }

 private:
  LinuxI2cBus(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_{-1};
  std::string path_;
};

}  // namespace vn::hal
