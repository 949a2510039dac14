// In-motion initialisation: the closed-form velocity/gravity solve on synthetic tracks and IMU,
// its refusals, and the engine starting in motion with it (and without it, for contrast).
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <random>
#include <vector>

#include "vio/dynamic_init.hpp"
#include "vio/engine.hpp"

namespace vn::vio {
namespace {

constexpr double kG = 9.81;
constexpr int64_t kStart = 1'000'000'000;
constexpr int64_t kFrameNs = 50'000'000;  // 20 Hz camera
constexpr int64_t kImuNs = 5'000'000;     // 200 Hz IMU

// A body with a world acceleration a0 + A·sin(Ωt) and a constant body rate, a forward camera
// (camera z = body x) offset from the IMU, and points 3–8 m ahead of where it starts.
struct MotionRig {
  Mat3 R0{attitude_from_specific_force(Vec3(0.15, -0.1, 1.0))};  // yaw 0 by that convention
  Vec3 v0_world{1.2, 0.4, -0.1};
  Vec3 a_world{0.6, -0.8, 0.3};
  Vec3 a_wave{0.8, 0.5, -0.6};  // amplitude of the varying part (zero: constant acceleration)
  double wave_rad_s{4.0};
  Vec3 w_body{0.05, -0.1, 0.25};
  double accel_scale{1.0};   // a mis-scaled accelerometer (a model the solve must refuse)
  double accel_from_s{0.0};  // a cruise (v0, no acceleration) until then: a join at speed
  double imu_from_s{0.0};    // the IMU's first sample (the camera starts at 0)
  Iso3 T_body_cam{Iso3::Identity()};
  std::vector<Vec3> points;
  double pixel_sigma_norm{0.0};
  std::mt19937 rng{7};

  MotionRig() {
    Mat3 R_bc;
    R_bc.col(0) = -Vec3::UnitY();  // image x right
    R_bc.col(1) = -Vec3::UnitZ();  // image y down
    R_bc.col(2) = Vec3::UnitX();   // looking forward
    T_body_cam.linear() = R_bc;
    T_body_cam.translation() = Vec3(0.08, 0.0, 0.03);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::uniform_real_distribution<double> depth(3.0, 8.0);
    for (int i = 0; i < 80; ++i) {
      const double d = depth(rng);
      points.push_back(R0 * Vec3(d, 0.6 * d * u(rng), 0.45 * d * u(rng)));
    }
  }
  [[nodiscard]] Mat3 R(double t) const { return R0 * exp_so3(w_body * t); }
  [[nodiscard]] Vec3 a(double t) const {
    if (t < accel_from_s) return Vec3::Zero();
    return a_world + a_wave * std::sin(wave_rad_s * (t - accel_from_s));
  }
  [[nodiscard]] Vec3 v(double t) const {
    const double s = std::max(0.0, t - accel_from_s);
    return v0_world + a_world * s + a_wave * (1.0 - std::cos(wave_rad_s * s)) / wave_rad_s;
  }
  [[nodiscard]] Vec3 p(double t) const {
    const double s = std::max(0.0, t - accel_from_s);
    return v0_world * t + 0.5 * a_world * s * s +
           a_wave * (s - std::sin(wave_rad_s * s) / wave_rad_s) / wave_rad_s;
  }
  [[nodiscard]] std::vector<ImuSample> imu(double until_s) const {
    std::vector<ImuSample> out;
    for (int64_t t = kStart; t <= kStart + static_cast<int64_t>(until_s * 1e9); t += kImuNs) {
      const double ts = 1e-9 * static_cast<double>(t - kStart);
      if (ts < imu_from_s) continue;
      ImuSample s;
      s.t_sample_ns = t;
      s.gyro_rad_s = w_body;
      s.accel_m_s2 = accel_scale * R(ts).transpose() * (a(ts) + Vec3(0, 0, kG));
      out.push_back(s);
    }
    return out;
  }
  [[nodiscard]] InitFrame frame(int64_t t_ns) {
    const double ts = 1e-9 * static_cast<double>(t_ns - kStart);
    Iso3 T_world_body = Iso3::Identity();
    T_world_body.linear() = R(ts);
    T_world_body.translation() = p(ts);
    const Iso3 T_world_cam = T_world_body * T_body_cam;
    std::normal_distribution<double> noise(0.0, 1.0);
    InitFrame f;
    f.t_ns = t_ns;
    for (size_t i = 0; i < points.size(); ++i) {
      const Vec3 pc = T_world_cam.inverse() * points[i];
      if (pc.z() < 0.5) continue;
      Vec2 xy = pc.head<2>() / pc.z();
      if (std::abs(xy.x()) > 0.8 || std::abs(xy.y()) > 0.6) continue;
      if (pixel_sigma_norm > 0.0) {
        xy += pixel_sigma_norm * Vec2(noise(rng), noise(rng));
      }
      f.features.emplace_back(i + 1, xy);
    }
    return f;
  }
  // Frames over [0, until_s] at 20 Hz.
  [[nodiscard]] std::vector<InitFrame> frames(double until_s) {
    std::vector<InitFrame> out;
    for (int64_t t = kStart; t <= kStart + static_cast<int64_t>(until_s * 1e9); t += kFrameNs) {
      out.push_back(frame(t));
    }
    return out;
  }
};

TEST(DynamicInit, SolvesVelocityAndGravityFromTracksInMotion) {
  MotionRig rig;
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(1.1), rig.T_body_cam, DynamicInitOptions{});
  ASSERT_TRUE(solved.has_value()) << solved.error().message;
  // The world of the solve has yaw 0 at the first frame, as R0 has: the same axes as the truth.
  EXPECT_LT((solved->v_world_m_s - rig.v(1.0)).norm(), 0.01);
  EXPECT_LT(log_so3(solved->R_world_body * rig.R(1.0).transpose()).norm(), 2e-3);
  EXPECT_NEAR(solved->gravity_m_s2, kG, 0.05);
  EXPECT_GE(solved->features, 10);
  EXPECT_LT(solved->rms_norm, 1e-4);
}

TEST(DynamicInit, UnderAConstantAccelerationTheGravityMagnitudeFixesTheScale) {
  MotionRig rig;
  rig.a_wave = Vec3::Zero();  // path and points could scale together but for |g|
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(1.1), rig.T_body_cam, DynamicInitOptions{});
  ASSERT_TRUE(solved.has_value()) << solved.error().message;
  EXPECT_LT((solved->v_world_m_s - rig.v(1.0)).norm(), 0.01);
  EXPECT_LT(log_so3(solved->R_world_body * rig.R(1.0).transpose()).norm(), 2e-3);
}

