#include "estimators/gyro_bias.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/time.hpp"

namespace vn::estimators {
namespace {

constexpr double kGravity = 9.80665;

}  // namespace

GyroBiasEstimator::GyroBiasEstimator(GyroBiasOptions options) : options_(options) {}

void GyroBiasEstimator::reset() {
  x_.setZero();
  P_.setZero();
  filter_init_ = false;
  has_velocity_ = false;
  last_imu_ns_.reset();
  last_gyro_.setZero();
  last_accel_h_.setZero();
  bias_axis_ = 0.0;
  axis_.setZero();
  axis_learned_s_ = 0.0;
}

void GyroBiasEstimator::init_filter(const Vec3& up) {
  x_.setZero();
  x_(2) = up.x();
  x_(3) = up.y();
  P_.setZero();
  P_(0, 0) = P_(1, 1) = 1.0;          // velocity unknown until the first flow velocity
  P_(2, 2) = P_(3, 3) = 0.05 * 0.05;  // tilt: the accelerometer's, thrust-tilted at most ~3°
  P_(4, 4) = P_(5, 5) = options_.prior_bias_std_rad_s * options_.prior_bias_std_rad_s;
  filter_init_ = true;
}

Vec2 GyroBiasEstimator::horizontal_std() const {
  if (!filter_init_) {
    return Vec2::Constant(options_.prior_bias_std_rad_s);
  }
  return Vec2(std::sqrt(P_(4, 4)), std::sqrt(P_(5, 5)));
}

Vec3 GyroBiasEstimator::bias() const {
  if (!options_.enabled) return Vec3::Zero();
  Vec3 b = Vec3::Zero();
  if (filter_init_ && has_velocity_ && horizontal_std().maxCoeff() < options_.apply_std_rad_s) {
    b.x() = x_(4);
    b.y() = x_(5);
  }
  // About the optical axis: b·axis is measured; solve for z given the horizontal part.
  if (axis_learned_s_ >= options_.axis_min_learned_s && std::abs(axis_.z()) > 0.5) {
    b.z() = (bias_axis_ - b.x() * axis_.x() - b.y() * axis_.y()) / axis_.z();
  }
  const double m = options_.max_bias_rad_s;
  return b.cwiseMax(Vec3::Constant(-m)).cwiseMin(Vec3::Constant(m));
}

void GyroBiasEstimator::add_imu(const ImuSample& s) {
  if (!options_.enabled) return;
  if (last_imu_ns_ && s.t_sample_ns <= *last_imu_ns_) return;
  if (!s.gyro_rad_s.allFinite() || !s.accel_m_s2.allFinite()) return;
  if (!filter_init_) {
    const double a = s.accel_m_s2.norm();
    if (a < 0.5 * kGravity) return;  // no usable "up" yet
    init_filter(s.accel_m_s2 / a);
    last_imu_ns_ = s.t_sample_ns;
    last_gyro_ = s.gyro_rad_s;
    return;
  }
  const double dt = ns_to_s(s.t_sample_ns - *last_imu_ns_);
  last_imu_ns_ = s.t_sample_ns;
  last_gyro_ = s.gyro_rad_s;
  if (dt <= 0.0 || dt > 0.1) {
    // A gap: nothing is known about how tilt and velocity moved over it.
    P_(0, 0) += 1.0;
    P_(1, 1) += 1.0;
    P_(2, 2) += 0.05 * 0.05;
    P_(3, 3) += 0.05 * 0.05;
    return;
  }
  const Vec3& w = s.gyro_rad_s;
  const Vec3& f = s.accel_m_s2;
  const double vx = x_(0), vy = x_(1), ux = x_(2), uy = x_(3), bx = x_(4), by = x_(5);
  const double uz = std::sqrt(std::max(0.0, 1.0 - ux * ux - uy * uy));
  // Body-frame kinematics (FLU): v̇ = f − g·up − ω×v, u̇p = up × (ω − b).
  const double ax = f.x() - kGravity * ux + w.z() * vy;
  const double ay = f.y() - kGravity * uy - w.z() * vx;
  last_accel_h_ = Vec2(ax, ay);
  x_(0) += ax * dt;
  x_(1) += ay * dt;
  x_(2) += (uy * w.z() - uz * (w.y() - by)) * dt;
  x_(3) += (uz * (w.x() - bx) - ux * w.z()) * dt;
  Mat6 a = Mat6::Zero();
  a(0, 1) = w.z();
  a(0, 2) = -kGravity;
  a(1, 0) = -w.z();
  a(1, 3) = -kGravity;
  a(2, 3) = w.z();
  a(2, 5) = uz;
  a(3, 2) = -w.z();
  a(3, 4) = -uz;
  const Mat6 F = Mat6::Identity() + a * dt;
  Vec6 q;
  q << options_.accel_noise * options_.accel_noise, options_.accel_noise * options_.accel_noise,
      options_.tilt_noise * options_.tilt_noise, options_.tilt_noise * options_.tilt_noise,
      options_.bias_walk * options_.bias_walk, options_.bias_walk * options_.bias_walk;
  P_ = F * P_ * F.transpose();
  P_.diagonal() += q * dt;
}

void GyroBiasEstimator::add_flow_velocity(const Vec2& v_raw_flu, double distance_m, double lag_s) {
  if (!options_.enabled || !filter_init_ || !v_raw_flu.allFinite() || !(distance_m > 0.0) ||
      !std::isfinite(lag_s)) {
    return;
  }
  // Fast rotation: a small timing or scale error in the flow is a large velocity error.
  if (last_gyro_.norm() > options_.max_update_rate_rad_s) return;
  Eigen::Matrix<double, 2, 6> H = Eigen::Matrix<double, 2, 6>::Zero();
  H(0, 0) = 1.0;
  H(0, 5) = distance_m;
  H(1, 1) = 1.0;
  H(1, 4) = -distance_m;
  const double sigma = options_.velocity_noise_m_s + options_.velocity_noise_per_m * distance_m;
  // The measurement is of the interval's middle, the state is at the newest IMU sample.
  const double lag_err = last_accel_h_.norm() * std::abs(lag_s);
  const Eigen::Matrix2d R = Eigen::Matrix2d::Identity() * (sigma * sigma + lag_err * lag_err);
  const Vec2 y = v_raw_flu - H * x_;
  const Eigen::Matrix2d S = H * P_ * H.transpose() + R;
  const Eigen::Matrix2d S_inv = S.inverse();
  const double gate = options_.innovation_gate_sigma;
  if (has_velocity_ && y.dot(S_inv * y) > gate * gate) return;
  const Eigen::Matrix<double, 6, 2> K = P_ * H.transpose() * S_inv;
  x_ += K * y;
  const Mat6 I_KH = Mat6::Identity() - K * H;
  P_ = I_KH * P_ * I_KH.transpose() + K * R * K.transpose();  // Joseph form: stays symmetric
  const double m = options_.max_bias_rad_s;
  x_(4) = std::clamp(x_(4), -m, m);
  x_(5) = std::clamp(x_(5), -m, m);
  has_velocity_ = true;
}

void GyroBiasEstimator::add_axis_rotation(double dt_s, const Vec3& gyro_delta_rad,
                                          double image_axis_rot_rad, const Vec3& axis_body) {
  if (!options_.enabled || !(dt_s > 0.0) || !gyro_delta_rad.allFinite() ||
      !std::isfinite(image_axis_rot_rad) || !(axis_body.norm() > 0.5)) {
    return;
  }
  const double rate = image_axis_rot_rad / dt_s;
  if (std::abs(rate) >= options_.axis_max_rate_rad_s) return;
  const Vec3 axis = axis_body.normalized();
  if (!axis_.isApprox(axis)) {
    axis_ = axis;  // a new mount: start over
    axis_learned_s_ = 0.0;
    bias_axis_ = 0.0;
  }
  const double measured = std::clamp(gyro_delta_rad.dot(axis) / dt_s - rate,
                                     -options_.max_bias_rad_s, options_.max_bias_rad_s);
  axis_learned_s_ += dt_s;
  const double tau = std::clamp(axis_learned_s_, options_.axis_tau_start_s, options_.axis_tau_s);
  bias_axis_ += std::min(1.0, dt_s / tau) * (measured - bias_axis_);
}

}  // namespace vn::estimators
