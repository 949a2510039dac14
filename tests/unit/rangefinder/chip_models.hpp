#pragma once
// Device models of the I2C rangefinders, answering like their datasheets: LIDAR-Lite v3 (busy
// bit during an acquisition, health bit, 0x8F auto-increment read) and VL53L1X (16-bit
// registers, model id 0xEACC, boot status, data-ready on GPIO__TIO_HV_STATUS, interrupt clear,
// power loss resetting the configuration). Shared by the rangefinder and autodetect tests.

#include <cstdint>

#include "hal/fake_i2c_bus.hpp"

namespace vn::testing {

/// Garmin LIDAR-Lite v3.
class LidarLiteModel : public hal::RegisterDevice {
 public:
  explicit LidarLiteModel(uint16_t distance_cm = 150, int busy_reads = 3)
      : RegisterDevice(1), target_cm_(distance_cm), busy_reads_(busy_reads) {}
  /// The distance the next acquisition will report [cm].
  void set_target_cm(uint16_t cm) {
    std::lock_guard lock(mutex_);
    target_cm_ = cm;
  }
  /// A unit whose acquisition never finishes (busy forever).
  void set_stuck_busy(bool stuck) {
    std::lock_guard lock(mutex_);
    stuck_ = stuck;
  }
  /// Acquisitions started (0x04 written to 0x00).
  int acquisitions() const {
    std::lock_guard lock(mutex_);
    return acquisitions_;
  }

 protected:
  uint8_t on_reg_read(uint16_t reg) override {
    if (reg == 0x01) {
      bool busy = stuck_;
      if (busy_left_ > 0) {
        --busy_left_;
        busy = true;
        if (busy_left_ == 0) latched_cm_ = target_cm_;  // the result lands when busy clears
      }
      return static_cast<uint8_t>(0x20 | (busy ? 0x01 : 0x00));
    }
    if (reg == 0x8F) return static_cast<uint8_t>(latched_cm_ >> 8);  // 0x0F | auto-increment
    if (reg == 0x90) return static_cast<uint8_t>(latched_cm_ & 0xFF);
    return RegisterDevice::on_reg_read(reg);
  }
  void on_reg_write(uint16_t reg, uint8_t value) override {
    RegisterDevice::on_reg_write(reg, value);
    if (reg == 0x00 && value == 0x04) {
      ++acquisitions_;
      busy_left_ = busy_reads_;
      if (busy_left_ == 0) latched_cm_ = target_cm_;
    }
  }

 private:
  uint16_t target_cm_;
  uint16_t latched_cm_{0};
  int busy_reads_;
  int busy_left_{0};
  bool stuck_{false};
  int acquisitions_{0};
};

/// ST VL53L1X.
class Vl53l1xModel : public hal::RegisterDevice {
 public:
  explicit Vl53l1xModel(uint16_t range_mm = 1200, int boot_reads = 2, int ready_after_polls = 2)
      : RegisterDevice(2),
        range_mm_(range_mm),
        boot_reads_(boot_reads),
        ready_after_polls_(ready_after_polls) {
    power_on_locked();
  }
  /// Range of the next samples [mm] and the raw range status (9 = valid in ULD terms).
  void set_range(uint16_t mm, uint8_t raw_status = 9) {
    std::lock_guard lock(mutex_);
    range_mm_ = mm;
    raw_status_ = raw_status;
  }
  /// Power loss and return: registers back to reset values, not booted, not ranging.
  void power_cycle() {
    std::lock_guard lock(mutex_);
    power_on_locked();
  }
  /// True once the ST default block has been written (spot-checked registers independently
  /// known from UM2356 / the ULD: 0x30 = 0x01, 0x46 = 0x20 new-sample interrupt, 0x4B = 0x0A
  /// long-mode phase-cal timeout, 0x60 = 0x0F long-mode VCSEL period A).
  bool configured() const {
    std::lock_guard lock(mutex_);
    return raw(0x30) == 0x01 && raw(0x46) == 0x20 && raw(0x4B) == 0x0A && raw(0x60) == 0x0F;
  }
  bool ranging() const {
    std::lock_guard lock(mutex_);
    return ranging_;
  }
  int interrupt_clears() const {
    std::lock_guard lock(mutex_);
    return clears_;
  }
  /// Samples read out of 0x0096 while data-ready was set.
  int samples_read() const {
    std::lock_guard lock(mutex_);
    return samples_read_;
  }

 protected:
  uint8_t on_reg_read(uint16_t reg) override {
    switch (reg) {
      case 0x00E5:
        if (boot_left_ > 0) {
          --boot_left_;
          return 0x00;
        }
        return 0x01;
      case 0x0031: {
        // Data ready only when ranging with a configured chip; a new sample every few polls.
        if (ranging_ && configured_locked() && !ready_) {
          if (++polls_since_clear_ >= ready_after_polls_) ready_ = true;
        }
        const uint8_t active_high = (raw(0x30) & 0x10) == 0 ? 1 : 0;
        const uint8_t line = ready_ ? active_high : static_cast<uint8_t>(1 - active_high);
        return static_cast<uint8_t>(0x02 | line);
      }
      case 0x0089:
        return raw_status_;
      case 0x0096:
        if (ready_) ++samples_read_;
        return static_cast<uint8_t>(range_mm_ >> 8);
      case 0x0097:
        return static_cast<uint8_t>(range_mm_ & 0xFF);
      default:
        return RegisterDevice::on_reg_read(reg);
    }
  }
  void on_reg_write(uint16_t reg, uint8_t value) override {
    RegisterDevice::on_reg_write(reg, value);
    if (reg == 0x0087) {
      ranging_ = value == 0x40;
      ready_ = false;
      polls_since_clear_ = 0;
    }
    if (reg == 0x0086 && value == 0x01) {
      ++clears_;
      ready_ = false;
      polls_since_clear_ = 0;
    }
  }

 private:
  bool configured_locked() const {
    return raw(0x30) == 0x01 && raw(0x46) == 0x20 && raw(0x4B) == 0x0A && raw(0x60) == 0x0F;
  }
  void power_on_locked() {
    for (uint16_t r = 0x2D; r <= 0x87; ++r) raw_set(r, 0x00);
    raw_set(0x010F, 0xEA);
    raw_set(0x0110, 0xCC);
    boot_left_ = boot_reads_;
    ranging_ = false;
    ready_ = false;
    polls_since_clear_ = 0;
  }

  uint16_t range_mm_;
  uint8_t raw_status_{9};
  int boot_reads_;
  int boot_left_{0};
  int ready_after_polls_;
  int polls_since_clear_{0};
  bool ranging_{false};
  bool ready_{false};
  int clears_{0};
  int samples_read_{0};
};

}  // namespace vn::testing