TEST(DynamicInit, WithPixelNoiseTheErrorStaysWithinTheSigmaItReports) {
  MotionRig rig;
  rig.pixel_sigma_norm = 1.0 / 450.0;  // 1 px at a 640×480 camera's focal length
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(1.1), rig.T_body_cam, DynamicInitOptions{});
  ASSERT_TRUE(solved.has_value()) << solved.error().message;
  const double v_err = (solved->v_world_m_s - rig.v(1.0)).norm();
  const double att_err = log_so3(solved->R_world_body * rig.R(1.0).transpose()).head<2>().norm();
  EXPECT_LT(v_err, 3.0 * solved->velocity_sigma_m_s + 1e-3);
  EXPECT_LT(att_err, 3.0 * solved->attitude_sigma_rad + 1e-3);
  // Informative: a zero-velocity guess would be off by the whole 1.9 m/s.
  EXPECT_LT(solved->velocity_sigma_m_s, 0.1);
  EXPECT_LT(v_err, 0.15);
}

TEST(DynamicInit, RefusesAWindowWithoutParallax) {
  MotionRig rig;
  rig.v0_world = Vec3::Zero();
  rig.a_world = Vec3::Zero();
  rig.a_wave = Vec3::Zero();  // turning in place: the depths, so the velocity, are unknowable
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(1.1), rig.T_body_cam, DynamicInitOptions{});
  ASSERT_FALSE(solved.has_value());
  EXPECT_NE(solved.error().message.find("parallax"), std::string::npos) << solved.error().message;
}

TEST(DynamicInit, RefusesAConstantVelocity) {
  MotionRig rig;
  rig.a_world = Vec3::Zero();
  rig.a_wave = Vec3::Zero();  // cruising: the scene and the speed scale together
  rig.pixel_sigma_norm = 1.0 / 450.0;
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(1.1), rig.T_body_cam, DynamicInitOptions{});
  // Refused one way or the other (no depth keeps its sign, or the velocity's sigma is huge):
  // never a speed made up.
  ASSERT_FALSE(solved.has_value()) << solved->velocity_sigma_m_s;
  const std::string& why = solved.error().message;
  EXPECT_TRUE(why.find("not observable") != std::string::npos ||
              why.find("positive depth") != std::string::npos)
      << why;
}

