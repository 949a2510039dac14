// The optical-flow estimator on the simulator (issue 4 item 4): PX4 signs for forward,
// backward, right and left, rotation compensation, a 90° mount yaw, and velocity recovered from
// the output (v = d·(flow − gyro)/dt) against the simulator's ground truth.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "estimators/optical_flow.hpp"
#include "estimators/optical_flow_sim.hpp"
#include "sim/simulator.hpp"

namespace vn::estimators {
namespace {

namespace sr = simrun;

// Small frames keep the (Debug, sanitizer) test quick; flow scales with f, not with size.
sim::SimOptions small(const std::string& trajectory, double height_m, double speed_m_s,
                      double duration_s) {
  sim::SimOptions o;
  o.trajectory = trajectory;
  o.height_m = height_m;
  o.speed_m_s = speed_m_s;
  o.duration_s = duration_s;
  o.camera.width = 320;
  o.camera.height = 240;
  o.camera.fx = o.camera.fy = 200.0;
  o.camera.cx = 159.5;
  o.camera.cy = 119.5;
  o.range.dropout_probability = 0.0;
  return o;
}

struct SimRun {
  std::vector<sr::Sample> samples;
};

SimRun run(const sim::SimOptions& o, const std::function<void(EstimatorParams&)>& tweak = {}) {
  auto s = sim::Simulator::create(o);
  EXPECT_TRUE(s.has_value()) << (s ? "" : s.error().describe());
  if (!s) return {};
  EstimatorParams p;
  p.config.mode = Mode::kOpticalFlow;
  p.camera = sr::calibration_of(*s);
  if (tweak) tweak(p);
  auto est = OpticalFlowEstimator::create(p);
  EXPECT_TRUE(est.has_value());
  if (!est) return {};
  return {sr::run(*s, **est)};
}

TEST(OpticalFlowOnSim, StraightRunForwardIsPlusYAndBackwardMinusY) {
  const SimRun r = run(small("straight", 1.0, 1.0, 8.0));
  ASSERT_GT(r.samples.size(), 100u);
  int forward = 0;
  int backward = 0;
  for (const auto& s : r.samples) {
    const FlowOutput& f = *s.out.flow;
    if (f.flow_quality == 0) continue;
    const double comp_y = f.integrated_y - f.integrated_ygyro;
    if (s.truth.v_frd.x() > 0.3) {
      ++forward;
      EXPECT_GT(comp_y, 0.0);
    } else if (s.truth.v_frd.x() < -0.3) {
      ++backward;
      EXPECT_LT(comp_y, 0.0);
    }
  }
  EXPECT_GT(forward, 20);
  EXPECT_GT(backward, 20);
}

TEST(OpticalFlowOnSim, FigureEightRightIsMinusXAndLeftPlusX) {
  const SimRun r = run(small("figure8", 1.5, 1.5, 10.0));
  int right = 0;
  int left = 0;
  for (const auto& s : r.samples) {
    const FlowOutput& f = *s.out.flow;
    if (f.flow_quality == 0) continue;
    const double comp_x = f.integrated_x - f.integrated_xgyro;
    if (s.truth.v_frd.y() > 0.3) {
      ++right;
      EXPECT_LT(comp_x, 0.0);
    } else if (s.truth.v_frd.y() < -0.3) {
      ++left;
      EXPECT_GT(comp_x, 0.0);
    }
  }
  EXPECT_GT(right, 10);
  EXPECT_GT(left, 10);
}

// Rotation shows up in the flow exactly as in the gyro: what is left after subtracting the
// gyro is the translational flow the truth predicts, even while tilting hard.
TEST(OpticalFlowOnSim, RotationIsCompensatedByTheGyroDuringAggressiveFlight) {
  sim::SimOptions o = small("aggressive", 1.5, 2.0, 8.0);
  o.yaw_rate_rad_s = 1.0;
  const SimRun r = run(o);
  ASSERT_GT(r.samples.size(), 100u);
  double rot_sq = 0.0;
  double err_sq = 0.0;
  int n = 0;
  for (const auto& s : r.samples) {
    const FlowOutput& f = *s.out.flow;
    if (f.flow_quality == 0 || !std::isfinite(f.integrated_xgyro)) continue;
    const double dt = static_cast<double>(f.integration_time_us) * 1e-6;
    const Vec2 gyro_rate(f.integrated_xgyro / dt, f.integrated_ygyro / dt);
    const Vec2 comp((f.integrated_x - f.integrated_xgyro) / dt,
                    (f.integrated_y - f.integrated_ygyro) / dt);
    rot_sq += gyro_rate.squaredNorm();
    err_sq += (comp - s.truth.comp_rate).squaredNorm();
    ++n;
  }
  ASSERT_GT(n, 80);
  const double rot_rms = std::sqrt(rot_sq / n);
  const double err_rms = std::sqrt(err_sq / n);
  EXPECT_GT(rot_rms, 0.3) << err_rms;            // the flight really rotates
  EXPECT_LT(err_rms, 0.1 * rot_rms) << rot_rms;  // and the compensated flow matches the truth
}

TEST(OpticalFlowOnSim, YawSpinFlowZMatchesTheGyro) {
  sim::SimOptions o = small("yaw_spin", 1.5, 0.0, 5.0);
  o.yaw_rate_rad_s = 2.0;
  const SimRun r = run(o);
  ASSERT_GT(r.samples.size(), 60u);
  for (size_t i = 2; i < r.samples.size(); ++i) {
    const FlowOutput& f = *r.samples[i].out.flow;
    ASSERT_GT(f.flow_quality, 0) << i;
    const double dt = static_cast<double>(f.integration_time_us) * 1e-6;
    EXPECT_NEAR(f.flow_rate_z, f.integrated_zgyro / dt, 0.05) << i;
    // The simulator spins +2 rad/s about world z (up): that is −2 rad/s about FRD z (down).
    EXPECT_NEAR(f.integrated_zgyro / dt, -2.0, 0.05) << i;
  }
}

TEST(OpticalFlowOnSim, VelocityMatchesTruthAtOneMetreOneMetrePerSecond) {
  const SimRun r = run(small("straight", 1.0, 1.0, 8.0));
  double sq = 0.0;
  int n = 0;
  for (size_t i = 2; i < r.samples.size(); ++i) {
    const auto& s = r.samples[i];
    if (s.out.flow->flow_quality == 0) continue;
    const Vec2 v = sr::velocity_of(*s.out.flow);
    ASSERT_TRUE(v.allFinite());
    sq += (v - s.truth.v_frd.head<2>()).squaredNorm();
    ++n;
  }
  ASSERT_GT(n, 100);
  EXPECT_LT(std::sqrt(sq / n), 0.1);  // issue 4 target: below 0.1 m/s at 1 m, 1 m/s
  EXPECT_EQ(r.samples.back().out.state, EstimatorState::kConverged);
}

// The camera turned 90° about body down (image top toward the right wing), described either by
// the calibration's T_body_cam or by a placeholder calibration plus the config's mount yaw.
TEST(OpticalFlowOnSim, NinetyDegreeMountYawKeepsSignsAndVelocity) {
  sim::SimOptions o = small("figure8", 1.5, 1.0, 8.0);
  const Mat3 frd = Vec3(1, -1, -1).asDiagonal();
  const Mat3 yaw90 = Eigen::AngleAxisd(std::acos(-1.0) / 2, Vec3::UnitZ()).toRotationMatrix();
  o.T_body_cam.linear() = frd * yaw90 * frd * sim::default_T_body_cam().linear();
  for (const bool via_config : {false, true}) {
    const SimRun r = run(o, [&](EstimatorParams& p) {
      if (via_config) {
        p.camera.placeholder = true;
        p.config.camera.mount_rpy_deg = {0.0, 0.0, 90.0};
      }
    });
    double sq = 0.0;
    int n = 0;
    for (size_t i = 2; i < r.samples.size(); ++i) {
      const auto& s = r.samples[i];
      if (s.out.flow->flow_quality == 0) continue;
      sq += (sr::velocity_of(*s.out.flow) - s.truth.v_frd.head<2>()).squaredNorm();
      ++n;
    }
    ASSERT_GT(n, 80) << via_config;
    EXPECT_LT(std::sqrt(sq / n), 0.1) << via_config;
  }
}

}  // namespace
}  // namespace vn::estimators

