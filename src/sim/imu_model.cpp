#include "sim/imu_model.hpp"

#include <cmath>

namespace vn::sim {

Status validate(const ImuNoiseOptions& o, const char* prefix) {
  const std::pair<const char*, double> fields[] = {{"gyro_noise_density", o.gyro_noise_density},
                                                   {"gyro_random_walk", o.gyro_random_walk},
                                                   {"accel_noise_density", o.accel_noise_density},
                                                   {"accel_random_walk", o.accel_random_walk}};
  for (const auto& [name, value] : fields) {
    if (!std::isfinite(value) || value < 0.0 || value > 10.0) {
      return fail(ErrorCode::kOutOfRange, "{}.{}: must be in [0, 10], got {}", prefix, name, value);
    }
  }
  if (!o.gyro_bias_initial.allFinite() || o.gyro_bias_initial.norm() > 1.0) {
    return fail(ErrorCode::kOutOfRange, "{}.gyro_bias_initial: must be finite, |b| <= 1 rad/s",
                prefix);
  }
  if (!o.accel_bias_initial.allFinite() || o.accel_bias_initial.norm() > 5.0) {
    return fail(ErrorCode::kOutOfRange, "{}.accel_bias_initial: must be finite, |b| <= 5 m/s^2",
                prefix);
  }
  return ok();
}

ImuModel::ImuModel(const ImuNoiseOptions& options, double rate_hz, uint64_t seed)
    : opt_(options),
      dt_(1.0 / rate_hz),
      rng_(seed),
      bg_(options.gyro_bias_initial),
      ba_(options.accel_bias_initial) {}

ImuSample ImuModel::measure(int64_t t_ns, const Vec3& omega_body_true,
                            const Vec3& specific_force_true) {
  const double sqrt_dt = std::sqrt(dt_);
  ImuSample s;
  s.t_sample_ns = t_ns;
  // Draw order is fixed (gyro noise, accel noise, gyro walk, accel walk) for determinism.
  s.gyro_rad_s = omega_body_true + bg_ + opt_.gyro_noise_density / sqrt_dt * normal3();
  s.accel_m_s2 = specific_force_true + ba_ + opt_.accel_noise_density / sqrt_dt * normal3();
  bg_ += opt_.gyro_random_walk * sqrt_dt * normal3();
  ba_ += opt_.accel_random_walk * sqrt_dt * normal3();
  return s;
}

}  // namespace vn::sim