TEST(DynamicInit, RefusesAnAccelerometerWhoseGravityDoesNotFit) {
  MotionRig rig;
  rig.accel_scale = 1.3;
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(1.1), rig.T_body_cam, DynamicInitOptions{});
  ASSERT_FALSE(solved.has_value()) << solved->gravity_m_s2 << " " << solved->rms_norm;
  EXPECT_NE(solved.error().message.find("gravity"), std::string::npos) << solved.error().message;
}

// A frame delivered a few ms before the IMU sample past it (the last sample is held, as the
// filter does): solved as with the IMU past the frame; a gap beyond max_imu_hold_s is refused.
TEST(DynamicInit, AnImuEndingJustBeforeTheLastFrameIsHeldOverTheGap) {
  MotionRig rig;
  const auto frames = rig.frames(1.0);
  std::vector<ImuSample> imu = rig.imu(1.1);
  const auto full = solve_dynamic_init(frames, imu, rig.T_body_cam, DynamicInitOptions{});
  ASSERT_TRUE(full.has_value()) << full.error().message;
  const int64_t t_last = frames.back().t_ns;
  std::vector<ImuSample> early;
  for (const ImuSample& s : imu) {
    if (s.t_sample_ns < t_last - 3'000'000) early.push_back(s);  // ends 5 ms before it
  }
  const auto held = solve_dynamic_init(frames, early, rig.T_body_cam, DynamicInitOptions{});
  ASSERT_TRUE(held.has_value()) << held.error().message;
  EXPECT_LT((held->v_world_m_s - rig.v(1.0)).norm(), 0.02);
  EXPECT_LT((held->v_world_m_s - full->v_world_m_s).norm(), 0.02);
  DynamicInitOptions strict;
  strict.max_imu_hold_s = 0.002;
  const auto refused = solve_dynamic_init(frames, early, rig.T_body_cam, strict);
  ASSERT_FALSE(refused.has_value());
  EXPECT_NE(refused.error().message.find("IMU"), std::string::npos) << refused.error().message;
}

TEST(DynamicInit, RefusesFramesTheImuDoesNotCover) {
  MotionRig rig;
  const auto solved =
      solve_dynamic_init(rig.frames(1.0), rig.imu(0.5), rig.T_body_cam, DynamicInitOptions{});
  ASSERT_FALSE(solved.has_value());
  EXPECT_NE(solved.error().message.find("IMU"), std::string::npos) << solved.error().message;
}

// The engine started in motion: its first estimate's velocity, with the solve and without.
// `patience_s` >= 0 overrides how long refused solves are retried before the v = 0 fallback;
// `unconfirmed` (if set) receives the engine's count of still inits the image could not confirm.
std::optional<VioEstimate> first_estimate_in_motion(bool solve, MotionRig& rig, double* t_out,
                                                    bool expect_solved = true,
                                                    double patience_s = -1.0, double until_s = 3.0,
                                                    int* unconfirmed = nullptr,
                                                    int64_t frame_ns = kFrameNs) {
  VioOptions options;
  options.filter.dynamic_init_solve = solve;
  if (patience_s >= 0.0) options.filter.dynamic_init_patience_s = patience_s;
  CameraCalibration camera;
  camera.T_body_cam = rig.T_body_cam;
  auto engine = VioEngine::create(options, camera);
  EXPECT_TRUE(engine.has_value());
  if (!engine) return std::nullopt;
  const std::vector<ImuSample> imu = rig.imu(until_s);
  size_t next_imu = 0;
  for (int64_t t = kStart; t <= kStart + static_cast<int64_t>(until_s * 1e9); t += frame_ns) {
    for (; next_imu < imu.size() && imu[next_imu].t_sample_ns <= t + kImuNs; ++next_imu) {
      engine->add_imu(imu[next_imu]);
    }
    const InitFrame seen = rig.frame(t);
    TrackedFrame tracked;
    tracked.t_cam_ns = t;
    for (const auto& [id, xy] : seen.features) {
      FeatureObservation o;
      o.id = id;
      o.xy_norm = xy;
      o.px = Vec2(320 + 450 * xy.x(), 240 + 450 * xy.y());
      tracked.features.push_back(o);
    }
    tracked.mean_parallax_px = 10.0;
    if (auto est = engine->add_tracked(tracked)) {
      *t_out = 1e-9 * static_cast<double>(est->t_ns - kStart);
      EXPECT_EQ(engine->solved_inits(), solve && expect_solved ? 1 : 0)
          << engine->last_init_error();
      if (unconfirmed != nullptr) *unconfirmed = engine->unconfirmed_still_inits();
      return est;
    }
  }
  return std::nullopt;
}

