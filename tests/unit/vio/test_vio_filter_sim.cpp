// VioEngine end to end on the simulator: rendered images through the real KLT front end, noisy
// biased IMU, rangefinder, downward camera over the textured ground.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>

#include "sim/calibration.hpp"
#include "sim/camera_model.hpp"
#include "sim/simulator.hpp"
#include "vio/engine.hpp"

namespace vn::vio {
namespace {

struct RunResult {
  double ate_rmse_m{0.0};     // after yaw + translation alignment (the unobservable gauge)
  double final_error_m{0.0};  // aligned, at the last frame
  double path_length_m{0.0};  // truth
  double converged_fraction{0.0};
  double processing_s{0.0};  // engine only (front end + filter), debug build
  double sequence_s{0.0};
  int estimates{0};
  int resets{0};
};

// 4-DoF alignment (yaw about z + translation) of est onto truth, then RMS of the residuals.
void align_and_score(const std::vector<Vec3>& est, const std::vector<Vec3>& truth, RunResult& out) {
  const auto n = static_cast<double>(est.size());
  Vec3 me = Vec3::Zero();
  Vec3 mt = Vec3::Zero();
  for (size_t i = 0; i < est.size(); ++i) {
    me += est[i];
    mt += truth[i];
  }
  me /= n;
  mt /= n;
  double s_cos = 0.0;
  double s_sin = 0.0;
  for (size_t i = 0; i < est.size(); ++i) {
    const Vec3 a = est[i] - me;
    const Vec3 b = truth[i] - mt;
    s_cos += a.x() * b.x() + a.y() * b.y();
    s_sin += a.x() * b.y() - a.y() * b.x();
  }
  const Mat3 R = exp_so3(Vec3(0, 0, std::atan2(s_sin, s_cos)));
  double sum = 0.0;
  for (size_t i = 0; i < est.size(); ++i) {
    const Vec3 e = R * (est[i] - me) + mt - truth[i];
    sum += e.squaredNorm();
    if (i + 1 == est.size()) out.final_error_m = e.norm();
  }
  out.ate_rmse_m = std::sqrt(sum / n);
}

RunResult run(const sim::SimOptions& sim_options, const VioOptions& vio_options, bool use_range) {
  auto simulator = sim::Simulator::create(sim_options);
  EXPECT_TRUE(simulator.has_value()) << simulator.error().describe();
  auto engine = VioEngine::create(vio_options, sim::calibration_of(sim_options));
  EXPECT_TRUE(engine.has_value());
  RunResult out;
  std::vector<Vec3> est;
  std::vector<Vec3> truth;
  int converged = 0;
  std::optional<Vec3> last_truth;
  while (auto frame = simulator->next_frame()) {
    const int64_t t_imu = frame->truth.t_ns;
    const auto t0 = std::chrono::steady_clock::now();
    for (const ImuSample& s : simulator->imu_until(t_imu)) engine->add_imu(s);
    if (use_range) {
      for (const RangeReading& r : simulator->range_until(t_imu)) engine->add_range(r);
    }
    const auto e = engine->add_frame(frame->frame);
    out.processing_s +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const Vec3 p_true = frame->truth.T_world_body.translation();
    if (last_truth) out.path_length_m += (p_true - *last_truth).norm();
    last_truth = p_true;
    if (!e) continue;
    // NOLINTNEXTLINE(concurrency-mt-unsafe): a debug switch; no test here sets the environment
    if (std::getenv("VN_VIO_DEBUG") != nullptr) {
      const FilterStats& st = engine->filter().stats();
      std::printf(
          "t %.2f st %d p %.3f %.3f %.3f tp %.3f %.3f %.3f v %.2f %.2f %.2f tv %.2f %.2f %.2f "
          "f %d used %d plane %d rej %d chi2 %.2f zupt %d rng %d/%d bg %.4f %.4f %.4f ba %.3f %.3f "
          "%.3f\n",
          static_cast<double>(e->t_ns - simulator->start_ns()) * 1e-9, static_cast<int>(e->state),
          e->T_world_body.translation().x(), e->T_world_body.translation().y(),
          e->T_world_body.translation().z(), p_true.x(), p_true.y(), p_true.z(), e->v_world_m_s.x(),
          e->v_world_m_s.y(), e->v_world_m_s.z(), frame->truth.v_world_m_s.x(),
          frame->truth.v_world_m_s.y(), frame->truth.v_world_m_s.z(), e->feature_count,
          st.features_used, st.plane_features, st.features_rejected, st.last_chi2_ratio,
          st.zupt_updates, st.range_updates, st.range_rejected, e->gyro_bias_rad_s.x(),
          e->gyro_bias_rad_s.y(), e->gyro_bias_rad_s.z(), e->accel_bias_m_s2.x(),
          e->accel_bias_m_s2.y(), e->accel_bias_m_s2.z());
    }
    ++out.estimates;
    if (e->state == EstimatorState::kConverged) ++converged;
    if (e->state == EstimatorState::kFailed) continue;
    est.push_back(e->T_world_body.translation());
    truth.push_back(p_true);
  }
  out.resets = engine->reset_counter();
  out.sequence_s = static_cast<double>(simulator->end_ns() - simulator->start_ns()) * 1e-9;
  out.converged_fraction = out.estimates > 0 ? static_cast<double>(converged) / out.estimates : 0;
  if (est.size() > 10) align_and_score(est, truth, out);
  return out;
}

void print(const char* name, const RunResult& r) {
  std::printf(
      "[vio sim] %s: ATE RMSE %.3f m (%.2f %% of %.1f m path), final error %.3f m, converged "
      "%.0f %% of %d estimates, resets %d, processing %.1f s for %.1f s (debug build)\n",
      name, r.ate_rmse_m, 100.0 * r.ate_rmse_m / std::max(r.path_length_m, 1e-9), r.path_length_m,
      r.final_error_m, 100.0 * r.converged_fraction, r.estimates, r.resets, r.processing_s,
      r.sequence_s);
}

sim::SimOptions base_options() {
  sim::SimOptions o;
  o.seed = 11;
  o.height_m = 1.5;
  o.camera_fps = 20.0;
  o.imu_rate_hz = 200.0;
  o.timeshift_cam_imu_s = 0.003;
  return o;
}

TEST(VioSim, Figure8DownwardCameraWithRangefinderTracksThePath) {
  sim::SimOptions o = base_options();
  o.trajectory = "figure8";
  o.duration_s = 15.0;
  o.speed_m_s = 1.0;
  const RunResult r = run(o, VioOptions{}, true);
  print("figure8 1.5 m, downward + range", r);
  EXPECT_EQ(r.resets, 0);
  EXPECT_GT(r.estimates, 250);
  EXPECT_GT(r.path_length_m, 8.0);
  EXPECT_LT(r.ate_rmse_m, 0.05);
  EXPECT_GT(r.converged_fraction, 0.7);
}

TEST(VioSim, HoverWithRangefinderStaysPut) {
  sim::SimOptions o = base_options();
  o.trajectory = "hover";
  o.duration_s = 20.0;
  const RunResult r = run(o, VioOptions{}, true);
  print("hover 1.5 m, downward + range", r);
  EXPECT_EQ(r.resets, 0);
  EXPECT_LT(r.final_error_m, 0.10);
  EXPECT_LT(r.ate_rmse_m, 0.10);
}

// A forward camera with a downward rangefinder (the usual VIO build), in the corridor: the
// flight leaves the ground's height 1.3 m and weaves ±0.15 m.
struct ForwardRangeRun {
  int outputs{0};
  int frames_with_floor_tracks{0};  // frames whose latest update held tracks to the floor
  double max_height_error_m{0.0};   // height change against the truth's, from the first output
  double last_height_sigma_m{0.0};
  FilterStats stats;
  int resets{0};
};

ForwardRangeRun forward_range_run(bool floor_tracks) {
  sim::SimOptions o = base_options();
  o.T_body_cam = sim::forward_T_body_cam();
  o.scene.kind = "corridor";
  o.trajectory = "corridor_dash";
  o.height_m = 1.3;
  o.speed_m_s = 1.5;
  o.duration_s = 8.0;
  ForwardRangeRun out;
  auto simulator = sim::Simulator::create(o);
  EXPECT_TRUE(simulator.has_value()) << simulator.error().describe();
  if (!simulator) return out;
  VioOptions options;
  options.filter.ground_plane_tracks = floor_tracks;
  auto engine = VioEngine::create(options, sim::calibration_of(o));
  EXPECT_TRUE(engine.has_value());
  if (!engine) return out;
  std::optional<double> z0_est;
  std::optional<double> z0_true;
  while (auto frame = simulator->next_frame()) {
    const int64_t t_imu = frame->truth.t_ns;
    for (const ImuSample& s : simulator->imu_until(t_imu)) engine->add_imu(s);
    for (const RangeReading& r : simulator->range_until(t_imu)) engine->add_range(r);
    const auto e = engine->add_frame(frame->frame);
    if (!e || e->state == EstimatorState::kFailed) continue;
    ++out.outputs;
    if (engine->filter().stats().plane_features > 0) ++out.frames_with_floor_tracks;
    out.last_height_sigma_m = std::sqrt(e->pose_covariance(2, 2));
    // Heights relative to the first output: the world's origin is the engine's start.
    const double z_est = e->T_world_body.translation().z();
    const double z_true = frame->truth.T_world_body.translation().z();
    if (!z0_est) {
      z0_est = z_est;
      z0_true = z_true;
    }
    out.max_height_error_m =
        std::max(out.max_height_error_m, std::abs((z_est - *z0_est) - (z_true - *z0_true)));
  }
  out.stats = engine->filter().stats();
  out.resets = engine->reset_counter();
  std::printf(
      "[vio sim] corridor, forward + range, floor tracks %s: %d outputs, %d range updates, %d "
      "rejected, %d frames with floor tracks, max height error %.3f m, height sigma at the end "
      "%.3f m\n",
      floor_tracks ? "on" : "off", out.outputs, out.stats.range_updates, out.stats.range_rejected,
      out.frames_with_floor_tracks, out.max_height_error_m, out.last_height_sigma_m);
  return out;
}

// The range is the body's height over the floor whatever way the camera looks, so the engine
// must take it here too (the bench's b_range). Floor tracks off: they would hold the height to
// the learnt floor as well and hide whether the range's own updates count.
TEST(VioSim, ForwardCameraTakesTheDownwardRangefinderAsHeight) {
  const ForwardRangeRun r = forward_range_run(false);
  EXPECT_EQ(r.resets, 0);
  EXPECT_GT(r.outputs, 120);
  EXPECT_EQ(r.frames_with_floor_tracks, 0);
  // One reading per frame after the first (which learns the floor); a few may fail the gate.
  EXPECT_GT(r.stats.range_updates, r.outputs * 8 / 10) << "rejected " << r.stats.range_rejected;
  EXPECT_LT(r.stats.range_rejected, r.outputs / 10);
  EXPECT_LT(r.max_height_error_m, 0.05);
  // What the updates add: vision alone holds the height to 0.020 m sigma after 8 s here (the
  // updates counted but not applied, measured), the range to 0.007 m.
  EXPECT_LT(r.last_height_sigma_m, 0.012);
}

// The same flight with the engine's default: the forward camera's floor tracks are found in the
// rendered corridor (walls and all) and held to the range's floor, and nothing breaks for it.
TEST(VioSim, ForwardCameraFindsTheFloorTracksInTheCorridor) {
  const ForwardRangeRun r = forward_range_run(true);
  EXPECT_EQ(r.resets, 0);
  EXPECT_GT(r.outputs, 120);
  // Rare, as measured: 2 frames of 153 in these 8 s, 5 of 273 in 14 s. An update needs 5 of
  // its finished tracks in one floor cluster, and the start is slow.
  EXPECT_GE(r.frames_with_floor_tracks, 1);
  EXPECT_LT(r.max_height_error_m, 0.05);
}

// The diagnosis seam: the callback sees every frame's tracks before the filter, and what it
// leaves is what the filter uses (here: nothing, so no feature update ever happens).
TEST(VioSim, AddFrameShowsTheTracksAndTheFilterUsesWhatTheCallbackLeaves) {
  sim::SimOptions o = base_options();
  o.trajectory = "figure8";
  o.duration_s = 5.0;
  o.speed_m_s = 1.0;
  for (const bool drop : {false, true}) {
    auto simulator = sim::Simulator::create(o);
    ASSERT_TRUE(simulator.has_value()) << simulator.error().describe();
    auto engine = VioEngine::create(VioOptions{}, sim::calibration_of(o));
    ASSERT_TRUE(engine.has_value());
    int calls = 0;
    int features_seen = 0;
    int frames = 0;
    while (auto frame = simulator->next_frame()) {
      ++frames;
      for (const ImuSample& s : simulator->imu_until(frame->truth.t_ns)) engine->add_imu(s);
      for (const RangeReading& r : simulator->range_until(frame->truth.t_ns)) engine->add_range(r);
      (void)engine->add_frame(frame->frame, [&](TrackedFrame& tracked) {
        ++calls;
        EXPECT_EQ(tracked.t_cam_ns, frame->frame.t_exposure_ns);
        features_seen += static_cast<int>(tracked.features.size());
        if (drop) tracked.features.clear();
      });
    }
    EXPECT_EQ(calls, frames);
    EXPECT_GT(features_seen, 50 * frames);  // the front end tracks the floor either way
    if (drop) {
      EXPECT_EQ(engine->filter().stats().feature_updates, 0);
    } else {
      EXPECT_GT(engine->filter().stats().feature_updates, 20);
    }
  }
}

// A driver that hands over each frame with the IMU only up to the frame's time (no sample past
// it): the in-motion solve holds the last sample over the gap instead of refusing every window
// (it did, and the v = 0 fallback then saw every track of a downward figure-8 fail for 6 s).
TEST(VioSim, InMotionStartWithTheImuEndingAtEachFrameIsSolved) {
  sim::SimOptions o = base_options();
  o.trajectory = "figure8";
  o.duration_s = 4.0;
  o.speed_m_s = 1.0;
  auto simulator = sim::Simulator::create(o);
  ASSERT_TRUE(simulator.has_value()) << simulator.error().describe();
  auto engine = VioEngine::create(VioOptions{}, sim::calibration_of(o));
  ASSERT_TRUE(engine.has_value());
  std::optional<VioEstimate> last;
  Vec3 v_true = Vec3::Zero();
  while (auto frame = simulator->next_frame()) {
    for (const ImuSample& s : simulator->imu_until(frame->truth.t_ns)) engine->add_imu(s);
    if (auto e = engine->add_frame(frame->frame)) {
      last = e;
      v_true = frame->truth.v_world_m_s;
    }
  }
  EXPECT_EQ(engine->solved_inits(), 1) << engine->last_init_error();
  EXPECT_EQ(engine->reset_counter(), 0);
  EXPECT_GT(engine->filter().stats().feature_updates, 30);
  ASSERT_TRUE(last.has_value());
  // World yaw is the solve's (0 at its first frame); the speed does not depend on it.
  EXPECT_NEAR(last->v_world_m_s.norm(), v_true.norm(), 0.1);
}

}  // namespace
}  // namespace vn::vio
