// IMU: gravity at rest, consistency with the trajectory, noise and bias random-walk statistics.
#include <gtest/gtest.h>

#include "core/time.hpp"
#include "sim/simulator.hpp"
#include "sim_test_util.hpp"

namespace vn::sim {
namespace {

SimOptions noiseless(const std::string& trajectory) {
  SimOptions o;
  o.trajectory = trajectory;
  o.imu.gyro_noise_density = 0.0;
  o.imu.gyro_random_walk = 0.0;
  o.imu.accel_noise_density = 0.0;
  o.imu.accel_random_walk = 0.0;
  o.imu.gyro_bias_initial.setZero();
  o.imu.accel_bias_initial.setZero();
  return o;
}

TEST(SimImu, AtRestReadsPlusGOnZAndZeroRateWithinNoise) {
  test::TempDir dir("imu_rest");
  const auto file = test::write_pose_file(dir.path() / "still.txt", 6.0, 50.0, [](double) {
    return test::yaw_pose(Vec3(1.0, 2.0, 1.5), 0.7);
  });
  SimOptions o;  // default noise, zero bias
  o.trajectory = "file:" + file.string();
  o.file_attitude = true;
  o.duration_s = 5.0;
  o.imu.gyro_bias_initial.setZero();
  o.imu.accel_bias_initial.setZero();
  o.imu.gyro_random_walk = 0.0;
  o.imu.accel_random_walk = 0.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim) << sim.error().describe();
  const auto samples = sim->imu_until(sim->end_ns());
  ASSERT_EQ(samples.size(), 2001U);
  Vec3 gyro = Vec3::Zero();
  Vec3 accel = Vec3::Zero();
  for (const auto& s : samples) {
    gyro += s.gyro_rad_s;
    accel += s.accel_m_s2;
  }
  const auto n = static_cast<double>(samples.size());
  gyro /= n;
  accel /= n;
  // Standard error of the mean: density·√rate/√n.
  const double se_g = o.imu.gyro_noise_density * std::sqrt(o.imu_rate_hz / n);
  const double se_a = o.imu.accel_noise_density * std::sqrt(o.imu_rate_hz / n);
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(gyro[i]), 5 * se_g) << i;
  EXPECT_LT(std::abs(accel.x()), 5 * se_a);
  EXPECT_LT(std::abs(accel.y()), 5 * se_a);
  EXPECT_NEAR(accel.z(), 9.81, 5 * se_a);
}

TEST(SimImu, TiltedAtRestSeesGravityInTheBodyFrame) {
  test::TempDir dir("imu_tilt");
  const double roll = 0.3;
  const auto file = test::write_pose_file(dir.path() / "tilt.txt", 3.0, 50.0, [&](double) {
    Iso3 T = Iso3::Identity();
    T.linear() = Eigen::AngleAxisd(roll, Vec3::UnitX()).toRotationMatrix();
    T.translation() = Vec3(0, 0, 2);
    return T;
  });
  SimOptions o = noiseless("file:" + file.string());
  o.file_attitude = true;
  o.duration_s = 1.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const auto s = sim->imu_until(sim->start_ns() + 100'000'000);
  ASSERT_FALSE(s.empty());
  // Rolled right-wing-down by +roll about x: up is (0, sin, cos) in body.
  EXPECT_LT((s[0].accel_m_s2 - 9.81 * Vec3(0, std::sin(roll), std::cos(roll))).norm(), 1e-9);
  EXPECT_LT(s[0].gyro_rad_s.norm(), 1e-9);
}

TEST(SimImu, IntegratedGyroReproducesTheTrajectoryRotation) {
  SimOptions o = noiseless("aggressive");
  o.speed_m_s = 4.0;
  o.yaw_rate_rad_s = 2.5;
  o.duration_s = 5.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const auto samples = sim->imu_until(sim->end_ns());
  ASSERT_EQ(samples.size(), 2001U);
  Mat3 r = sim->truth_at(samples.front().t_sample_ns).T_world_body.linear();
  double max_rate = 0.0;
  for (size_t i = 0; i + 1 < samples.size(); ++i) {
    const double dt = ns_to_s(samples[i + 1].t_sample_ns - samples[i].t_sample_ns);
    const Vec3 w_mid = 0.5 * (samples[i].gyro_rad_s + samples[i + 1].gyro_rad_s);
    r = r * exp_so3(w_mid * dt);
    max_rate = std::max(max_rate, samples[i].gyro_rad_s.norm());
  }
  const Mat3 truth = sim->truth_at(samples.back().t_sample_ns).T_world_body.linear();
  EXPECT_GT(max_rate, 2.0);  // a real test: it rotated a lot
  EXPECT_LT(log_so3(r.transpose() * truth).norm(), 2e-3);
}