// The estimate's velocity sigma, averaged over its three axes [m/s].
double velocity_sigma_m_s(const VioEstimate& est) {
  return std::sqrt(est.velocity_covariance.trace() / 3.0);
}

// A body moving at a constant velocity without turning: to its IMU, rest.
MotionRig steady_rig(const Vec3& v_world) {
  MotionRig rig;
  rig.v0_world = v_world;
  rig.a_world = Vec3::Zero();
  rig.a_wave = Vec3::Zero();
  rig.w_body = Vec3::Zero();
  return rig;
}

TEST(Initialization, InMotionInitSolvesTheVelocityAZeroGuessLacks) {
  MotionRig rig;
  double t_s = 0.0;
  const auto with_solve = first_estimate_in_motion(true, rig, &t_s);
  ASSERT_TRUE(with_solve.has_value());
  // The filter's world has yaw 0 at the window's first frame, not at R0's: compare what yaw
  // does not change (speed, vertical velocity, tilt).
  const Vec3 v_true = rig.v(t_s);
  EXPECT_NEAR(with_solve->v_world_m_s.norm(), v_true.norm(), 0.05);
  EXPECT_NEAR(with_solve->v_world_m_s.z(), v_true.z(), 0.05);
  EXPECT_LT((with_solve->T_world_body.linear().row(2) - rig.R(t_s).row(2)).norm(), 0.01);

  MotionRig rig2;
  const auto zero_guess = first_estimate_in_motion(false, rig2, &t_s);
  ASSERT_TRUE(zero_guess.has_value());
  EXPECT_LT(zero_guess->v_world_m_s.norm(), 0.2 * rig2.v(t_s).norm());
}

// Cruising straight at 1.5 m/s: the IMU reads exactly what it reads at rest. The image moves,
// so the engine must not start with a rest's confidence in v = 0.
TEST(Initialization, ACruiseTheImuTakesForRestIsNotInitialisedAsStill) {
  MotionRig rig = steady_rig(Vec3(1.5, 0.0, 0.0));
  double t_s = 0.0;
  // Every solve is refused (no acceleration): the fallback's first output is what is judged, so
  // it comes 0.5 s after the first refusal here, while the rig's points (3-8 m ahead) are still
  // in view.
  const auto first = first_estimate_in_motion(true, rig, &t_s, /*expect_solved=*/false, 0.5);
  ASSERT_TRUE(first.has_value());
  const double v_sigma = velocity_sigma_m_s(*first);
  const double v_err = (first->v_world_m_s - rig.v(t_s)).norm();
  // Either it knows the speed or it knows it does not: never wrong by many of its sigmas.
  EXPECT_LT(v_err, 3.0 * v_sigma) << "v " << first->v_world_m_s.transpose() << " sigma " << v_sigma;
}

// The same cruise over a stretch with only six points in view: too few for the image to judge
// the init window, so the IMU's "rest" cannot be confirmed. It may still start at v = 0, but
// with an in-motion start's sigma, not a rest's 0.05 m/s.
TEST(Initialization, ACruiseWithTooFewFeaturesToJudgeIsNotStartedWithARestsConfidence) {
  MotionRig rig = steady_rig(Vec3(1.5, 0.0, 0.0));
  rig.points.resize(6);
  double t_s = 0.0;
  int unconfirmed = -1;
  const auto first =
      first_estimate_in_motion(true, rig, &t_s, /*expect_solved=*/false, 0.5, 3.0, &unconfirmed);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(unconfirmed, 1);
  const double v_sigma = velocity_sigma_m_s(*first);
  const double v_err = (first->v_world_m_s - rig.v(t_s)).norm();
  EXPECT_LT(v_err, 3.0 * v_sigma) << "v " << first->v_world_m_s.transpose() << " sigma " << v_sigma;
}

