// The online gyro-bias estimate on synthetic IMU streams and frame intervals: a still vehicle
// with a known bias converges to it; real steady rotations (roll, slow turn, yaw spin, rotation
// hidden by translation) are not absorbed; the bound and reset hold.
#include <gtest/gtest.h>

#include <random>

#include "core/time.hpp"
#include "estimators/gyro_bias.hpp"

namespace vn::estimators {
namespace {

constexpr double kG = 9.80665;
const Vec3 kAxisDown(0, 0, -1);  // optical axis of a downward camera, body FLU

// A body rotating at a constant rate omega (body FLU) from level; accelerometer = gravity in
// the body (no linear acceleration), gyro = omega + bias, both with white noise. Frames at
// 30 fps report the image's camera rotation about the optical axis and an image shift.
struct Stream {
  Vec3 omega{Vec3::Zero()};
  Vec3 bias{Vec3::Zero()};
  Vec2 image_shift_rate{Vec2::Zero()};  // image translation [rad/s] (e.g. from drift)
  bool frames{true};
  double gyro_noise{0.002};   // per-sample std [rad/s] at 400 Hz
  double accel_noise{0.02};   // per-sample std [m/s²]
  double image_noise{2e-4};   // per-frame std of the image rotation [rad]
  double image_rot_scale{1.0};  // image rotation scale error (1 = exact)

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
      const Mat3 r_world_body = exp_so3(omega * ns_to_s(t - t0));
      ImuSample s;
      s.t_sample_ns = t;
      s.gyro_rad_s = omega + bias + gyro_noise * Vec3(n(rng), n(rng), n(rng));
      s.accel_m_s2 = r_world_body.transpose() * Vec3(0, 0, kG) +
                     accel_noise * Vec3(n(rng), n(rng), n(rng));
      est.add_imu(s);
      if (t > t0) gyro_sum += s.gyro_rad_s * ns_to_s(imu_dt);
      if (frames && t >= next_frame) {
        const double dt = ns_to_s(t - frame_start);
        const double axis_rot =
            image_rot_scale * omega.dot(kAxisDown) * dt + image_noise * n(rng);
        est.add_frame_interval(dt, gyro_sum, axis_rot, image_shift_rate * dt, kAxisDown);
        gyro_sum.setZero();
        frame_start = t;
        next_frame += frame_dt;
      }
    }
  }
};

TEST(GyroBias, StillVehicleConvergesToAKnownBias) {
  for (const Vec3& b : {Vec3(0.004, -0.006, 0.002), Vec3(-0.015, 0.010, -0.008)}) {
    GyroBiasEstimator est;
    Stream{.bias = b}.run(est, 20.0);
    EXPECT_NEAR(est.bias().x(), b.x(), 3e-4) << b.transpose();
    EXPECT_NEAR(est.bias().y(), b.y(), 3e-4) << b.transpose();
    EXPECT_NEAR(est.bias().z(), b.z(), 3e-4) << b.transpose();
  }
}

TEST(GyroBias, StartUpBiasIsUsableAfterTheFirstStillSeconds) {
  GyroBiasEstimator est;
  const Vec3 b(0.005, -0.004, 0.003);
  Stream{.bias = b}.run(est, 3.0);
  EXPECT_LT((est.bias() - b).norm(), 0.2 * b.norm()) << est.bias().transpose();
}

TEST(GyroBias, DriftingImageStillLearnsTheHorizontalAxesFromGravity) {
  // Image translating at 50 mrad/s (5 cm/s at 1 m): never still, so x/y come from gravity and
  // z from the image rotation about the optical axis.
  GyroBiasEstimator est;
  const Vec3 b(0.003, -0.002, 0.001);
  Stream{.bias = b, .image_shift_rate = Vec2(0.05, -0.03)}.run(est, 15.0);
  EXPECT_NEAR(est.bias().x(), b.x(), 3e-4);
  EXPECT_NEAR(est.bias().y(), b.y(), 3e-4);
  EXPECT_NEAR(est.bias().z(), b.z(), 3e-4);
}

TEST(GyroBias, WithoutFramesTheVerticalAxisIsNotGuessed) {
  GyroBiasEstimator est;
  const Vec3 b(-0.004, 0.006, 0.01);
  Stream{.bias = b, .frames = false}.run(est, 15.0);
  EXPECT_NEAR(est.bias().x(), b.x(), 3e-4);
  EXPECT_NEAR(est.bias().y(), b.y(), 3e-4);
  EXPECT_NEAR(est.bias().z(), 0.0, 1e-5);  // gravity says nothing about rotation about itself
}

// 5 s still with bias b (learned), then `motion` with the same bias: the estimate must stay b.
void expect_kept(const Stream& motion, double seconds) {
  const Vec3 b(0.003, -0.004, 0.002);
  GyroBiasEstimator est;
  Stream{.bias = b}.run(est, 5.0);
  ASSERT_LT((est.bias() - b).norm(), 1e-3) << est.bias().transpose();
  Stream m = motion;
  m.bias = b;
  m.run(est, seconds, 10.0);
  EXPECT_LT((est.bias() - b).norm(), 5e-4) << est.bias().transpose();
}

TEST(GyroBias, SteadyRollIsNotAbsorbed) {
  // A real 0.05 rad/s roll also turns gravity in the body: the accelerometer agrees with the gyro.
  expect_kept(Stream{.omega = Vec3(0.05, 0, 0), .frames = false}, 20.0);
}

TEST(GyroBias, SlowSteadyTurnIsNotAbsorbed) {
  // Yaw at 0.03 rad/s: the image sees the rotation about its axis, the gyro the same.
  GyroBiasEstimator est;
  const Vec3 b(0.002, 0.003, -0.004);
  Stream{.omega = Vec3(0, 0, 0.03), .bias = b}.run(est, 20.0);
  EXPECT_NEAR(est.bias().z(), b.z(), 5e-4);
  EXPECT_NEAR(est.bias().x(), b.x(), 5e-4);
  EXPECT_NEAR(est.bias().y(), b.y(), 5e-4);
}

TEST(GyroBias, YawSpinIsNotAbsorbed) {
  // With a 1 % scale error in the image rotation the spin would look like 20 mrad/s of bias.
  Stream spin{.omega = Vec3(0, 0, 2.0), .image_rot_scale = 1.01};
  expect_kept(spin, 15.0);
}

TEST(GyroBias, RotationHiddenByTranslationIsNotAbsorbed) {
  // The image is still (the roll's flow cancelled by sideways motion) but the gyro reads a rate
  // no bias could explain: not bias.
  expect_kept(Stream{.omega = Vec3(0.08, 0, 0)}, 10.0);
}

TEST(GyroBias, EstimateIsBoundedAndResets) {
  GyroBiasOptions o;
  GyroBiasEstimator est(o);
  Stream{.bias = Vec3(0.06, 0, 0)}.run(est, 10.0);
  EXPECT_LE(std::abs(est.bias().x()), o.max_bias_rad_s + 1e-12);
  EXPECT_GT(est.learned_s(), 0.0);
  est.reset();
  EXPECT_EQ(est.bias(), Vec3::Zero());
  EXPECT_EQ(est.learned_s(), 0.0);
}

TEST(GyroBias, DisabledStaysZero) {
  GyroBiasEstimator est(GyroBiasOptions{.enabled = false});
  Stream{.bias = Vec3(0.01, 0.01, 0.01)}.run(est, 5.0);
  EXPECT_EQ(est.bias(), Vec3::Zero());
}

}  // namespace
}  // namespace vn::estimators