namespace vn::estimators {
namespace {

// Camera-IMU sync (issue 5): the estimator feeds the image rotation about the optical axis to
// the sync meter. The simulator's camera lags the IMU by 30 ms (timeshift −0.030 s); the
// estimator is told `calibrated_shift_s`, so the meter should find the difference. Excitation:
// a hover at 1.5 m with the yaw swinging ±0.8 rad at 1.5 rad/s (a trajectory file written here).
std::string yaw_swing_file() {
  const auto path = std::filesystem::temp_directory_path() /
                    ("vn_yaw_swing_" + std::to_string(::getpid()) + ".txt");
  std::ofstream f(path);
  for (int i = 0; i <= 200; ++i) {
    const double t = 0.05 * i;
    const double yaw = 0.8 * std::sin(1.5 * t);
    f << t << ' ' << 0.1 * std::sin(0.3 * t) << " 0 1.5 0 0 " << std::sin(yaw / 2) << ' '
      << std::cos(yaw / 2) << '\n';
  }
  return path.string();
}

std::vector<sr::Sample> sync_run(const std::string& trajectory, double calibrated_shift_s) {
  sim::SimOptions o = small(trajectory, 1.5, 1.5, 8.0);
  o.file_attitude = true;
  o.timeshift_cam_imu_s = -0.030;
  o.yaw_rate_rad_s = 1.0;
  return run(o, [&](EstimatorParams& p) { p.camera.timeshift_cam_imu_s = calibrated_shift_s; })
      .samples;
}

TEST(OpticalFlowOnSim, SyncOffsetFindsAnUncalibratedCameraDelay) {
  const std::string file = yaw_swing_file();
  const auto samples = sync_run("file:" + file, -0.010);
  std::filesystem::remove(file);
  ASSERT_GT(samples.size(), 100u);
  // Not measured before the meter has enough observations: empty, not 0.
  EXPECT_FALSE(samples.front().out.sync_offset_ms.has_value());
  const auto& last = samples.back().out;
  ASSERT_TRUE(last.sync_offset_ms.has_value());
  // True extra shift: −30 − (−10) = −20 ms.
  EXPECT_NEAR(*last.sync_offset_ms, 20.0, 3.0);
  EXPECT_NEAR(last.extras.at("sync_offset_signed_ms"), -20.0, 3.0);
}

TEST(OpticalFlowOnSim, SyncOffsetIsNearZeroWhenCalibrated) {
  const std::string file = yaw_swing_file();
  const auto samples = sync_run("file:" + file, -0.030);
  std::filesystem::remove(file);
  ASSERT_TRUE(samples.back().out.sync_offset_ms.has_value());
  EXPECT_LT(*samples.back().out.sync_offset_ms, 3.0);
}

TEST(OpticalFlowOnSim, SyncOffsetStaysEmptyWithoutRotationExcitation) {
  // Hover: the yaw only wanders (≈0.01 rad/s), too smooth for timing to show.
  const auto samples = sync_run("hover", -0.010);
  ASSERT_GT(samples.size(), 100u);
  for (const auto& s : samples) EXPECT_FALSE(s.out.sync_offset_ms.has_value());
}

}  // namespace
}  // namespace vn::estimators

namespace vn::estimators {
namespace {

TEST(OpticalFlowOnSim, SyncOffsetIsNotGuessedFromAggressiveManoeuvres) {
  // Large roll/pitch rates over a tilted view bias the image's rotation about its axis; those
  // frames are left out, so the value is empty or right (20 ms), never a false red.
  sim::SimOptions o = small("aggressive", 1.5, 1.5, 8.0);
  o.timeshift_cam_imu_s = -0.030;
  o.yaw_rate_rad_s = 1.0;
  const auto samples =
      run(o, [](EstimatorParams& p) { p.camera.timeshift_cam_imu_s = -0.010; }).samples;
  ASSERT_GT(samples.size(), 100u);
  for (const auto& s : samples) {
    if (s.out.sync_offset_ms) {
      EXPECT_NEAR(*s.out.sync_offset_ms, 20.0, 5.0);
    }
  }
}

}  // namespace
}  // namespace vn::estimators
