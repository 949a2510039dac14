#include "hal/fake_i2c_bus.hpp"

namespace vn::hal {

RegisterDevice::RegisterDevice(int address_bytes) : address_bytes_(address_bytes == 2 ? 2 : 1) {}

Result<uint16_t> RegisterDevice::parse_address(std::span<const uint8_t> bytes) const {
  if (bytes.size() < static_cast<size_t>(address_bytes_)) {
    return fail(ErrorCode::kIo, "fake i2c: expected a {}-byte register address, got {} byte(s)",
                address_bytes_, bytes.size());
  }
  if (address_bytes_ == 2) return static_cast<uint16_t>((bytes[0] << 8) | bytes[1]);
  return static_cast<uint16_t>(bytes[0]);
}

Status RegisterDevice::on_write(std::span<const uint8_t> data) {
  std::lock_guard lock(mutex_);
  auto reg = parse_address(data);
  if (!reg) return tl::unexpected(reg.error());
  uint16_t r = *reg;
  for (size_t i = static_cast<size_t>(address_bytes_); i < data.size(); ++i) {
    write_log_.emplace_back(r, data[i]);
    on_reg_write(r, data[i]);
    r = static_cast<uint16_t>(r + 1);
  }
  return ok();
}

Status RegisterDevice::on_write_read(std::span<const uint8_t> out, std::span<uint8_t> in) {
  std::lock_guard lock(mutex_);
  if (out.size() != static_cast<size_t>(address_bytes_)) {
    return fail(ErrorCode::kIo, "fake i2c: a read must be preceded by exactly {} address byte(s)",
                address_bytes_);
  }
  auto reg = parse_address(out);
  if (!reg) return tl::unexpected(reg.error());
  uint16_t r = *reg;
  for (auto& b : in) {
    b = on_reg_read(r);
    ++read_count_;
    r = static_cast<uint16_t>(r + 1);
  }
  return ok();
}

void RegisterDevice::set(uint16_t reg, uint8_t value) {
  std::lock_guard lock(mutex_);
  regs_[reg] = value;
}

uint8_t RegisterDevice::get(uint16_t reg) const {
  std::lock_guard lock(mutex_);
  return raw(reg);
}

void RegisterDevice::set_read_hook(uint16_t reg, std::function<uint8_t(uint16_t)> hook) {
  std::lock_guard lock(mutex_);
  read_hooks_[reg] = std::move(hook);
}

void RegisterDevice::set_write_hook(uint16_t reg, std::function<void(uint16_t, uint8_t)> hook) {
  std::lock_guard lock(mutex_);
  write_hooks_[reg] = std::move(hook);
}

std::vector<std::pair<uint16_t, uint8_t>> RegisterDevice::write_log() const {
  std::lock_guard lock(mutex_);
  return write_log_;
}

size_t RegisterDevice::read_count() const {
  std::lock_guard lock(mutex_);
  return read_count_;
}

uint8_t RegisterDevice::on_reg_read(uint16_t reg) {
  if (auto it = read_hooks_.find(reg); it != read_hooks_.end()) return it->second(reg);
  return raw(reg);
}

void RegisterDevice::on_reg_write(uint16_t reg, uint8_t value) {
  regs_[reg] = value;
  if (auto it = write_hooks_.find(reg); it != write_hooks_.end()) it->second(reg, value);
}

uint8_t RegisterDevice::raw(uint16_t reg) const {
  auto it = regs_.find(reg);
  return it == regs_.end() ? uint8_t{0} : it->second;
}

void RegisterDevice::raw_set(uint16_t reg, uint8_t value) {
  regs_[reg] = value;
}

void FakeI2cBus::attach(uint8_t addr, std::shared_ptr<FakeI2cDevice> device) {
  std::lock_guard lock(mutex_);
  Slot& slot = slots_[addr];
  slot.device = std::move(device);
  slot.present = true;
}

void FakeI2cBus::detach(uint8_t addr) {
  std::lock_guard lock(mutex_);
  slots_[addr].device.reset();
}

void FakeI2cBus::set_present(uint8_t addr, bool present) {
  std::lock_guard lock(mutex_);
  slots_[addr].present = present;
}

void FakeI2cBus::inject_failures(uint8_t addr, int count, ErrorCode code) {
  std::lock_guard lock(mutex_);
  Slot& slot = slots_[addr];
  slot.failures_left = count;
  slot.failure_code = code;
}

size_t FakeI2cBus::transfer_count(uint8_t addr) const {
  std::lock_guard lock(mutex_);
  auto it = slots_.find(addr);
  return it == slots_.end() ? 0 : it->second.transfers;
}

size_t FakeI2cBus::write_count(uint8_t addr) const {
  std::lock_guard lock(mutex_);
  auto it = slots_.find(addr);
  return it == slots_.end() ? 0 : it->second.writes;
}

Result<FakeI2cDevice*> FakeI2cBus::begin(uint8_t addr, bool has_write) {
  Slot& slot = slots_[addr];
  ++slot.transfers;
  if (has_write) ++slot.writes;
  if (!slot.device || !slot.present) {
    return fail(ErrorCode::kNotFound, "i2c: {} addr 0x{:02x}: no acknowledge", name_, addr);
  }
  if (slot.failures_left > 0) {
    --slot.failures_left;
    return fail(slot.failure_code, "i2c: {} addr 0x{:02x}: injected {}", name_, addr,
                to_string(slot.failure_code));
  }
  return slot.device.get();
}

Status FakeI2cBus::write(uint8_t addr, std::span<const uint8_t> data) {
  std::lock_guard lock(mutex_);
  auto dev = begin(addr, !data.empty());
  if (!dev) return tl::unexpected(dev.error());
  return (*dev)->on_write(data);
}

Status FakeI2cBus::write_read(uint8_t addr, std::span<const uint8_t> out, std::span<uint8_t> in) {
  std::lock_guard lock(mutex_);
  auto dev = begin(addr, false);
  if (!dev) return tl::unexpected(dev.error());
  return (*dev)->on_write_read(out, in);
}

}  // namespace vn::hal