TEST(SimImu, IntegratedAccelReproducesVelocityAndPosition) {
  // Strapdown with the true attitude: v' = R f + g. Catches sign errors of g and frame mix-ups.
  SimOptions o = noiseless("figure8");
  o.speed_m_s = 3.0;
  o.duration_s = 4.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const auto samples = sim->imu_until(sim->end_ns());
  const GroundTruth first = sim->truth_at(samples.front().t_sample_ns);
  Vec3 v = first.v_world_m_s;
  Vec3 p = first.T_world_body.translation();
  auto accel_world = [&](const ImuSample& s) {
    return Vec3(sim->truth_at(s.t_sample_ns).T_world_body.linear() * s.accel_m_s2 +
                Vec3(0, 0, -9.81));
  };
  for (size_t i = 0; i + 1 < samples.size(); ++i) {
    const double dt = ns_to_s(samples[i + 1].t_sample_ns - samples[i].t_sample_ns);
    const Vec3 a0 = accel_world(samples[i]);
    const Vec3 a1 = accel_world(samples[i + 1]);
    p += v * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt;
    v += 0.5 * (a0 + a1) * dt;
  }
  const GroundTruth last = sim->truth_at(samples.back().t_sample_ns);
  EXPECT_LT((v - last.v_world_m_s).norm(), 1e-3);
  EXPECT_LT((p - last.T_world_body.translation()).norm(), 1e-3);
  EXPECT_GT((last.T_world_body.translation() - first.T_world_body.translation()).norm(), 1.0);
}

TEST(SimImu, WhiteNoiseStdMatchesTheDensityAtTheRate) {
  SimOptions o = noiseless("hover");
  o.imu.gyro_noise_density = 0.01;
  o.imu.accel_noise_density = 0.1;
  o.imu_rate_hz = 200.0;
  o.duration_s = 50.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  double sg = 0.0;
  double sa = 0.0;
  size_t n = 0;
  for (const auto& s : sim->imu_until(sim->end_ns())) {
    const double tau = ns_to_s(s.t_sample_ns - sim->start_ns());
    sg += (s.gyro_rad_s - sim->trajectory().omega_body(tau)).squaredNorm();
    sa += (s.accel_m_s2 - sim->trajectory().specific_force_body(tau)).squaredNorm();
    ++n;
  }
  const double std_g = std::sqrt(sg / (3.0 * static_cast<double>(n)));
  const double std_a = std::sqrt(sa / (3.0 * static_cast<double>(n)));
  EXPECT_NEAR(std_g, 0.01 * std::sqrt(200.0), 0.03 * 0.01 * std::sqrt(200.0));
  EXPECT_NEAR(std_a, 0.1 * std::sqrt(200.0), 0.03 * 0.1 * std::sqrt(200.0));
}

TEST(SimImu, BiasRandomWalkGrowsWithTheSquareRootOfTime) {
  SimOptions o = noiseless("hover");
  o.imu.gyro_random_walk = 0.01;
  o.imu.accel_random_walk = 0.05;
  o.imu.gyro_bias_initial = Vec3(0.01, -0.02, 0.03);
  o.duration_s = 200.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const auto samples = sim->imu_until(sim->end_ns());
  ASSERT_EQ(samples.size(), 80001U);
  // With white noise off, measurement − truth is the bias itself.
  std::vector<Vec3> bg;
  std::vector<Vec3> ba;
  for (const auto& s : samples) {
    const double tau = ns_to_s(s.t_sample_ns - sim->start_ns());
    bg.push_back(s.gyro_rad_s - sim->trajectory().omega_body(tau));
    ba.push_back(s.accel_m_s2 - sim->trajectory().specific_force_body(tau));
  }
  EXPECT_LT((bg.front() - o.imu.gyro_bias_initial).norm(), 1e-9);
  // Var(b(t+T) − b(t)) = σ²·T over non-overlapping 1 s windows (600 increments over 3 axes).
  const size_t lag = 400;
  double vg = 0.0;
  double va = 0.0;
  size_t m = 0;
  for (size_t i = 0; i + lag < bg.size(); i += lag) {
    vg += (bg[i + lag] - bg[i]).squaredNorm();
    va += (ba[i + lag] - ba[i]).squaredNorm();
    m += 3;
  }
  vg /= static_cast<double>(m);
  va /= static_cast<double>(m);
  EXPECT_NEAR(vg, 0.01 * 0.01, 0.2 * 0.01 * 0.01);
  EXPECT_NEAR(va, 0.05 * 0.05, 0.2 * 0.05 * 0.05);
  // Increments are independent: lag-1 correlation of successive 1 s increments is ~0.
  double c = 0.0;
  double s2 = 0.0;
  for (size_t i = 0; i + 2 * lag < bg.size(); i += lag) {
    const Vec3 d0 = bg[i + lag] - bg[i];
    const Vec3 d1 = bg[i + 2 * lag] - bg[i + lag];
    c += d0.dot(d1);
    s2 += d0.squaredNorm();
  }
  EXPECT_LT(std::abs(c / s2), 0.15);
}

}  // namespace
}  // namespace vn::sim
