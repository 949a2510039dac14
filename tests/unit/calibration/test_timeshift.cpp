#include <gtest/gtest.h>

#include <cmath>

#include "calibration/testing/board_view.hpp"
#include "calibration/timeshift.hpp"

namespace vn::calibration {
namespace {

/// Rotation samples of a session, perturbed by `noise_rad` per axis (PnP-like noise).
std::vector<CameraRotationSample> rotations(const testing::Session& s, double noise_rad,
                                            uint64_t seed) {
  sim::Rng rng(seed);
  std::vector<CameraRotationSample> out;
  for (size_t i = 0; i < s.t_cam_ns.size(); ++i) {
    const Vec3 n(rng.normal(), rng.normal(), rng.normal());
    out.push_back({s.t_cam_ns[i], exp_so3(noise_rad * n) * s.T_cam_board[i].linear()});
  }
  return out;
}

testing::SessionOptions poses_only(double shift_s) {
  testing::SessionOptions o;
  o.render_images = false;
  o.timeshift_cam_imu_s = shift_s;
  return o;
}

double rotation_error_rad(const Mat3& a, const Mat3& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

TEST(Timeshift, RecoversKnownShiftAndRotation) {
  for (double shift : {-0.030, -0.046, 0.012}) {
    auto s = testing::simulate_session(poses_only(shift), 3);
    ASSERT_TRUE(s);
    auto r = estimate_timeshift(rotations(*s, 0.0005, 4), s->imu, TimeshiftOptions{});
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_NEAR(r->timeshift_cam_imu_s, shift, 0.001) << shift;
    const Mat3 truth = s->T_body_cam.linear().transpose();  // R_cam_imu
    EXPECT_LT(rotation_error_rad(r->R_cam_imu, truth), 0.01);
    EXPECT_LT(r->residual_rad_s, 0.05);
    EXPECT_GE(r->pairs, 15);
    // The gyro bias the fit implies is the simulator's initial bias (to its noise).
    EXPECT_LT((r->gyro_bias_rad_s - sim::ImuNoiseOptions{}.gyro_bias_initial).norm(), 0.01);
  }
}

TEST(Timeshift, FastMotionDefeatsGoldenSectionAloneButNotTheGrid) {
  auto o = poses_only(-0.030);
  o.sweep.base_hz = 8.0;  // hand shake: many oscillations inside the ±200 ms window
  o.sweep.roll_deg = 4.0;
  o.sweep.look_deg = 3.0;
  o.frame_interval_s = 1.0 / 30.0;
  o.frames = 30;
  int golden_failures = 0;
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    auto s = testing::simulate_session(o, seed);
    ASSERT_TRUE(s);
    const auto rot = rotations(*s, 0.0005, seed + 100);
    auto grid = estimate_timeshift(rot, s->imu, TimeshiftOptions{});
    ASSERT_TRUE(grid) << grid.error().message;
    EXPECT_NEAR(grid->timeshift_cam_imu_s, -0.030, 0.001) << "seed " << seed;
    TimeshiftOptions golden;
    golden.coarse_grid = false;
    auto g = estimate_timeshift(rot, s->imu, golden);
    ASSERT_TRUE(g);
    if (std::abs(g->timeshift_cam_imu_s + 0.030) > 0.003) {
      ++golden_failures;
      // It stopped in a side minimum: the residual there is much worse than the true one's.
      EXPECT_GT(g->residual_rad_s, 5.0 * grid->residual_rad_s);
    }
  }
  EXPECT_GE(golden_failures, 3);
}

TEST(Timeshift, ErrorsNameWhatIsMissing) {
  auto s = testing::simulate_session(poses_only(-0.03), 5);
  ASSERT_TRUE(s);
  const auto rot = rotations(*s, 0.0, 1);
  auto none = estimate_timeshift(rot, {}, TimeshiftOptions{});
  ASSERT_FALSE(none);
  EXPECT_NE(none.error().message.find("no IMU samples"), std::string::npos);
  // IMU only over the middle of the frames: too few pairs covered at every shift.
  std::vector<ImuSample> cut;
  for (const auto& m : s->imu) {
    if (m.t_sample_ns > s->t_cam_ns[5] && m.t_sample_ns < s->t_cam_ns[12]) cut.push_back(m);
  }
  auto short_imu = estimate_timeshift(rot, cut, TimeshiftOptions{});
  ASSERT_FALSE(short_imu);
  EXPECT_NE(short_imu.error().message.find("inside the IMU window"), std::string::npos);
  // A camera that does not rotate cannot show the offset.
  std::vector<CameraRotationSample> still = rot;
  for (auto& r : still) r.R_cam_board = rot[0].R_cam_board;
  auto st = estimate_timeshift(still, s->imu, TimeshiftOptions{});
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("barely rotates"), std::string::npos);
  // Out-of-order IMU stamps.
  auto shuffled = s->imu;
  std::swap(shuffled[10], shuffled[11]);
  auto order = estimate_timeshift(rot, shuffled, TimeshiftOptions{});
  ASSERT_FALSE(order);
  EXPECT_NE(order.error().message.find("imu[11]"), std::string::npos);
  TimeshiftOptions bad;
  bad.search_range_s = 2.0;
  EXPECT_FALSE(estimate_timeshift(rot, s->imu, bad));
}

TEST(Timeshift, GyroIntegrationMatchesConstantRate) {
  std::vector<ImuSample> imu;
  for (int i = 0; i <= 100; ++i) {
    ImuSample m;
    m.t_sample_ns = i * 5'000'000;  // 200 Hz
    m.gyro_rad_s = Vec3(0.3, -0.2, 1.1);
    imu.push_back(m);
  }
  // A sub-sample interval: the rotation is exp(ω·dt) exactly.
  auto r = integrate_gyro(imu, 12'345'678.0, 212'345'678.0);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->isApprox(exp_so3(Vec3(0.3, -0.2, 1.1) * 0.2), 1e-12));
  EXPECT_FALSE(integrate_gyro(imu, -1.0, 1e6));
  EXPECT_FALSE(integrate_gyro(imu, 0.0, 600e6));
}

}  // namespace
}  // namespace vn::calibration
