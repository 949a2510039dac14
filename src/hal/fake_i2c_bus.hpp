#pragma once
// An in-process I2C bus for tests: transfers are dispatched to per-address device models, an
// absent address NACKs (kNotFound), and faults (timeouts, a device vanishing) can be injected.

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "hal/i2c_bus.hpp"

namespace vn::hal {

/// A device model on the fake bus.
class FakeI2cDevice {
 public:
  virtual ~FakeI2cDevice() = default;
  /// A write-only transaction (register address followed by data, or a bare command).
  virtual Status on_write(std::span<const uint8_t> data) = 0;
  /// A write then a read joined by a repeated start.
  virtual Status on_write_read(std::span<const uint8_t> out, std::span<uint8_t> in) = 0;
};

/// A register-mapped chip with 8- or 16-bit register addresses (MSB first) and auto-increment.
/// Subclasses override on_reg_read/on_reg_write to model behaviour (busy bits, data-ready);
/// tests may also install per-register hooks. Thread-safe: the test thread may change the
/// model while a driver thread talks to it.
class RegisterDevice : public FakeI2cDevice {
 public:
  /// `address_bytes` is 1 (8-bit register addresses) or 2 (16-bit, MSB first).
  explicit RegisterDevice(int address_bytes = 1);

  Status on_write(std::span<const uint8_t> data) override;
  Status on_write_read(std::span<const uint8_t> out, std::span<uint8_t> in) override;

  /// Sets a register's stored value without running write behaviour.
  void set(uint16_t reg, uint8_t value);
  /// A register's stored value (0 if never set).
  [[nodiscard]] uint8_t get(uint16_t reg) const;
  /// Replaces reads of `reg` with `hook(reg)`.
  void set_read_hook(uint16_t reg, std::function<uint8_t(uint16_t)> hook);
  /// Calls `hook(reg, value)` after each write to `reg` is stored.
  void set_write_hook(uint16_t reg, std::function<void(uint16_t, uint8_t)> hook);
  /// Every (register, value) written so far, in order.
  [[nodiscard]] std::vector<std::pair<uint16_t, uint8_t>> write_log() const;
  /// Number of register reads served so far.
  [[nodiscard]] size_t read_count() const;

 protected:
  /// Value returned for a read of `reg`; default: hook, else the stored value.
  virtual uint8_t on_reg_read(uint16_t reg);
  /// Effect of writing `value` to `reg`; default: store it, then run the hook.
  virtual void on_reg_write(uint16_t reg, uint8_t value);
  /// Stored value, for subclasses already holding the lock.
  [[nodiscard]] uint8_t raw(uint16_t reg) const;
  /// Stores a value, for subclasses already holding the lock.
  void raw_set(uint16_t reg, uint8_t value);

  mutable std::recursive_mutex
      mutex_;  ///< guards the model state (recursive: hooks may call set/get)

 private:
  Result<uint16_t> parse_address(std::span<const uint8_t> bytes) const;

  int address_bytes_;
  std::map<uint16_t, uint8_t> regs_;
  std::map<uint16_t, std::function<uint8_t(uint16_t)>> read_hooks_;
  std::map<uint16_t, std::function<void(uint16_t, uint8_t)>> write_hooks_;
  std::vector<std::pair<uint16_t, uint8_t>> write_log_;
  size_t read_count_{0};
};

/// The fake bus. Thread-safe; transfers are serialised like on a real bus.
class FakeI2cBus final : public I2cBus {
 public:
  explicit FakeI2cBus(std::string name = "fake-i2c") : name_(std::move(name)) {}

  /// Puts a device model at a 7-bit address (replacing any previous one).
  void attach(uint8_t addr, std::shared_ptr<FakeI2cDevice> device);
  /// Removes the device at `addr`; further transfers NACK.
  void detach(uint8_t addr);
  /// A present=false device NACKs every transfer (unplugged) until set present again.
  void set_present(uint8_t addr, bool present);
  /// The next `count` transfers to `addr` fail with `code` (e.g. kTimeout for clock stretching
  /// that never ends, kIo for arbitration loss).
  void inject_failures(uint8_t addr, int count, ErrorCode code = ErrorCode::kTimeout);
  /// Transfers attempted to `addr` (including failed ones).
  [[nodiscard]] size_t transfer_count(uint8_t addr) const;
  /// Write-only transactions to `addr` (the kind that changes chip state; reads are not counted).
  [[nodiscard]] size_t write_count(uint8_t addr) const;

  Status write(uint8_t addr, std::span<const uint8_t> data) override;
  Status write_read(uint8_t addr, std::span<const uint8_t> out, std::span<uint8_t> in) override;
  [[nodiscard]] std::string name() const override { return name_; }

 private:
  struct Slot {
    std::shared_ptr<FakeI2cDevice> device;
    bool present{true};
    int failures_left{0};
    ErrorCode failure_code{ErrorCode::kTimeout};
    size_t transfers{0};
    size_t writes{0};
  };
  Result<FakeI2cDevice*> begin(uint8_t addr, bool has_write);

  std::string name_;
  mutable std::mutex mutex_;
  std::map<uint8_t, Slot> slots_;
};

}  // namespace vn::hal