// At rest with the full scene in view the image confirms the rest: a still start keeps its
// rest's confidence (the case the rule above must not take away).
TEST(Initialization, RestTheImageConfirmsKeepsARestsConfidence) {
  MotionRig rig = steady_rig(Vec3::Zero());
  double t_s = 0.0;
  int unconfirmed = -1;
  const auto first =
      first_estimate_in_motion(true, rig, &t_s, /*expect_solved=*/false, -1.0, 3.0, &unconfirmed);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(unconfirmed, 0);
  const double v_sigma = velocity_sigma_m_s(*first);
  EXPECT_LT(v_sigma, 0.1);
  EXPECT_LT(first->v_world_m_s.norm(), 0.05);

  // A camera slower than the init window (1 Hz against 0.5 s) still gets its rest confirmed,
  // against the newest earlier frame, instead of waiting for one inside the window forever.
  MotionRig slow = rig;
  int slow_unconfirmed = -1;
  const auto slow_first = first_estimate_in_motion(true, slow, &t_s, /*expect_solved=*/false, -1.0,
                                                   5.0, &slow_unconfirmed, 1'000'000'000);
  ASSERT_TRUE(slow_first.has_value());
  EXPECT_EQ(slow_unconfirmed, 0);
  EXPECT_LT(t_s, 2.5);
  EXPECT_LT(velocity_sigma_m_s(*slow_first), 0.1);

  // A camera that starts 0.3 s before the IMU: the first windows hold frames the raw gyro does
  // not cover. The engine waits for the window to slide past them and still confirms the rest.
  MotionRig late_imu = steady_rig(Vec3::Zero());
  late_imu.imu_from_s = 0.3;
  int late_unconfirmed = -1;
  const auto late_first = first_estimate_in_motion(true, late_imu, &t_s, /*expect_solved=*/false,
                                                   -1.0, 3.0, &late_unconfirmed);
  ASSERT_TRUE(late_first.has_value());
  EXPECT_EQ(late_unconfirmed, 0);
  EXPECT_LT(t_s, 1.5);
  EXPECT_LT(velocity_sigma_m_s(*late_first), 0.1);
}

// Joined cruising at 1.5 m/s, the vehicle starts to accelerate 0.6 s after the solves begin
// (two windows in). With the old patience (10 refusals, 0.5 s) the engine fell back to the v = 0
// guess just before the window could show the acceleration; the default waits and solves it.
TEST(Initialization, AJoinAtCruiseWaitsForTheSolveRatherThanGuessingZero) {
  auto make_rig = [] {
    MotionRig rig;
    rig.v0_world = Vec3(1.5, 0.2, 0.0);
    rig.accel_from_s = 2.6;
    return rig;
  };
  MotionRig rig = make_rig();
  double t_s = 0.0;
  const auto solved = first_estimate_in_motion(true, rig, &t_s, /*expect_solved=*/true, -1.0, 8.0);
  ASSERT_TRUE(solved.has_value());
  EXPECT_GT(t_s, rig.accel_from_s);
  EXPECT_NEAR(solved->v_world_m_s.norm(), rig.v(t_s).norm(), 0.1);

  MotionRig rig2 = make_rig();
  const auto guessed =
      first_estimate_in_motion(true, rig2, &t_s, /*expect_solved=*/false, 0.5, 8.0);
  ASSERT_TRUE(guessed.has_value());
  EXPECT_LT(t_s, rig2.accel_from_s);
  EXPECT_LT(guessed->v_world_m_s.norm(), 0.2 * rig2.v(t_s).norm());
}

// The patience is time, not a count of refusals (one per frame): a 60 Hz camera falls back to
// the v = 0 guess when a 20 Hz one does (10 refusals are 0.17 s at 60 Hz, 0.5 s at 20 Hz; with a
// count, the first outputs came at 1.18 s against 1.50 s).
TEST(Initialization, TheFallbackWaitsTheSameTimeAtAnyCameraRate) {
  double t20_s = 0.0;
  double t60_s = 0.0;
  MotionRig rig20 = steady_rig(Vec3(1.5, 0.0, 0.0));
  const auto at20 = first_estimate_in_motion(true, rig20, &t20_s, /*expect_solved=*/false, 0.5);
  MotionRig rig60 = steady_rig(Vec3(1.5, 0.0, 0.0));
  const auto at60 = first_estimate_in_motion(true, rig60, &t60_s, /*expect_solved=*/false, 0.5, 3.0,
                                             nullptr, 1'000'000'000 / 60);
  ASSERT_TRUE(at20.has_value());
  ASSERT_TRUE(at60.has_value());
  EXPECT_NEAR(t60_s, t20_s, 0.06);
  // And a longer patience waits longer.
  double t_long_s = 0.0;
  MotionRig rig_long = steady_rig(Vec3(1.5, 0.0, 0.0));
  const auto patient =
      first_estimate_in_motion(true, rig_long, &t_long_s, /*expect_solved=*/false, 1.0);
  ASSERT_TRUE(patient.has_value());
  EXPECT_NEAR(t_long_s - t20_s, 0.5, 0.06);
}

}  // namespace
}  // namespace vn::vio
