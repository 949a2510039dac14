// The online gyro-bias estimate on synthetic IMU streams and flow measurements: a hovering
// vehicle with a known bias converges to it, also while tilting into its own drift (where the
// accelerometer reads thrust, not gravity); real steady rotations (roll, slow turn, yaw spin)
// are not absorbed; no flow → no horizontal guess; the bound and reset hold.
#include <gtest/gtest.h>

#include <random>

#include "core/time.hpp"
#include "estimators/gyro_bias.hpp"

namespace vn::estimators {
namespace {

constexpr double kG = 9.80665;
const Vec3 kAxisDown(0, 0, -1);  // optical axis of a downward camera, body FLU

Mat3 rot_y(double a) {
  return Eigen::AngleAxisd(a, Vec3::UnitY()).toRotationMatrix();
}

// A multirotor at distance d over the ground. Either it rotates at a constant rate `omega` in
// place (accelerometer = gravity in the body), or it drifts along world x with acceleration
// drift_accel·sin(w t), pitched so the thrust points along its acceleration (the accelerometer
// then reads only body z). Gyro = true rate + bias, white noise everywhere. At 30 fps it gets the
// flow velocity made with the raw gyro (v + d·(b_y, −b_x)) and the image rotation about its axis.
struct Stream {
  Vec3 omega{Vec3::Zero()};
  Vec3 bias{Vec3::Zero()};
  double drift_accel{0.0};  // [m/s²]
  double drift_w{0.83};     // [rad/s]
  double drift_v0{0.0};     // constant part of the drift velocity [m/s]
  bool frames{true};
  double distance_m{1.0};
  double gyro_noise{0.002};      // per-sample std [rad/s] at 400 Hz
  double accel_noise{0.02};      // per-sample std [m/s²]
  double image_noise{2e-4};      // per-frame std of the image rotation [rad]
  double velocity_noise{0.003};  // per-frame std of the flow velocity [m/s]
  double image_rot_scale{1.0};   // image rotation scale error (1 = exact)

