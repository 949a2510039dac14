#pragma once
// Garmin LIDAR-Lite v3 on I2C 0x62 (DESIGN §8): write 0x04 to reg 0x00, poll reg 0x01 bit 0
// until clear, read 2 bytes from 0x8F (big-endian cm); 0.05–40 m.

#include <cstdint>

#include "hal/i2c_bus.hpp"
#include "rangefinder/base.hpp"

namespace vn::rangefinder {

/// Registers and values of the LIDAR-Lite v3 (Garmin operation manual).
namespace lidarlite {
inline constexpr uint8_t kAddress = 0x62;
inline constexpr uint8_t kRegAcqCommand = 0x00;    ///< write 0x04: measure with bias correction
inline constexpr uint8_t kRegStatus = 0x01;        ///< bit 0 busy, bit 5 health OK
inline constexpr uint8_t kRegDistanceAuto = 0x8F;  ///< 0x0F|0x80: two bytes, auto-increment
inline constexpr uint8_t kMeasureWithBias = 0x04;
inline constexpr uint8_t kStatusBusy = 0x01;
inline constexpr uint8_t kStatusHealth = 0x20;
}  // namespace lidarlite

/// Options of the LIDAR-Lite driver.
struct LidarLiteOptions {
  RangeSensorOptions base{.poll_period_ns = 20'000'000};  ///< ~50 Hz is the v3's comfortable rate
  uint8_t address{lidarlite::kAddress};                   ///< 7-bit I2C address
  int max_busy_polls{200};         ///< busy-bit reads before giving up (a hung acquisition)
  int busy_poll_interval_us{500};  ///< sleep between busy reads on the driver thread (0 in tests)
};

/// The LIDAR-Lite v3 driver; each measure() is one full acquisition cycle.
class LidarLiteI2c final : public RangeSensor {
 public:
  LidarLiteI2c(hal::I2cBus& bus, const Clock& clock, LidarLiteOptions options = {});
  ~LidarLiteI2c() override;
  [[nodiscard]] std::string_view driver() const override { return "lidarlite"; }
  /// Identifies the unit: status reports health OK, and one acquisition completes with the busy
  /// bit clearing and a distance inside 0–40 m.
  Status probe() override;

 protected:
  Status init() override;
  Result<std::optional<RangeReading>> measure() override;

 private:
  Result<uint16_t> acquire_cm();
  hal::I2cBus& bus_;
  LidarLiteOptions options_;
};

}  // namespace vn::rangefinder
