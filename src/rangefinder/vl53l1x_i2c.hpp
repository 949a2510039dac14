#pragma once
// ST VL53L1X on I2C 0x29 (DESIGN §8): 16-bit register addresses MSB first with repeated start,
// boot wait, the ST default configuration block from 0x2D, continuous ranging, data-ready
// polling and interrupt clear; range in mm at 0x0096; long mode ≤ 4 m.

#include <array>
#include <cstdint>

#include "hal/i2c_bus.hpp"
#include "rangefinder/base.hpp"

namespace vn::rangefinder {

/// Registers of the VL53L1X (names as in ST's ULD API, STSW-IMG009).
namespace vl53l1x {
inline constexpr uint8_t kAddress = 0x29;
inline constexpr uint16_t kRegVhvTimeoutLoopBound = 0x0008;
inline constexpr uint16_t kRegVhvStart = 0x000B;
inline constexpr uint16_t kRegGpioHvMuxCtrl =
    0x0030;  ///< bit 4: interrupt polarity (0 = active high)
inline constexpr uint16_t kRegGpioTioHvStatus = 0x0031;  ///< bit 0: interrupt line
inline constexpr uint16_t kRegInterruptClear = 0x0086;
inline constexpr uint16_t kRegModeStart = 0x0087;  ///< 0x40 start continuous, 0x00 stop
inline constexpr uint16_t kRegRangeStatus = 0x0089;
inline constexpr uint16_t kRegRangeMm = 0x0096;
inline constexpr uint16_t kRegSignalRate = 0x0098;
inline constexpr uint16_t kRegSystemStatus = 0x00E5;  ///< bit 0 set once booted
inline constexpr uint16_t kRegModelId = 0x010F;       ///< reads 0xEACC (model 0xEA, type 0xCC)
inline constexpr uint16_t kModelId = 0xEACC;
inline constexpr uint16_t kDefaultConfigStart = 0x002D;
/// ST's VL51L1X_DEFAULT_CONFIGURATION, written to 0x2D…0x87 before ranging (long distance
/// mode, 100 ms timing budget). Source: ST VL53L1X ULD API, VL53L1X_api.c (STSW-IMG009), as
/// carried in github.com/Phat-sv/VL53L1X_sensor_STM32 VL53L1X_api.c.
extern const std::array<uint8_t, 91> kDefaultConfiguration;
/// ULD's mapping from the raw range status (low 5 bits of 0x0089) to its error code;
/// 0 = valid, 255 = undefined.
extern const std::array<uint8_t, 24> kRangeStatusMap;
}  // namespace vl53l1x

/// Options of the VL53L1X driver.
struct Vl53l1xOptions {
  RangeSensorOptions base{.poll_period_ns = 10'000'000};  ///< data-ready is polled this often
  uint8_t address{vl53l1x::kAddress};                     ///< 7-bit I2C address
  int max_boot_polls{100};                                ///< boot-status reads before giving up
  int max_ready_polls{100};    ///< data-ready reads during the init calibration ranging
  int poll_interval_us{1000};  ///< sleep between boot / ready polls in init (0 in tests)
  int64_t no_data_timeout_ns{500'000'000};  ///< continuous mode silent this long is an error
};

/// The VL53L1X driver in continuous long-distance mode.
class Vl53l1xI2c final : public RangeSensor {
 public:
  Vl53l1xI2c(hal::I2cBus& bus, const Clock& clock, Vl53l1xOptions options = {});
  ~Vl53l1xI2c() override;
  [[nodiscard]] std::string_view driver() const override { return "vl53l1x"; }
  /// Reads the model id at 0x010F and requires 0xEACC.
  Status probe() override;

 protected:
  /// Boot wait, default configuration, ULD's VHV calibration ranging, then continuous start.
  Status init() override;
  /// Non-blocking: nullopt unless the data-ready line says a new range is waiting.
  Result<std::optional<RangeReading>> measure() override;

 private:
  Result<bool> data_ready();
  void pause() const;
  hal::I2cBus& bus_;
  Vl53l1xOptions options_;
  int64_t last_data_ns_{0};
};

}  // namespace vn::rangefinder
