// Engine-level hover behaviour: when the zero-velocity update may fire (IMU and image both still
// over a span, not one frame), that a hover without parallax is not declared divergence, and
// the clone spacing that stretches the window.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <vector>

#include "sim/camera_model.hpp"
#include "vio/engine.hpp"
#include "vio/msckf.hpp"

namespace vn::vio {
namespace {

constexpr double kG = 9.81;
constexpr int64_t kStart = 1'000'000'000;
constexpr int64_t kFrameNs = 50'000'000;  // 20 Hz camera
constexpr int64_t kImuNs = 5'000'000;     // 200 Hz IMU

// A level body (identity camera mount: the camera looks along body z = world up) below a
// textured ceiling 6 m away, moving along world `axis` with speed(t) and acceleration(t).
struct MovingRig {
  Vec3 axis{Vec3::UnitZ()};
  double accel_m_s2{0.0};  // constant acceleration along axis from t = motion_start_s
  double speed0_m_s{0.0};  // speed along axis at t = 0
  double motion_start_s{1e9};
  Vec3 gyro_offset_rad_s{Vec3::Zero()};  // added to the gyro before gyro_offset_until_s only
  double gyro_offset_until_s{0.0};
  int64_t t_imu{kStart};
  std::vector<Vec3> points;

  MovingRig() {
    // A grid filling the 640×480 view (normalized ±0.8 × ±0.6) at 6 m.
    for (int i = 0; i < 12; ++i) {
      for (int j = 0; j < 9; ++j) {
        points.emplace_back(6.0 * (-0.75 + 0.136 * i), 6.0 * (-0.55 + 0.1375 * j), 6.0);
      }
    }
  }
  [[nodiscard]] double accel_at(double t_s) const {
    return t_s >= motion_start_s ? accel_m_s2 : 0.0;
  }
  [[nodiscard]] Vec3 position(double t_s) const {
    const double moving = std::max(0.0, t_s - motion_start_s);
    return axis * (speed0_m_s * t_s + 0.5 * accel_m_s2 * moving * moving);
  }
  void feed_imu(VioEngine& engine, int64_t until_ns) {
    for (; t_imu <= until_ns; t_imu += kImuNs) {
      ImuSample s;
      s.t_sample_ns = t_imu;
      const double t_s = 1e-9 * static_cast<double>(t_imu - kStart);
      s.gyro_rad_s = t_s < gyro_offset_until_s ? gyro_offset_rad_s : Vec3::Zero();
      s.accel_m_s2 = Vec3(0, 0, kG) + axis * accel_at(1e-9 * static_cast<double>(t_imu - kStart));
      engine.add_imu(s);
    }
  }
  [[nodiscard]] TrackedFrame frame(int64_t t_ns) const {
    TrackedFrame f;
    f.t_cam_ns = t_ns;
    const Vec3 c = position(1e-9 * static_cast<double>(t_ns - kStart));
    const Vec3 c_prev = position(1e-9 * static_cast<double>(t_ns - kFrameNs - kStart));
    double parallax = 0.0;
    for (size_t i = 0; i < points.size(); ++i) {
      const Vec3 d = points[i] - c;
      const Vec3 d_prev = points[i] - c_prev;
      FeatureObservation o;
      o.id = i + 1;
      o.xy_norm = d.head<2>() / d.z();
      o.px = Vec2(320 + 400 * o.xy_norm.x(), 240 + 400 * o.xy_norm.y());
      parallax += 400.0 * (o.xy_norm - d_prev.head<2>() / d_prev.z()).norm();
      f.features.push_back(o);
    }
    f.mean_parallax_px = parallax / static_cast<double>(points.size());
    return f;
  }
};

// Runs the rig for duration_s; returns the engine's ZUPT count over [count_from_s, end].
int zupts_while(MovingRig& rig, VioEngine& engine, double duration_s, double count_from_s) {
  int before = -1;
  for (int64_t t = kStart; t < kStart + static_cast<int64_t>(duration_s * 1e9); t += kFrameNs) {
    if (before < 0 && t - kStart >= static_cast<int64_t>(count_from_s * 1e9)) {
      before = engine.filter().stats().zupt_updates;
    }
    rig.feed_imu(engine, t);
    engine.add_tracked(rig.frame(t));
  }
  return engine.filter().stats().zupt_updates - std::max(before, 0);
}

// A fresh engine with `options` on `rig`: its ZUPT count over [count_from_s, duration_s].
int zupts_with(const VioOptions& options, MovingRig rig, double duration_s, double count_from_s) {
  auto engine = VioEngine::create(options, CameraCalibration{});
  EXPECT_TRUE(engine.has_value());
  if (!engine) return -1;
  return zupts_while(rig, *engine, duration_s, count_from_s);
}

// Sets off along `axis` from rest at t = start_s with `accel_m_s2`.
MovingRig setting_off(const Vec3& axis, double accel_m_s2, double start_s) {
  MovingRig rig;
  rig.axis = axis;
  rig.accel_m_s2 = accel_m_s2;
  rig.motion_start_s = start_s;
  return rig;
}

// Cruising along `axis` at `speed_m_s` from t = 0.
MovingRig cruising(const Vec3& axis, double speed_m_s) {
  MovingRig rig;
  rig.axis = axis;
  rig.speed0_m_s = speed_m_s;
  return rig;
}

TEST(Zupt, StillCeilingFiresOnceTheSpanIsSeen) {
  // The control for the ones below: the same rig at rest does get zero-velocity updates.
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  MovingRig rig;
  EXPECT_GT(zupts_while(rig, *engine, 3.0, 1.0), 30);
  EXPECT_EQ(engine->reset_counter(), 0);
}

TEST(Zupt, DoesNotFireCruisingAt0p3MetresPerSecondTowardsAFarScene) {
  // Constant velocity: the IMU reads exactly what it reads at rest, and each frame moves the
  // features < 1 px (0.3 m/s · 50 ms at 6 m, along the axis). Only half a second of image
  // motion tells it from a hover.
  const MovingRig rig = cruising(Vec3::UnitZ(), 0.3);
  ASSERT_LT(rig.frame(kStart + 10 * kFrameNs).mean_parallax_px,
            MsckfOptions{}.zupt_max_disparity_px);  // the old one-frame test would pass it
  EXPECT_EQ(zupts_with(VioOptions{}, rig, 3.0, 0.0), 0);
  // Control: without the span test (one-frame disparity only) the same run is taken for rest.
  VioOptions one_frame;
  one_frame.filter.zupt_max_span_disparity_px = 1e9;
  EXPECT_GT(zupts_with(one_frame, rig, 3.0, 0.0), 10);
}

TEST(Zupt, DoesNotFireCruisingSidewaysAt0p3MetresPerSecond) {
  EXPECT_EQ(zupts_with(VioOptions{}, cruising(Vec3::UnitX(), 0.3), 3.0, 0.0), 0);
}

TEST(Zupt, DoesNotFireCreepingWhereOnlyTheNearFeaturesMove) {
  // A corridor: most features are at its far end, a few on the near walls. Creeping at
  // 0.1 m/s along it moves the far ones ~0.1 px in half a second and the near ones ~5 px, so
  // the median feature says "still" while the vehicle is not.
  MovingRig rig = cruising(Vec3::UnitZ(), 0.1);
  for (size_t i = 0; i < rig.points.size(); ++i) {
    const double depth_m = i % 4 == 0 ? 2.0 : 60.0;  // a quarter near, the rest far
    rig.points[i] *= depth_m / rig.points[i].z();
  }
  EXPECT_EQ(zupts_with(VioOptions{}, rig, 3.0, 0.0), 0);
  // Control: judged by the median feature, the same creep is taken for rest.
  VioOptions median;
  median.filter.zupt_span_quantile = 0.5;
  EXPECT_GT(zupts_with(median, rig, 3.0, 0.0), 10);
}

TEST(Zupt, TheImageLooksStillThoughTheInitTookASlowTurnForTheGyroBias) {
  // The still init takes the window's mean rate as the gyro bias. If the body turned slowly
  // in that window (12 mrad/s here, 4 of the init's bias sigmas), the derotation afterwards is
  // off by 6 mrad per half second (2.4-4 px at 400 px), and a still image never looks still.
  // The span test removes as much rotation as the bias uncertainty allows, fitted to the image.
  MovingRig rig;
  rig.gyro_offset_rad_s = Vec3(0.012, 0.0, 0.0);
  rig.gyro_offset_until_s = 0.6;  // through the still init's 0.5 s window
  auto still_frames = [](const VioOptions& options, MovingRig r) {
    auto engine = VioEngine::create(options, CameraCalibration{});
    EXPECT_TRUE(engine.has_value());
    int still = 0;
    for (int64_t t = kStart; t < kStart + 1'800'000'000; t += kFrameNs) {
      r.feed_imu(*engine, t);
      const auto est = engine->add_tracked(r.frame(t));
      // Counted once the half-second span lies wholly after the turn ended.
      if (t >= kStart + 1'200'000'000 && est && est->image_still) ++still;
    }
    return still;
  };
  EXPECT_GT(still_frames(VioOptions{}, rig), 10);
  // Control: derotated by the filter's bias alone, the same still scene looks moving.
  VioOptions gyro_only;
  gyro_only.filter.zupt_bias_rotation_sigmas = 0.0;
  EXPECT_EQ(still_frames(gyro_only, rig), 0);
}

TEST(RateUpdate, StillImageFindsTheGyroBiasAStillInitTookFromATurn) {
  // The same slow turn through the init window: the filter starts with a 12 mrad/s bias error
  // that a hover (no parallax) cannot show through the features. The still image against the
  // raw gyro measures it directly. ZUPT off in both runs: it finds the bias too, through the
  // tilt the error builds, but not where its gates refuse (a swaying hover, an accel bias).
  MovingRig rig;
  rig.gyro_offset_rad_s = Vec3(0.012, 0.0, 0.0);
  rig.gyro_offset_until_s = 0.6;
  auto bias_after = [](const VioOptions& options, MovingRig r, int* rate_updates) {
    auto engine = VioEngine::create(options, CameraCalibration{});
    EXPECT_TRUE(engine.has_value());
    Vec3 bias = Vec3::Constant(1.0);
    for (int64_t t = kStart; t < kStart + 6'000'000'000; t += kFrameNs) {
      r.feed_imu(*engine, t);
      if (const auto est = engine->add_tracked(r.frame(t))) bias = est->gyro_bias_rad_s;
    }
    *rate_updates = engine->filter().stats().rate_updates;
    EXPECT_EQ(engine->reset_counter(), 0);
    return bias;
  };
  VioOptions options;
  options.filter.zupt = false;
  int updates = 0;
  const Vec3 with = bias_after(options, rig, &updates);
  EXPECT_GE(updates, 4);          // one per two spans (1 s) once two spans were seen after init
  EXPECT_LT(with.norm(), 0.002);  // the true bias is 0
  // Control: without it the error stays.
  options.filter.rate_update = false;
  const Vec3 stays = bias_after(options, rig, &updates);
  EXPECT_EQ(updates, 0);
  EXPECT_GT(stays.norm(), 0.008);
}

TEST(Zupt, StopsAsSoonAsTheVehicleSetsOffGently) {
  // At rest for 2 s, then 0.2 m/s² sideways: within the first frames the image has not moved
  // and every IMU sample is far below the 0.4 m/s² spike gate, but the frame mean is not.
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  MovingRig rig = setting_off(Vec3::UnitX(), 0.2, 2.0);
  EXPECT_EQ(zupts_while(rig, *engine, 3.0, 2.0 + 0.05), 0);
  EXPECT_GT(engine->filter().stats().zupt_updates, 10);  // the rest before it did use them
  // Control: with only the per-sample spike gate the start is taken for rest.
  VioOptions spike_only;
  spike_only.filter.zupt_max_mean_accel_m_s2 = 1e9;
  EXPECT_GT(zupts_with(spike_only, setting_off(Vec3::UnitX(), 0.2, 2.0), 3.0, 2.0 + 0.05), 0);
}

// A forward camera (body x) in a corridor (walls at y = ±1.5 m, floor 1.3 m below, ceiling
// 1.3 m above, 2-40 m ahead), the level body setting off along x from t = 2 s as gently as
// the corridor run does: its acceleration ramps up at `jerk_m_s3`.
struct CorridorCreep {
  double jerk_m_s3{0.004};
  double start_s{2.0};
  int64_t t_imu{kStart};
  std::vector<Vec3> points;
  Mat3 R_body_cam{sim::forward_T_body_cam().linear()};
  CorridorCreep() {
    for (int i = 0; i < 30; ++i) {
      const double x = 2.0 + 38.0 * std::pow(static_cast<double>(i) / 29.0, 2.0);
      for (const double y : {-1.5, 1.5}) {
        points.emplace_back(x, y, -0.6);
        points.emplace_back(x, y, 0.6);
      }
      for (const double y : {-0.5, 0.5}) {  // symmetric: the expansion fits no rotation
        points.emplace_back(x, y, -1.3);
        points.emplace_back(x, y, 1.3);
      }
    }
  }
  [[nodiscard]] CameraCalibration calibration() const {
    CameraCalibration c;
    c.T_body_cam.linear() = R_body_cam;
    return c;
  }
  [[nodiscard]] double moving_s(double t_s) const { return std::max(0.0, t_s - start_s); }
  [[nodiscard]] double x(double t_s) const { return jerk_m_s3 * std::pow(moving_s(t_s), 3) / 6.0; }
  [[nodiscard]] double speed(double t_s) const {
    return 0.5 * jerk_m_s3 * moving_s(t_s) * moving_s(t_s);
  }
  void feed_imu(VioEngine& engine, int64_t until_ns) {
    for (; t_imu <= until_ns; t_imu += kImuNs) {
      ImuSample s;
      s.t_sample_ns = t_imu;
      const double t_s = 1e-9 * static_cast<double>(t_imu - kStart);
      s.accel_m_s2 = Vec3(jerk_m_s3 * moving_s(t_s), 0, kG);
      engine.add_imu(s);
    }
  }
  [[nodiscard]] TrackedFrame frame(int64_t t_ns) const {
    TrackedFrame f;
    f.t_cam_ns = t_ns;
    const double t_s = 1e-9 * static_cast<double>(t_ns - kStart);
    const double t_prev = t_s - 1e-9 * static_cast<double>(kFrameNs);
    double parallax = 0.0;
    auto project = [&](const Vec3& p, double at_s) {
      const Vec3 c = R_body_cam.transpose() * (p - Vec3(x(at_s), 0, 0));
      return Vec2(c.head<2>() / c.z());
    };
    for (size_t i = 0; i < points.size(); ++i) {
      FeatureObservation o;
      o.id = i + 1;
      o.xy_norm = project(points[i], t_s);
      if (std::abs(o.xy_norm.x()) > 0.8 || std::abs(o.xy_norm.y()) > 0.6) continue;  // out of view
      o.px = Vec2(320 + 400 * o.xy_norm.x(), 240 + 400 * o.xy_norm.y());
      parallax += 400.0 * (o.xy_norm - project(points[i], t_prev)).norm();
      f.features.push_back(o);
    }
    f.mean_parallax_px = parallax / static_cast<double>(std::max<size_t>(1, f.features.size()));
    return f;
  }
};

// What a creep the image test takes for rest leaves behind: the ZUPTs it got, and the largest
// velocity error in the filter's own sigmas (worst axis) from 1 s after the last ZUPT on.
struct CreepOutcome {
  int zupts_while_creeping{0};
  double max_sigmas_after{0.0};
  int released_spells{0};  // still spells that ended moved (their older clones let go)
};
CreepOutcome creep(const VioOptions& options, double jerk_m_s3 = CorridorCreep{}.jerk_m_s3,
                   double duration_s = 14.0) {
  CorridorCreep rig;
  rig.jerk_m_s3 = jerk_m_s3;
  CreepOutcome out;
  auto engine = VioEngine::create(options, rig.calibration());
  EXPECT_TRUE(engine.has_value());
  if (!engine) return out;
  int zupts_at_start = -1;
  int64_t last_zupt_ns = 0;
  int last_count = 0;
  for (int64_t t = kStart; t < kStart + static_cast<int64_t>(duration_s * 1e9); t += kFrameNs) {
    rig.feed_imu(*engine, t);
    const auto est = engine->add_tracked(rig.frame(t));
    const int count = engine->filter().stats().zupt_updates;
    const double t_s = 1e-9 * static_cast<double>(t - kStart);
    if (zupts_at_start < 0 && t_s >= rig.start_s) zupts_at_start = count;
    if (count != last_count) last_zupt_ns = t;
    last_count = count;
    if (!est || t_s < rig.start_s || t - last_zupt_ns < 1'000'000'000) continue;
    const Vec3 err = est->v_world_m_s - Vec3(rig.speed(t_s), 0, 0);
    const Mat3 P = engine->filter().covariance().block<3, 3>(kVel, kVel);
    for (int i = 0; i < 3; ++i) {
      out.max_sigmas_after = std::max(out.max_sigmas_after, std::abs(err(i)) / std::sqrt(P(i, i)));
    }
  }
  out.zupts_while_creeping = last_count - std::max(zupts_at_start, 0);
  out.released_spells = engine->released_still_spells();
  EXPECT_EQ(engine->reset_counter(), 0);
  return out;
}

TEST(Zupt, ACreepTakenForRestLeavesNoOverconfidentVelocity) {
  // The ZUPTs say "no motion" for 5.5 s while the vehicle creeps 0.1 m: clones from before
  // that still spell tie the first updates to that wrong "no displacement" and pin the
  // velocity, confidently, far below the truth (50 sigmas). The engine marginalises them when
  // the spell ends. What the spell taught the filter is still wrong (it took the ramping
  // specific force for a tilt from a gyro bias of 4e-4 rad/s, and the velocity stays low), but
  // within the sigmas it admits, give or take: 4.8 at worst here.
  const CreepOutcome with = creep(VioOptions{});
  EXPECT_GT(with.zupts_while_creeping, 80);  // the creep was taken for rest (4 s and more)
  EXPECT_EQ(with.released_spells, 1);
  EXPECT_LT(with.max_sigmas_after, 6.0);
  // Control: keeping those clones, and updating once on their unresolved baselines as if
  // resolved.
  VioOptions keep;
  keep.filter.zupt_release_clones = false;
  keep.filter.unresolved_baseline_sigmas = 0.0;
  keep.filter.update_iterations = 1;
  const CreepOutcome without = creep(keep);
  EXPECT_GT(without.zupts_while_creeping, 80);
  EXPECT_EQ(without.released_spells, 0);
  EXPECT_GT(without.max_sigmas_after, 20.0);
  // The clones kept, each of the other two guards alone also stops the pinning: the
  // unresolved-baseline rule (5.8 sigmas here), and the iterated update, whose later passes
  // re-triangulate on the baselines the first pass found (3.4).
  VioOptions rule_only = keep;
  rule_only.filter.unresolved_baseline_sigmas = MsckfOptions{}.unresolved_baseline_sigmas;
  const CreepOutcome rule = creep(rule_only);
  EXPECT_EQ(rule.released_spells, 0);
  EXPECT_LT(rule.max_sigmas_after, 7.0);
  VioOptions iterated_only = keep;
  iterated_only.filter.update_iterations = MsckfOptions{}.update_iterations;
  const CreepOutcome iterated = creep(iterated_only);
  EXPECT_EQ(iterated.released_spells, 0);
  EXPECT_LT(iterated.max_sigmas_after, 7.0);
  // A brisk start (the frame-mean accelerometer gate ends the spell within a frame or two)
  // leaves the image where the spell began: its clones are kept.
  const CreepOutcome brisk = creep(VioOptions{}, 0.5, 4.0);
  EXPECT_LT(brisk.zupts_while_creeping, 5);
  EXPECT_EQ(brisk.released_spells, 0);
}

TEST(Divergence, HoverWithoutParallaxOrZuptIsNotStarvation) {
  // Plenty of tracked features that cannot be triangulated (no baseline) is a hover: no
  // update, state degraded, but no reset. A blind camera still resets
  // (Divergence.StarvationResetsAndCountsAndReinitialises).
  VioOptions options;
  options.filter.zupt = false;
  options.filter.diverge_starved_frames = 10;
  auto engine = VioEngine::create(options, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  MovingRig rig;
  std::optional<VioEstimate> est;
  for (int64_t t = kStart; t < kStart + 5'000'000'000; t += kFrameNs) {
    rig.feed_imu(*engine, t);
    est = engine->add_tracked(rig.frame(t));
  }
  ASSERT_TRUE(est.has_value());
  EXPECT_EQ(engine->reset_counter(), 0);
  EXPECT_EQ(engine->filter().stats().feature_updates, 0);
  EXPECT_GT(engine->filter().starved_frames(), 50);
  EXPECT_EQ(engine->filter().feature_starved_frames(), 0);
  EXPECT_EQ(est->state, EstimatorState::kDegraded);
}

TEST(Window, CloneEveryNthFrameStretchesTheWindowAndStillUpdates) {
  VioOptions options;
  options.filter.zupt = false;
  options.filter.clone_every_frames = 2;
  auto engine = VioEngine::create(options, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  MovingRig rig = setting_off(Vec3::UnitX(), 0.5, 1.0);  // from rest: 1 m/s after 2 s
  zupts_while(rig, *engine, 3.0, 0.0);                   // ZUPT off: only the window is looked at
  const auto& clones = engine->filter().clones();
  ASSERT_EQ(clones.size(), static_cast<size_t>(options.filter.max_clones));
  for (size_t i = 1; i < clones.size(); ++i) {
    EXPECT_EQ(clones[i].frame_id - clones[i - 1].frame_id, 2U);
    EXPECT_EQ(clones[i].t_ns - clones[i - 1].t_ns, 2 * kFrameNs);
  }
  EXPECT_EQ(engine->filter().covariance().rows(),
            kImuDim + kCloneDim * static_cast<int>(clones.size()));
  // Every track starts together on this grid, so updates come in batches as they leave the
  // window; they must still come and keep the velocity (1 m/s by now).
  EXPECT_GE(engine->filter().stats().feature_updates, 2);
  // Its sideways start over a flat ceiling fits a rotation, but the IMU saw the start: it gives
  // no gyro-bias measurement (one that did made the next tracks fail their gate).
  EXPECT_EQ(engine->filter().stats().rate_updates, 0);
  EXPECT_LT((engine->filter().state().v_world_m_s - Vec3(1.0, 0.0, 0.0)).norm(), 0.05);
  EXPECT_EQ(engine->reset_counter(), 0);
}

TEST(Window, FastImageMotionClonesSooner) {
  // 1 m/s sideways at 6 m moves the features ~3.3 px per frame: past a 3 px budget every frame
  // is a clone even though clone_every_frames asks for every third.
  VioOptions options;
  options.filter.zupt = false;
  options.filter.clone_every_frames = 3;
  options.filter.clone_parallax_px = 3.0;
  auto engine = VioEngine::create(options, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  MovingRig rig = setting_off(Vec3::UnitX(), 0.5, 1.0);
  zupts_while(rig, *engine, 3.0, 0.0);  // ZUPT off: only the window is looked at
  const auto& clones = engine->filter().clones();
  ASSERT_GE(clones.size(), 2U);
  EXPECT_EQ(clones.back().frame_id - clones[clones.size() - 2].frame_id, 1U);
}

}  // namespace
}  // namespace vn::vio
