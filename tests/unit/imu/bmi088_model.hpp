#pragma once
// Device models of the BMI088's two I2C parts, answering like the datasheet: chip ids, the
// accelerometer suspended until 0x7C←0x00 and 0x7D←0x04, range registers with reset values,
// little-endian data scaled per the configured range. Shared by imu and autodetect tests.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "core/geometry.hpp"
#include "hal/fake_i2c_bus.hpp"

namespace vn::testing {

/// BMI088 accelerometer part (0x18/0x19).
class Bmi088AccelModel : public hal::RegisterDevice {
 public:
  Bmi088AccelModel() : RegisterDevice(1) { reset_locked(); }
  /// The specific force the chip measures, in its own axes [g].
  void set_accel_g(const Vec3& g) {
    std::lock_guard lock(mutex_);
    accel_g_ = g;
  }
  /// Power loss: back to suspend with reset values.
  void power_cycle() {
    std::lock_guard lock(mutex_);
    reset_locked();
  }
  bool awake() const {
    std::lock_guard lock(mutex_);
    return awake_locked();
  }

 protected:
  uint8_t on_reg_read(uint16_t reg) override {
    if (reg >= 0x12 && reg <= 0x17) {
      if (!awake_locked()) return 0;  // suspended: data registers do not update
      // Datasheet: accel_mg = raw / 32768 · 1000 · 2^(range+1) · 1.5; LSB/g per range code.
      static constexpr std::array<double, 4> kLsbPerG{10922.666666, 5461.333333, 2730.666666,
                                                      1365.333333};
      const double lsb_per_g = kLsbPerG[raw(0x41) & 0x03u];
      const int axis = (reg - 0x12) / 2;
      const double v = std::round(accel_g_[axis] * lsb_per_g);
      const auto raw16 =
          static_cast<uint16_t>(static_cast<int16_t>(std::clamp(v, -32768.0, 32767.0)));
      return (reg - 0x12) % 2 == 0 ? static_cast<uint8_t>(raw16 & 0xFF)
                                   : static_cast<uint8_t>(raw16 >> 8);
    }
    return RegisterDevice::on_reg_read(reg);
  }

 private:
  bool awake_locked() const { return raw(0x7C) == 0x00 && raw(0x7D) == 0x04; }
  void reset_locked() {
    raw_set(0x00, 0x1E);  // ACC_CHIP_ID
    raw_set(0x40, 0xA8);  // ACC_CONF reset
    raw_set(0x41, 0x01);  // ACC_RANGE reset: ±6 g
    raw_set(0x7C, 0x03);  // ACC_PWR_CONF reset: suspend
    raw_set(0x7D, 0x00);  // ACC_PWR_CTRL reset: off
  }
  Vec3 accel_g_{0.0, 0.0, 1.0};
};

/// BMI088 gyroscope part (0x68/0x69).
class Bmi088GyroModel : public hal::RegisterDevice {
 public:
  Bmi088GyroModel() : RegisterDevice(1) { reset_locked(); }
  /// The angular rate the chip measures, in its own axes [°/s].
  void set_rate_dps(const Vec3& dps) {
    std::lock_guard lock(mutex_);
    rate_dps_ = dps;
  }
  void power_cycle() {
    std::lock_guard lock(mutex_);
    reset_locked();
  }

 protected:
  uint8_t on_reg_read(uint16_t reg) override {
    if (reg >= 0x02 && reg <= 0x07) {
      // 16.384 LSB/(°/s) at ±2000 °/s (range 0), doubling per range step down to ±125.
      static constexpr std::array<double, 5> kLsbPerDps{16.384, 32.768, 65.536, 131.072, 262.144};
      const double lsb = kLsbPerDps[std::min<size_t>(raw(0x0F) & 0x07u, 4)];
      const int axis = (reg - 0x02) / 2;
      const double v = std::round(rate_dps_[axis] * lsb);
      const auto raw16 =
          static_cast<uint16_t>(static_cast<int16_t>(std::clamp(v, -32768.0, 32767.0)));
      return (reg - 0x02) % 2 == 0 ? static_cast<uint8_t>(raw16 & 0xFF)
                                   : static_cast<uint8_t>(raw16 >> 8);
    }
    return RegisterDevice::on_reg_read(reg);
  }

 private:
  void reset_locked() {
    raw_set(0x00, 0x0F);  // GYRO_CHIP_ID
    raw_set(0x0F, 0x00);  // GYRO_RANGE reset: ±2000 °/s
    raw_set(0x10, 0x80);  // GYRO_BANDWIDTH reset
  }
  Vec3 rate_dps_{Vec3::Zero()};
};

}  // namespace vn::testing
