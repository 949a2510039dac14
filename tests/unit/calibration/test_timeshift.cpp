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

}  // namespace
}  // namespace vn::calibration