  // Runs `seconds` from t0_s (later runs on one estimator continue the clock).
  void run(GyroBiasEstimator& est, double seconds, double t0_s = 2.0, uint32_t seed = 7) const {
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    const int64_t t0 = s_to_ns(t0_s);
    const int64_t imu_dt = 2'500'000;
    const int64_t frame_dt = 33'333'333;
    int64_t next_frame = t0 + frame_dt;
    Vec3 gyro_sum = Vec3::Zero();
    int64_t frame_start = t0;
    for (int64_t t = t0; t <= t0 + s_to_ns(seconds); t += imu_dt) {
      const double tau = ns_to_s(t - t0);
      Mat3 r_world_body;
      Vec3 rate;
      Vec3 f_body;
      Vec3 v_body;
      if (drift_accel != 0.0 || drift_v0 != 0.0) {
        const double a = drift_accel * std::sin(drift_w * tau);
        const double a_dot = drift_accel * drift_w * std::cos(drift_w * tau);
        const double pitch = std::atan(a / kG);
        r_world_body = rot_y(pitch);
        rate = Vec3(0, a_dot * kG / (kG * kG + a * a), 0);
        f_body = Vec3(0, 0, std::hypot(a, kG));
        const Vec3 v_world(drift_v0 + drift_accel / drift_w * (1.0 - std::cos(drift_w * tau)), 0,
                           0);
        v_body = r_world_body.transpose() * v_world;
      } else {
        r_world_body = exp_so3(omega * tau);
        rate = omega;
        f_body = r_world_body.transpose() * Vec3(0, 0, kG);
        v_body = Vec3::Zero();
      }
      ImuSample s;
      s.t_sample_ns = t;
      s.gyro_rad_s = rate + bias + gyro_noise * Vec3(n(rng), n(rng), n(rng));
      s.accel_m_s2 = f_body + accel_noise * Vec3(n(rng), n(rng), n(rng));
      est.add_imu(s);
      if (t > t0) gyro_sum += s.gyro_rad_s * ns_to_s(imu_dt);
      if (frames && t >= next_frame) {
        const double dt = ns_to_s(t - frame_start);
        const double axis_rot = image_rot_scale * rate.dot(kAxisDown) * dt + image_noise * n(rng);
        est.add_axis_rotation(dt, gyro_sum, axis_rot, kAxisDown);
        const Vec2 v_raw = v_body.head<2>() + distance_m * Vec2(bias.y(), -bias.x()) +
                           velocity_noise * Vec2(n(rng), n(rng));
        est.add_flow_velocity(v_raw, distance_m, 0.5 * dt);
        gyro_sum.setZero();
        frame_start = t;
        next_frame += frame_dt;
      }
    }
  }
};

TEST(GyroBias, HoveringVehicleConvergesToAKnownBias) {
  for (const Vec3& b : {Vec3(0.004, -0.006, 0.002), Vec3(-0.015, 0.010, -0.008)}) {
    GyroBiasEstimator est;
    Stream{.bias = b}.run(est, 20.0);
    EXPECT_NEAR(est.bias().x(), b.x(), 3e-4) << b.transpose();
    EXPECT_NEAR(est.bias().y(), b.y(), 3e-4) << b.transpose();
    EXPECT_NEAR(est.bias().z(), b.z(), 3e-4) << b.transpose();
  }
}

TEST(GyroBias, StartUpBiasIsUsableAfterTheFirstSeconds) {
  GyroBiasEstimator est;
  const Vec3 b(0.005, -0.004, 0.003);
  Stream{.bias = b}.run(est, 4.0);
  EXPECT_LT((est.bias() - b).norm(), 0.2 * b.norm()) << est.bias().transpose();
}

TEST(GyroBias, TiltingIntoItsOwnDriftStillConverges) {
  // Drift accelerating at ±0.03 m/s² with the thrust along it: the tilt changes at ≈2 mrad/s,
  // as large as the bias, and the accelerometer never sees it (reads body z only).
  GyroBiasEstimator est;
  const Vec3 b(-0.005, 0.004, 0.001);
  Stream{.bias = b, .drift_accel = 0.03, .drift_v0 = -0.04}.run(est, 10.0);
  EXPECT_NEAR(est.bias().x(), b.x(), 5e-4);
  EXPECT_NEAR(est.bias().y(), b.y(), 5e-4);
  EXPECT_NEAR(est.bias().z(), b.z(), 5e-4);
}

TEST(GyroBias, ConstantDriftIsNotBias) {
  // 5 cm/s at 1 m is 50 mrad/s of image motion; it must stay velocity.
  GyroBiasEstimator est;
  const Vec3 b(0.002, 0.003, 0.0);
  Stream{.bias = b, .drift_v0 = 0.05}.run(est, 10.0);
  EXPECT_NEAR(est.bias().x(), b.x(), 5e-4);
  EXPECT_NEAR(est.bias().y(), b.y(), 5e-4);
}

TEST(GyroBias, WithoutFlowNothingIsGuessed) {
  GyroBiasEstimator est;
  Stream{.bias = Vec3(-0.004, 0.006, 0.01), .frames = false}.run(est, 10.0);
  EXPECT_EQ(est.bias(), Vec3::Zero());
  EXPECT_GT(est.horizontal_std().minCoeff(), 0.005);
}

// 8 s hovering with bias b (learned), then `motion` with the same bias: the estimate does not
// move toward the motion's rate.
void expect_kept(const Stream& motion, double seconds) {
  const Vec3 b(0.003, -0.004, 0.002);
  GyroBiasEstimator est;
  Stream{.bias = b}.run(est, 8.0);
  const Vec3 learned = est.bias();
  ASSERT_LT((learned - b).norm(), 1e-3) << learned.transpose();
  Stream m = motion;
  m.bias = b;
  m.run(est, seconds, 12.0);
  EXPECT_LT((est.bias() - learned).norm(), 4e-4) << est.bias().transpose();
  EXPECT_LT((est.bias() - b).norm(), 1e-3) << est.bias().transpose();
}

TEST(GyroBias, SteadyRollIsNotAbsorbed) {
  // 0.05 rad/s for 6 s: 0.3 rad of roll, as long as a multirotor can keep rolling one way.
  expect_kept(Stream{.omega = Vec3(0.05, 0, 0)}, 6.0);
}

TEST(GyroBias, SlowSteadyTurnIsNotAbsorbed) {
  expect_kept(Stream{.omega = Vec3(0, 0, 0.03)}, 20.0);
}

TEST(GyroBias, YawSpinIsNotAbsorbed) {
  // With a 1 % scale error in the image rotation the spin would look like 20 mrad/s of bias.
  expect_kept(Stream{.omega = Vec3(0, 0, 2.0), .image_rot_scale = 1.01}, 15.0);
}

TEST(GyroBias, EstimateIsBoundedAndResets) {
  GyroBiasOptions o;
  GyroBiasEstimator est(o);
  Stream{.bias = Vec3(0.06, 0, 0.06)}.run(est, 10.0);
  EXPECT_LE(std::abs(est.bias().x()), o.max_bias_rad_s + 1e-12);
  EXPECT_LE(std::abs(est.bias().z()), o.max_bias_rad_s + 1e-12);
  EXPECT_GT(std::abs(est.bias().x()), 0.5 * o.max_bias_rad_s);
  est.reset();
  EXPECT_EQ(est.bias(), Vec3::Zero());
}

TEST(GyroBias, DisabledStaysZero) {
  GyroBiasEstimator est(GyroBiasOptions{.enabled = false});
  Stream{.bias = Vec3(0.01, 0.01, 0.01)}.run(est, 5.0);
  EXPECT_EQ(est.bias(), Vec3::Zero());
}

}  // namespace
}  // namespace vn::estimators
