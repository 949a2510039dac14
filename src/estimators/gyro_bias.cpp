#include "estimators/gyro_bias.hpp"

#include <algorithm>
#include <cmath>

#include "core/time.hpp"

namespace vn::estimators {
namespace {

constexpr double kGravity = 9.80665;

Vec3 clamp_each(const Vec3& v, double bound) {
  return v.cwiseMax(Vec3::Constant(-bound)).cwiseMin(Vec3::Constant(bound));
}

}  // namespace

GyroBiasEstimator::GyroBiasEstimator(GyroBiasOptions options) : options_(options) {}

void GyroBiasEstimator::reset() {
  bias_.setZero();
  up_est_ = Vec3::UnitZ();
  up_init_ = false;
  last_imu_ns_.reset();
  learned_s_ = 0.0;
  axis_learned_s_ = 0.0;
  still_break();
}

void GyroBiasEstimator::clamp_bias() {
  bias_ = clamp_each(bias_, options_.max_bias_rad_s);
}

Vec3 GyroBiasEstimator::bias() const {
  if (!options_.enabled || learned_s_ < options_.min_learned_s) return Vec3::Zero();
  return bias_;
}

void GyroBiasEstimator::add_imu(const ImuSample& s) {
  if (!options_.enabled) return;
  if (last_imu_ns_ && s.t_sample_ns <= *last_imu_ns_) return;
  if (!s.gyro_rad_s.allFinite() || !s.accel_m_s2.allFinite()) return;
  const double a_norm = s.accel_m_s2.norm();
  if (!up_init_) {
    if (a_norm > 1e-3) {
      up_est_ = s.accel_m_s2 / a_norm;
      up_init_ = true;
      last_imu_ns_ = s.t_sample_ns;
    }
    return;
  }
  const double dt = ns_to_s(s.t_sample_ns - *last_imu_ns_);
  last_imu_ns_ = s.t_sample_ns;
  if (dt <= 0.0 || dt > 0.1) return;  // a gap: the tilt prediction over it means nothing

  const Vec3 omega = s.gyro_rad_s - bias_;
  Vec3 omega_corr = omega;
  const bool gravity_like =
      a_norm > 1e-3 && std::abs(a_norm / kGravity - 1.0) <= options_.gravity_tolerance;
  const bool slow = omega.norm() < options_.max_rate_rad_s &&
                    std::abs(omega.dot(up_est_)) < options_.max_vertical_rate_rad_s;
  if (gravity_like && slow) {
    const Vec3 a_unit = s.accel_m_s2 / a_norm;
    const Vec3 e = a_unit.cross(up_est_);  // rotation taking the predicted up to the measured one
    if (e.norm() > options_.releveling_rad) {
      // After a manoeuvre (thrust tilted, learning paused) the disagreement is the manoeuvre's,
      // not the gyro's: start over from the accelerometer instead of integrating it as bias.
      up_est_ = a_unit;
      return;
    }
    // PI loop on the tilt error. In steady state the proportional term cancels what the bias
    // estimate misses (b − bias_ = −kp·e), so that is the bias measurement, averaged over τ.
    const double tau = std::clamp(learned_s_, options_.tau_start_s, options_.tau_final_s);
    const double kp = 1.0 / options_.tilt_tau_s;
    omega_corr += kp * e;
    bias_ -= kp * e * (dt / tau);
    clamp_bias();
    learned_s_ += dt;
  }
  up_est_ = (up_est_ + up_est_.cross(omega_corr) * dt).normalized();
}

void GyroBiasEstimator::still_break() {
  still_gyro_rad_.setZero();
  still_s_ = 0.0;
}

void GyroBiasEstimator::add_frame_interval(double dt_s, const Vec3& gyro_delta_rad,
                                           double image_axis_rot_rad, const Vec2& image_shift_rad,
                                           const Vec3& axis_body) {
  if (!options_.enabled || !(dt_s > 0.0) || !gyro_delta_rad.allFinite() ||
      !std::isfinite(image_axis_rot_rad) || !image_shift_rad.allFinite()) {
    still_break();
    return;
  }
  const double axis_rate = image_axis_rot_rad / dt_s;
  // About the optical axis the image measures the true rate whatever the translation.
  if (std::abs(axis_rate) < options_.axis_max_rate_rad_s) {
    const double measured = std::clamp(gyro_delta_rad.dot(axis_body) / dt_s - axis_rate,
                                       -options_.max_bias_rad_s, options_.max_bias_rad_s);
    axis_learned_s_ += dt_s;
    const double tau = std::clamp(axis_learned_s_, options_.tau_start_s, options_.axis_tau_s);
    const double alpha = std::min(1.0, dt_s / tau);
    bias_ += alpha * (measured - bias_.dot(axis_body)) * axis_body;
    clamp_bias();
  }
  // Whole-image stillness: the camera neither translates nor rotates, so the gyro reads bias.
  const bool still = image_shift_rad.norm() / dt_s < options_.still_rate_rad_s &&
                     std::abs(axis_rate) < options_.still_rate_rad_s;
  const Vec3 rate = gyro_delta_rad / dt_s;
  // A gyro far beyond any plausible bias while the image is still is a real rotation hidden by
  // translation (flow = ω − v/h cancelling), not bias.
  if (!still || (rate.cwiseAbs().array() > options_.max_bias_rad_s).any()) {
    still_break();
    return;
  }
  still_gyro_rad_ += gyro_delta_rad;
  still_s_ += dt_s;
  if (still_s_ < options_.still_min_s) return;
  const Vec3 mean = still_gyro_rad_ / still_s_;
  const double alpha = std::min(1.0, dt_s / options_.still_tau_s);
  bias_ += alpha * (mean - bias_);
  clamp_bias();
  learned_s_ += dt_s;
}

}  // namespace vn::estimators
