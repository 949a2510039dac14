#pragma once
// Bosch BMI088 on I2C (DESIGN §8): accelerometer at 0x18/0x19 (chip id 0x1E), gyroscope at
// 0x68/0x69 (chip id 0x0F); the accelerometer must be woken (0x7C←0x00, 0x7D←0x04); data
// little-endian at 0x12–0x17 (accel) and 0x02–0x07 (gyro); polled at ~400 Hz on its own thread,
// with a gyro bias estimated at start-up while the vehicle is still.

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <thread>

#include "core/geometry.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "hal/i2c_bus.hpp"
#include "imu/imu_source.hpp"

namespace vn::imu {

/// Registers and constants of the BMI088 (Bosch datasheet BST-BMI088-DS001).
namespace bmi088 {
inline constexpr uint8_t kAccelAddr = 0x18;  ///< SDO1 low (0x19 when high)
inline constexpr uint8_t kGyroAddr = 0x68;   ///< SDO2 low (0x69 when high)
inline constexpr uint8_t kRegChipId = 0x00;  ///< both parts
inline constexpr uint8_t kAccelChipId = 0x1E;
inline constexpr uint8_t kGyroChipId = 0x0F;
inline constexpr uint8_t kRegAccData = 0x12;     ///< ACC_X_LSB … ACC_Z_MSB
inline constexpr uint8_t kRegAccConf = 0x40;     ///< bandwidth | ODR
inline constexpr uint8_t kRegAccRange = 0x41;    ///< 0 ±3 g, 1 ±6 g, 2 ±12 g, 3 ±24 g
inline constexpr uint8_t kRegAccPwrConf = 0x7C;  ///< 0x00 active, 0x03 suspend
inline constexpr uint8_t kRegAccPwrCtrl = 0x7D;  ///< 0x04 accelerometer on
inline constexpr uint8_t kRegGyroData = 0x02;    ///< RATE_X_LSB … RATE_Z_MSB
inline constexpr uint8_t kRegGyroRange = 0x0F;   ///< 0 ±2000 °/s … 4 ±125 °/s
inline constexpr uint8_t kRegGyroBandwidth = 0x10;
inline constexpr uint8_t kAccConf400Hz = 0xAA;   ///< normal filter, 400 Hz ODR
inline constexpr uint8_t kGyroBw400Hz47 = 0x03;  ///< 400 Hz ODR, 47 Hz filter
/// Accelerometer LSB per g for a range code: 32768 / (1.5 · 2^(range+1)) (datasheet §5.3.4:
/// accel_mg = raw / 32768 · 1000 · 2^(range+1) · 1.5).
double accel_lsb_per_g(uint8_t range_code);
/// Gyroscope LSB per °/s for a range code: 16.384 at ±2000 °/s, doubling per step.
double gyro_lsb_per_dps(uint8_t range_code);
}  // namespace bmi088

/// Options of the BMI088 driver.
struct Bmi088Options {
  ImuHealthOptions health{};               ///< rate / staleness policy
  uint8_t accel_addr{bmi088::kAccelAddr};  ///< 0x18 or 0x19
  uint8_t gyro_addr{bmi088::kGyroAddr};    ///< 0x68 or 0x69
  uint8_t accel_range{0x01};          ///< ±6 g: headroom for vibration without losing resolution
  uint8_t gyro_range{0x00};           ///< ±2000 °/s: flips and rolls must not clip
  int64_t poll_period_ns{2'500'000};  ///< 400 Hz, the configured ODR
  int wake_delay_us{5000};  ///< after power-control writes (datasheet: wait before use); 0 in tests
  int bias_samples{400};    ///< still samples averaged for the start-up gyro bias (1 s)
  double still_gyro_rad_s{0.03};       ///< deviation from the window mean allowed while "still"
  double still_accel_m_s2{0.5};        ///< | |a| − g | allowed while "still"
  Mat3 R_body_chip{Mat3::Identity()};  ///< chip axes into body FLU (mounting)
  int reinit_after_errors{5};          ///< consecutive read failures before waking the chip again
};

/// The start-up gyro bias estimate.
struct GyroBias {
  bool ready{false};              ///< a still window completed
  Vec3 bias_rad_s{Vec3::Zero()};  ///< subtracted from every sample once ready
  int samples{0};                 ///< samples in the current window
  int restarts{0};                ///< windows abandoned because the vehicle moved
};

/// The BMI088 driver.
class Bmi088I2c final : public ImuSource {
 public:
  Bmi088I2c(hal::I2cBus& bus, const Clock& clock, Bmi088Options options = {});
  ~Bmi088I2c() override;
  [[nodiscard]] std::string_view name() const override { return "bmi088_i2c"; }

  /// Reads both chip ids (no writes). kNotFound names the part and what it read.
  Status probe();
  /// Probe, wake the accelerometer, set ranges and rates, read the ranges back.
  Status init();
  /// One poll: read accel + gyro, scale, rotate, subtract bias, emit. Inits first if needed.
  Status step();
  /// Starts the ~400 Hz polling thread. Idempotent.
  void start() override;
  /// Stops and joins it. Idempotent.
  void stop() override;
  /// Current bias estimate.
  [[nodiscard]] GyroBias bias() const;
  /// Forgets the bias and estimates it again (the recalibrate_imu_biases event).
  bool recalibrate_bias() override;

 private:
  void update_bias(const Vec3& gyro_raw_rad_s, const Vec3& accel_m_s2);
  void run();

  hal::I2cBus& bus_;
  const Clock& clock_;
  Bmi088Options options_;
  bool initialised_{false};
  int consecutive_errors_{0};
  double accel_scale_{0.0};  ///< m/s² per LSB
  double gyro_scale_{0.0};   ///< rad/s per LSB

  mutable std::mutex bias_mutex_;
  GyroBias bias_;
  Vec3 window_sum_{Vec3::Zero()};
  Vec3 window_min_{Vec3::Zero()};
  Vec3 window_max_{Vec3::Zero()};

  std::mutex run_mutex_;
  std::condition_variable run_cv_;
  bool running_{false};
  std::thread thread_;
};

}  // namespace vn::imu
