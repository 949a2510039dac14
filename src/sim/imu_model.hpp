#pragma once
// Gyro/accel measurement model: white noise + bias random walk (Kalibr/EuRoC continuous-time
// densities), discretised at the sample rate.

#include <cstdint>

#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "sim/rng.hpp"

namespace vn::sim {

/// IMU noise; densities are continuous-time, as in a Kalibr imu.yaml.
struct ImuNoiseOptions {
  double gyro_noise_density{1.7e-4};   ///< [rad/s/√Hz] white noise (EuRoC ADIS16448 value)
  double gyro_random_walk{2.0e-5};     ///< [rad/s²/√Hz] bias diffusion
  double accel_noise_density{2.0e-3};  ///< [m/s²/√Hz] white noise
  double accel_random_walk{3.0e-3};    ///< [m/s³/√Hz] bias diffusion
  Vec3 gyro_bias_initial{0.003, -0.002, 0.001};  ///< [rad/s] bias at the start
  Vec3 accel_bias_initial{0.05, -0.04, 0.03};    ///< [m/s²] bias at the start
};

/// Checks every field is finite and non-negative; message names "<prefix>.<field>".
Status validate(const ImuNoiseOptions& options, const char* prefix);

/// Turns true rate and specific force into noisy, biased samples, one step per sample.
/// Sample k reads bias b_k; then b_{k+1} = b_k + σ_rw·√dt·n. White noise std is σ_d/√dt.
class ImuModel {
 public:
  ImuModel(const ImuNoiseOptions& options, double rate_hz, uint64_t seed);

  /// The measurement at t_ns of the true body rate [rad/s] and specific force [m/s²].
  ImuSample measure(int64_t t_ns, const Vec3& omega_body_true, const Vec3& specific_force_true);
  /// Bias the next measure() will apply.
  [[nodiscard]] const Vec3& gyro_bias() const { return bg_; }
  [[nodiscard]] const Vec3& accel_bias() const { return ba_; }

 private:
  Vec3 normal3() { return {rng_.normal(), rng_.normal(), rng_.normal()}; }
  ImuNoiseOptions opt_;
  double dt_;
  Rng rng_;
  Vec3 bg_;
  Vec3 ba_;
};

}  // namespace vn::sim
