// MSCKF filter: propagation against closed-form motion, Jacobians against numeric
// differentiation, triangulation, the update on a synthetic scene, init, ZUPT, range, reset.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <optional>
#include <random>
#include <vector>

#include "vio/engine.hpp"
#include "vio/msckf.hpp"

namespace vn::vio {
namespace {

constexpr double kG = 9.81;
constexpr int64_t kStart = 1'000'000'000;

// Error-state difference a ⊟ b in the filter's convention (R = exp(δθ)·R̂).
Eigen::Matrix<double, 15, 1> state_diff(const ImuState& a, const ImuState& b) {
  Eigen::Matrix<double, 15, 1> d;
  d.segment<3>(kTheta) = log_so3(a.R_world_body * b.R_world_body.transpose());
  d.segment<3>(kPos) = a.p_world_m - b.p_world_m;
  d.segment<3>(kVel) = a.v_world_m_s - b.v_world_m_s;
  d.segment<3>(kBg) = a.gyro_bias_rad_s - b.gyro_bias_rad_s;
  d.segment<3>(kBa) = a.accel_bias_m_s2 - b.accel_bias_m_s2;
  return d;
}

ImuState state_plus(const ImuState& s, const Eigen::Matrix<double, 15, 1>& d) {
  ImuState o = s;
  o.R_world_body = exp_so3(d.segment<3>(kTheta)) * s.R_world_body;
  o.p_world_m += d.segment<3>(kPos);
  o.v_world_m_s += d.segment<3>(kVel);
  o.gyro_bias_rad_s += d.segment<3>(kBg);
  o.accel_bias_m_s2 += d.segment<3>(kBa);
  return o;
}

Mat3 rpy(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitX()))
      .toRotationMatrix();
}

TEST(ImuPropagation, ConstantBodyRateAndForceMatchesFineNumericIntegration) {
  ImuState s;
  s.R_world_body = rpy(0.1, -0.2, 0.3);
  s.v_world_m_s = Vec3(0.5, -0.2, 0.1);
  const Vec3 w(0.4, -0.3, 1.2);
  const Vec3 f(0.7, 0.2, 10.3);
  const double T = 0.5;
  // One closed-form step vs 20000 tiny Euler-midpoint steps of the same ODE.
  const ImuState big = integrate_imu(s, w, f, T, kG);
  Mat3 R = s.R_world_body;
  Vec3 p = s.p_world_m;
  Vec3 v = s.v_world_m_s;
  const int n = 20000;
  const double h = T / n;
  const Vec3 g(0, 0, -kG);
  for (int i = 0; i < n; ++i) {
    const Mat3 R_mid = R * exp_so3(w * 0.5 * h);
    const Vec3 a = R_mid * f + g;
    p += v * h + 0.5 * a * h * h;
    v += a * h;
    R = R * exp_so3(w * h);
  }
  EXPECT_LT((big.p_world_m - p).norm(), 1e-6);
  EXPECT_LT((big.v_world_m_s - v).norm(), 1e-6);
  EXPECT_LT(log_so3(big.R_world_body * R.transpose()).norm(), 1e-9);
}

TEST(ImuPropagation, FilterFollowsClosedFormRotationAndWorldAcceleration) {
  // Constant yaw rate and constant world acceleration: p = ½at², R = exp(ωt).
  const Vec3 omega_body(0.0, 0.0, 0.8);
  const Vec3 a_world(0.3, -0.2, 0.1);
  const Vec3 bg(0.01, -0.02, 0.005);
  const Vec3 ba(0.05, 0.02, -0.03);
  MsckfFilter filter(MsckfOptions{}, Iso3::Identity());
  ImuState s0;
  s0.t_ns = kStart;
  s0.gyro_bias_rad_s = bg;
  s0.accel_bias_m_s2 = ba;
  filter.initialize(s0, Mat15::Identity() * 1e-4);
  std::vector<ImuSample> imu;
  for (int k = 0; k <= 400; ++k) {  // 2 s at 200 Hz
    const double t = k * 0.005;
    const Mat3 R = exp_so3(omega_body * t);
    ImuSample sample;
    sample.t_sample_ns = kStart + static_cast<int64_t>(k) * 5'000'000;
    sample.gyro_rad_s = omega_body + bg;
    sample.accel_m_s2 = R.transpose() * (a_world + Vec3(0, 0, kG)) + ba;
    imu.push_back(sample);
  }
  filter.propagate(imu, kStart + 2'000'000'000);
  const ImuState& s = filter.state();
  EXPECT_EQ(s.t_ns, kStart + 2'000'000'000);
  EXPECT_LT((s.p_world_m - 0.5 * a_world * 4.0).norm(), 2e-4);
  EXPECT_LT((s.v_world_m_s - a_world * 2.0).norm(), 2e-4);
  EXPECT_LT(log_so3(s.R_world_body * exp_so3(omega_body * 2.0).transpose()).norm(), 1e-9);
  // Covariance grew (process noise) and stays symmetric.
  EXPECT_GT(filter.covariance()(kPos, kPos), 1e-4);
  EXPECT_LT((filter.covariance() - filter.covariance().transpose()).norm(), 1e-12);
}

TEST(ImuPropagation, TransitionMatchesNumericDifferentiation) {
  ImuState s;
  s.R_world_body = rpy(0.2, 0.1, -0.7);
  s.v_world_m_s = Vec3(1.0, 0.5, -0.2);
  s.gyro_bias_rad_s = Vec3(0.01, 0.02, -0.01);
  s.accel_bias_m_s2 = Vec3(0.1, -0.1, 0.05);
  const Vec3 w_m(0.3, -0.5, 0.9);
  const Vec3 a_m(0.4, 0.3, 9.9);
  const double dt = 0.005;
  auto run = [&](const ImuState& x) {
    return integrate_imu(x, w_m - x.gyro_bias_rad_s, a_m - x.accel_bias_m_s2, dt, kG);
  };
  const ImuState nominal = run(s);
  const Mat15 phi = imu_transition(s, w_m - s.gyro_bias_rad_s, a_m - s.accel_bias_m_s2, dt);
  Mat15 numeric;
  const double eps = 1e-6;
  for (int i = 0; i < 15; ++i) {
    Eigen::Matrix<double, 15, 1> d = Eigen::Matrix<double, 15, 1>::Zero();
    d(i) = eps;
    numeric.col(i) = state_diff(run(state_plus(s, d)), nominal) / eps;
  }
  // Φ is the second-order expansion: agreement to O(dt³) of the largest coupling.
  EXPECT_LT((phi - numeric).cwiseAbs().maxCoeff(), 1e-5) << "phi\n"
                                                         << phi << "\nnumeric\n"
                                                         << numeric;
}

TEST(Measurement, ProjectionJacobianMatchesNumericDifferentiation) {
  Clone c;
  c.R_world_body = rpy(0.1, -0.05, 0.6);
  c.p_world_m = Vec3(0.3, -0.2, 1.5);
  Iso3 T_body_cam = Iso3::Identity();
  T_body_cam.linear() = R_body_cam_downward();
  T_body_cam.translation() = Vec3(0.05, 0.02, -0.03);
  const Vec3 p(0.6, 0.1, 0.0);
  Eigen::Matrix<double, 2, 6> Hc;
  Eigen::Matrix<double, 2, 3> Hf;
  const auto z = project_point(c, T_body_cam, p, &Hc, &Hf);
  ASSERT_TRUE(z.has_value());
  const double eps = 1e-7;
  for (int i = 0; i < 6; ++i) {
    Clone cp = c;
    Vec3 d = Vec3::Zero();
    d(i % 3) = eps;
    if (i < 3) {
      cp.R_world_body = exp_so3(d) * c.R_world_body;
    } else {
      cp.p_world_m += d;
    }
    const auto zp = project_point(cp, T_body_cam, p, nullptr, nullptr);
    ASSERT_TRUE(zp.has_value());
    EXPECT_LT(((*zp - *z) / eps - Hc.col(i)).norm(), 1e-5) << "clone column " << i;
  }
  for (int i = 0; i < 3; ++i) {
    Vec3 pp = p;
    pp(i) += eps;
    const auto zp = project_point(c, T_body_cam, pp, nullptr, nullptr);
    EXPECT_LT(((*zp - *z) / eps - Hf.col(i)).norm(), 1e-5) << "point column " << i;
  }
  // Behind the camera: no projection.
  EXPECT_FALSE(project_point(c, T_body_cam, Vec3(0.3, -0.2, 3.0), nullptr, nullptr));
}

TEST(Measurement, RangeUpdatePullsHeightAndGatesOutliers) {
  MsckfFilter filter(MsckfOptions{}, Iso3::Identity());
  ImuState s;
  s.t_ns = kStart;
  s.p_world_m = Vec3(0, 0, 0);
  s.R_world_body = rpy(0.2, 0.0, 0.0);  // tilted: the beam is longer than the height
  Mat15 P = Mat15::Identity() * 1e-6;
  P.block<3, 3>(kPos, kPos) = Mat3::Identity() * 0.04;  // 0.2 m position std
  filter.initialize(s, P);
  RangeReading r;
  r.t_sample_ns = kStart;
  r.valid = true;
  r.range_m = 1.5 / std::cos(0.2);  // learns the floor 1.5 m below
  EXPECT_FALSE(filter.range_update(r));
  r.range_m = 1.7 / std::cos(0.2);  // now 1.7 m above that floor → z = +0.2
  EXPECT_TRUE(filter.range_update(r));
  EXPECT_NEAR(filter.state().p_world_m.z(), 0.2, 0.01);
  EXPECT_LT(filter.covariance()(kPos + 2, kPos + 2), 0.001);
  r.range_m = 5.0;  // an obstacle under the beam: gated out
  EXPECT_FALSE(filter.range_update(r));
  EXPECT_EQ(filter.stats().range_rejected, 1);
  EXPECT_NEAR(filter.state().p_world_m.z(), 0.2, 0.01);
}

TEST(Measurement, GyroBiasUpdateIsAWeightedMeanAndGatesOutliers) {
  MsckfFilter filter(MsckfOptions{}, Iso3::Identity());
  ImuState s;
  s.t_ns = kStart;
  Mat15 P = Mat15::Identity() * 1e-6;
  P.block<3, 3>(kBg, kBg) = Mat3::Identity() * 1e-4;  // 10 mrad/s bias std
  filter.initialize(s, P);
  // Equal prior and measurement sigmas: the estimate lands halfway, the variance halves.
  EXPECT_TRUE(filter.gyro_bias_update(Vec3(0.012, -0.006, 0.0), 0.01));
  EXPECT_NEAR(filter.state().gyro_bias_rad_s.x(), 0.006, 1e-6);
  EXPECT_NEAR(filter.state().gyro_bias_rad_s.y(), -0.003, 1e-6);
  EXPECT_NEAR(filter.covariance()(kBg, kBg), 0.5e-4, 1e-8);
  EXPECT_EQ(filter.stats().rate_updates, 1);
  // 0.2 rad/s off is no bias (a turn the image test missed): refused, state kept.
  EXPECT_FALSE(filter.gyro_bias_update(Vec3(0.2, 0.0, 0.0), 0.01));
  EXPECT_EQ(filter.stats().rate_rejected, 1);
  EXPECT_NEAR(filter.state().gyro_bias_rad_s.x(), 0.006, 1e-6);
}

TEST(Triangulation, RecoversKnownPointFromKnownPoses) {
  const Vec3 p(0.4, -0.3, 0.0);
  std::vector<Iso3> poses;
  std::vector<Vec2> xy;
  for (int i = 0; i < 6; ++i) {
    Iso3 T = Iso3::Identity();
    T.linear() = R_body_cam_downward() * exp_so3(Vec3(0.02 * i, -0.01 * i, 0.03 * i));
    T.translation() = Vec3(0.1 * i, 0.05 * i, 1.5 + 0.02 * i);
    const Vec3 pc = T.inverse() * p;
    poses.push_back(T);
    xy.emplace_back(pc.x() / pc.z(), pc.y() / pc.z());
  }
  const auto est = triangulate(poses, xy, 0.1, 60.0, 1e-3, 0.01);
  ASSERT_TRUE(est.has_value());
  EXPECT_LT((*est - p).norm(), 1e-9);
  // With 1 px of noise (f = 400) the point is still within a few cm.
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 1.0 / 400.0);
  std::vector<Vec2> noisy = xy;
  for (Vec2& v : noisy) v += Vec2(noise(rng), noise(rng));
  const auto est_noisy = triangulate(poses, noisy, 0.1, 60.0, 3.0 / 400.0, 0.01);
  ASSERT_TRUE(est_noisy.has_value());
  EXPECT_LT((*est_noisy - p).norm(), 0.05);
  // Pure rotation: no baseline, no point.
  std::vector<Iso3> rot = poses;
  for (Iso3& T : rot) T.translation() = Vec3(0, 0, 1.5);
  std::vector<Vec2> xy_rot;
  for (const Iso3& T : rot) {
    const Vec3 pc = T.inverse() * p;
    xy_rot.emplace_back(pc.x() / pc.z(), pc.y() / pc.z());
  }
  EXPECT_FALSE(triangulate(rot, xy_rot, 0.1, 60.0, 1e-3, 0.01).has_value());
  // An inconsistent observation (outlier) fails the fit.
  std::vector<Vec2> bad = xy;
  bad[3] += Vec2(0.05, -0.04);
  EXPECT_FALSE(triangulate(poses, bad, 0.1, 60.0, 3.0 / 400.0, 0.01).has_value());
}

TEST(Chi2, QuantilesCloseToTables) {
  EXPECT_NEAR(chi2_95(1), 3.841, 0.05);
  EXPECT_NEAR(chi2_95(3), 7.815, 0.03);
  EXPECT_NEAR(chi2_95(10), 18.307, 0.05);
  EXPECT_NEAR(chi2_95(30), 43.773, 0.05);
  EXPECT_NEAR(chi2_95(40), 55.758, 0.1);
  EXPECT_NEAR(chi2_95(100), 124.342, 0.2);
}

// A synthetic scene: ground points, a camera flying at constant velocity looking down, exact
// IMU and noise-free observations.
struct Scene {
  std::vector<Vec3> points;
  Iso3 T_body_cam = Iso3::Identity();
  Vec3 v_true{1.0, 0.3, 0.0};   // at t = 0
  Vec3 a_true{-2.0, 1.5, 0.5};  // constant: scale is observable only through acceleration
  Vec3 p0{0.0, 0.0, 2.0};
  Scene() {
    T_body_cam.linear() = R_body_cam_downward();
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.5, 1.5);
    for (int i = 0; i < 60; ++i) points.emplace_back(0.4 + u(rng), 0.12 + u(rng), 0.0);
  }
  [[nodiscard]] Vec3 position(double t) const { return p0 + v_true * t + 0.5 * a_true * t * t; }
  [[nodiscard]] Vec3 velocity(double t) const { return v_true + a_true * t; }
  [[nodiscard]] ImuSample imu(int64_t t_ns) const {
    ImuSample s;
    s.t_sample_ns = t_ns;
    s.accel_m_s2 = a_true + Vec3(0, 0, kG);
    return s;
  }
  /// Track ids of the points (100, 101, ...).
  [[nodiscard]] std::vector<uint64_t> ids() const {
    std::vector<uint64_t> out(points.size());
    for (size_t i = 0; i < out.size(); ++i) out[i] = 100 + i;
    return out;
  }
  /// Propagates `filter` on the exact IMU (from t_imu on) to frame `frame` (frames 50 ms apart
  /// from kStart), clones it there and returns the noise-free observations of every point;
  /// nullopt if a point is behind the camera.
  std::optional<std::vector<Vec2>> advance(MsckfFilter& filter, int64_t& t_imu,
                                           uint64_t frame) const {
    const int64_t t_frame = kStart + static_cast<int64_t>(frame - 1) * 50'000'000;
    std::vector<ImuSample> samples;
    for (; t_imu <= t_frame; t_imu += 5'000'000) samples.push_back(imu(t_imu));
    filter.propagate(samples, t_frame);
    filter.augment(frame);
    Clone truth;
    truth.p_world_m = position(static_cast<double>(t_frame - kStart) * 1e-9);
    std::vector<Vec2> xy;
    for (const Vec3& p : points) {
      const auto z = project_point(truth, T_body_cam, p, nullptr, nullptr);
      if (!z) return std::nullopt;
      xy.push_back(*z);
    }
    return xy;
  }
  /// Tracks every point over `frames` frames from t = 0, then ends them all at once: one
  /// update over all clones. False if a point left the view or no update happened.
  bool track_window_and_update(MsckfFilter& filter, uint64_t frames) const {
    const std::vector<uint64_t> point_ids = ids();
    int64_t t = kStart;
    for (uint64_t frame = 1; frame <= frames; ++frame) {
      const auto xy = advance(filter, t, frame);
      if (!xy) return false;
      filter.update_features(frame, point_ids, *xy, true);
    }
    filter.update_features(frames + 1, {}, {}, false);
    return filter.stats().feature_updates == 1;
  }
};

/// The synthetic updates' start: pose and gyro bias near known, the velocity as given.
Mat15 scene_covariance(double velocity_sigma_m_s) {
  Mat15 P = Mat15::Zero();
  P.block<3, 3>(kTheta, kTheta) = Mat3::Identity() * 1e-6;
  P.block<3, 3>(kPos, kPos) = Mat3::Identity() * 1e-6;
  P.block<3, 3>(kVel, kVel) = Mat3::Identity() * velocity_sigma_m_s * velocity_sigma_m_s;
  P.block<3, 3>(kBg, kBg) = Mat3::Identity() * 1e-8;
  P.block<3, 3>(kBa, kBa) = Mat3::Identity() * 1e-4;
  return P;
}

TEST(Update, SyntheticSceneCorrectsVelocityWithPlausibleNees) {
  const Scene scene;
  MsckfOptions options;
  options.max_clones = 11;
  MsckfFilter filter(options, scene.T_body_cam);
  ImuState s0;
  s0.t_ns = kStart;
  s0.p_world_m = scene.p0;
  const Vec3 v_error(0.06, -0.04, 0.02);
  s0.v_world_m_s = scene.v_true + v_error;
  Mat15 P = Mat15::Zero();
  P.block<3, 3>(kTheta, kTheta) = Mat3::Identity() * 1e-6;
  P.block<3, 3>(kPos, kPos) = Mat3::Identity() * 1e-6;
  P.block<3, 3>(kVel, kVel) = Mat3::Identity() * 0.04;
  P.block<3, 3>(kBg, kBg) = Mat3::Identity() * 1e-8;
  P.block<3, 3>(kBa, kBa) = Mat3::Identity() * 1e-4;
  filter.initialize(s0, P);
  const double v_err_before = v_error.norm();
  const std::vector<uint64_t> ids = scene.ids();
  int64_t t = kStart;
  const uint64_t frames = 10;
  for (uint64_t frame = 1; frame <= frames; ++frame) {
    const auto xy = scene.advance(filter, t, frame);
    ASSERT_TRUE(xy.has_value());
    filter.update_features(frame, ids, *xy, true);
    EXPECT_EQ(filter.stats().feature_updates, 0);  // nothing finished yet
  }
  // Every track ends at the next frame: one update over all clones.
  const double t_last = 0.05 * static_cast<double>(frames - 1);
  const ImuState before = filter.state();
  const double pos_err_before = (filter.clones().back().p_world_m - scene.position(t_last)).norm();
  filter.update_features(frames + 1, {}, {}, false);
  ASSERT_EQ(filter.stats().feature_updates, 1);
  EXPECT_GT(filter.stats().features_used, 20);
  const ImuState& after = filter.state();
  const Vec3 v_err = after.v_world_m_s - scene.velocity(t_last);
  EXPECT_LT(v_err.norm(), 0.1 * v_err_before)
      << "before " << before.v_world_m_s.transpose() << " after " << after.v_world_m_s.transpose();
  // The diagnostic dv is the update's own velocity change (no propagation ran in between).
  EXPECT_LT((filter.stats().last_update_dv_m_s - (after.v_world_m_s - before.v_world_m_s)).norm(),
            1e-12);
  EXPECT_GT(filter.stats().last_update_dv_m_s.norm(), 0.5 * v_err_before);
  const double pos_err_after = (filter.clones().back().p_world_m - scene.position(t_last)).norm();
  EXPECT_LT(pos_err_after, 0.2 * pos_err_before);
  // NEES of the velocity: well inside a 3-dof chi-square at 99.9 % (16.3).
  const Mat3 Pv = filter.covariance().block<3, 3>(kVel, kVel);
  const double nees = v_err.dot(Pv.ldlt().solve(v_err));
  EXPECT_LT(nees, 16.3);
  EXPECT_GT(Pv.trace(), 0.0);
  const double pv_before = P.block<3, 3>(kVel, kVel).trace();
  EXPECT_LT(Pv.trace(), 0.1 * pv_before);
}

TEST(Update, WindowSlidesAndGatesAnOutlierTrack) {
  const Scene scene;
  MsckfOptions options;
  options.max_clones = 5;
  MsckfFilter filter(options, scene.T_body_cam);
  ImuState s0;
  s0.t_ns = kStart;
  s0.p_world_m = scene.p0;
  s0.v_world_m_s = scene.v_true;
  Mat15 P = Mat15::Identity() * 1e-6;
  P.block<3, 3>(kVel, kVel) = Mat3::Identity() * 0.01;
  filter.initialize(s0, P);
  const std::vector<uint64_t> ids = scene.ids();
  int64_t t = kStart;
  for (uint64_t frame = 1; frame <= 12; ++frame) {
    auto xy = scene.advance(filter, t, frame);
    ASSERT_TRUE(xy.has_value());
    // Track 100 slides along the image (a moving object): it must fail the gate.
    (*xy)[0] += Vec2(0.01 * static_cast<double>(frame), 0.0);
    filter.update_features(frame, ids, *xy, true);
    EXPECT_LE(filter.clones().size(), 5U);
    EXPECT_EQ(filter.covariance().rows(),
              kImuDim + kCloneDim * static_cast<int>(filter.clones().size()));
  }
  EXPECT_GT(filter.stats().feature_updates, 0);
  EXPECT_GE(filter.stats().features_rejected_total, 1);  // the sliding track
  EXPECT_LT((filter.state().v_world_m_s - scene.velocity(0.55)).norm(), 0.01);
  EXPECT_EQ(filter.check_divergence(), Divergence::kNone);
}

// The end of a still spell that was really a creep: the filter believes v = 0 ± 0.012 m/s (what
// the zero-velocity updates leave), the vehicle drifts at 0.05 m/s. Its clones then sit mm apart
// in a direction that is noise; the tracks fit to them triangulate at a few cm and their
// translation Jacobian (∝ 1/depth) would claim the speed to mm/s — at the wrong value. Returns
// the velocity NEES after the first feature update and the velocity sigma [m/s] it leaves.
std::pair<double, double> creep_update(double unresolved_baseline_sigmas, int update_iterations) {
  Scene scene;
  scene.v_true = Vec3(0.05, 0.0, 0.0);
  scene.a_true = Vec3::Zero();  // a steady creep: the IMU cannot see it
  scene.p0 = Vec3(0.0, 0.0, 1.5);
  MsckfOptions options;
  options.max_clones = 11;
  options.unresolved_baseline_sigmas = unresolved_baseline_sigmas;
  options.update_iterations = update_iterations;
  MsckfFilter filter(options, scene.T_body_cam);
  ImuState s0;
  s0.t_ns = kStart;
  s0.p_world_m = scene.p0;
  s0.v_world_m_s = Vec3(0.009, 0.004, 0.0);  // what the spell left: near zero, direction noise
  filter.initialize(s0, scene_covariance(0.012));
  const uint64_t frames = 11;
  if (!scene.track_window_and_update(filter, frames)) return {-1.0, -1.0};
  const double t_last = 0.05 * static_cast<double>(frames - 1);
  const Vec3 v_err = filter.state().v_world_m_s - scene.velocity(t_last);
  const Mat3 Pv = filter.covariance().block<3, 3>(kVel, kVel);
  return {v_err.dot(Pv.ldlt().solve(v_err)), std::sqrt(Pv.trace() / 3.0)};
}

TEST(Update, ATrackOnAnUnresolvedBaselineClaimsLessAboutTheSpeed) {
  // Without the rule the first update is confidently wrong (NEES in the hundreds): the mechanism.
  const auto [nees_off, sigma_off] = creep_update(0.0, 1);
  ASSERT_GE(nees_off, 0.0) << "the rig did not run (" << nees_off << ")";
  EXPECT_GT(nees_off, 100.0) << "sigma " << sigma_off;
  // With it (its default bounds) the same plain update is far less inconsistent (42.8 against
  // 237 here): not fully consistent — the cap on the extra noise keeps a slow ramp's updates
  // strong. (Iterating the update does the rest: IteratingTheUpdate... below.)
  const MsckfOptions defaults;
  ASSERT_GT(defaults.unresolved_baseline_sigmas, 0.0);
  const auto [nees, sigma] = creep_update(defaults.unresolved_baseline_sigmas, 1);
  ASSERT_GE(nees, 0.0) << "the rig did not run (" << nees << ")";
  EXPECT_LT(nees, 0.25 * nees_off) << "velocity NEES with the rule; sigma " << sigma;
  EXPECT_GT(sigma, sigma_off);  // it claims less
}

TEST(Update, IteratingTheUpdateReTriangulatesAtTheCorrectedSpeed) {
  // The same creep: re-linearised at the state the first pass moved to, the tracks triangulate
  // on longer baselines and their Jacobians stop pinning the wrong speed: consistent (3-dof
  // 99.9 %: 16.3) where the single pass is not (237 / 42.8 against 11.5 / 10.3 here).
  for (const double k : {0.0, MsckfOptions{}.unresolved_baseline_sigmas}) {
    const auto [nees1, sigma1] = creep_update(k, 1);
    const auto [nees3, sigma3] = creep_update(k, 3);
    ASSERT_GE(nees1, 0.0) << "the rig did not run (" << nees1 << ")";
    ASSERT_GE(nees3, 0.0) << "the rig did not run (" << nees3 << ")";
    std::printf("baseline rule %.1f: NEES %.1f (sigma %.4f) single, %.1f (sigma %.4f) iterated\n",
                k, nees1, sigma1, nees3, sigma3);
    EXPECT_LT(nees3, 0.5 * nees1) << "rule " << k;
    EXPECT_LT(nees3, 16.3) << "rule " << k;
  }
}

// A forward camera over a floor the rangefinder has found, cruising with too little
// acceleration to show the scale, its speed 10 % high. Returns the speed error after one feature
// update over 11 clones and the floor tracks the update used.
std::pair<double, int> forward_floor_update(bool floor_tracks) {
  Scene scene;
  scene.T_body_cam.linear() << 0, 0, 1, -1, 0, 0, 0, -1, 0;  // camera z along body x
  scene.v_true = Vec3(1.0, 0.0, 0.0);
  scene.a_true = Vec3(0.02, 0.0, 0.0);
  scene.p0 = Vec3(0.0, 0.0, 1.3);
  scene.points.clear();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 30; ++i) {  // the floor 2.5–6 m ahead
    scene.points.emplace_back(2.5 + 3.5 * u(rng), -1.2 + 2.4 * u(rng), 0.0);
  }
  for (int i = 0; i < 30; ++i) {  // a side wall from 0.4 m up
    scene.points.emplace_back(2.0 + 4.0 * u(rng), 1.5, 0.4 + 2.0 * u(rng));
  }
  MsckfOptions options;
  options.max_clones = 11;
  options.ground_plane_tracks = floor_tracks;
  MsckfFilter filter(options, scene.T_body_cam);
  ImuState s0;
  s0.t_ns = kStart;
  s0.p_world_m = scene.p0;
  // 10 %: a free triangulation would put the floor 13 cm off; the scale-free test does not care.
  s0.v_world_m_s = 1.1 * scene.v_true;
  filter.initialize(s0, scene_covariance(0.2));
  RangeReading range;
  range.t_sample_ns = kStart;
  range.valid = true;
  range.range_m = 1.3;
  (void)filter.range_update(range);  // learns the floor at z = 0
  const uint64_t frames = 11;
  if (!scene.track_window_and_update(filter, frames)) return {-1.0, -1};
  const double t_last = 0.05 * static_cast<double>(frames - 1);
  return {(filter.state().v_world_m_s - scene.velocity(t_last)).norm(),
          filter.stats().plane_features};
}

TEST(Update, AForwardCamerasFloorTracksGiveTheScale) {
  const auto [err_free, floor_free] = forward_floor_update(false);
  const auto [err_floor, floor_used] = forward_floor_update(true);
  ASSERT_GE(err_free, 0.0) << "the rig did not run (" << err_free << ")";
  ASSERT_GE(err_floor, 0.0) << "the rig did not run (" << err_floor << ")";
  std::printf("speed error after the update: %.4f m/s free, %.4f m/s with %d floor tracks\n",
              err_free, err_floor, floor_used);
  EXPECT_EQ(floor_free, 0);
  // Floor points only (30 here), none of the wall's (its lowest point is 0.4 m up).
  EXPECT_GE(floor_used, 20);
  EXPECT_LE(floor_used, 30);
  // Without the floor the 10 % speed error is a scale the tracks cannot see.
  EXPECT_GT(err_free, 0.05);
  EXPECT_LT(err_floor, 0.2 * err_free);
}

// Information the filter holds about a rotation of the whole world about gravity (yaw), which
// no camera or IMU can observe: Nᵀ P⁻¹ N, N = (δθ = e3, δp = e3×p, δv = e3×v) on the IMU and
// (e3, e3×p) on each clone, all at the points the Jacobians were taken (after a propagation the
// IMU's p, v are its first estimates; a clone's is its p_first_world_m).
double yaw_information(const MsckfFilter& filter) {
  const Vec3 e3 = Vec3::UnitZ();
  const ImuState& s = filter.state();
  VecX N = VecX::Zero(filter.covariance().rows());
  N.segment<3>(kTheta) = e3;
  N.segment<3>(kPos) = e3.cross(s.p_world_m);
  N.segment<3>(kVel) = e3.cross(s.v_world_m_s);
  for (size_t i = 0; i < filter.clones().size(); ++i) {
    const auto o = static_cast<Eigen::Index>(kImuDim + kCloneDim * i);
    N.segment<3>(o) = e3;
    N.segment<3>(o + 3) = e3.cross(filter.clones()[i].p_first_world_m);
  }
  return N.dot(filter.covariance().ldlt().solve(N));
}

// Yaw information after flying the scene's window `frames` frames with a velocity error the
// updates correct; `first` is that information after the first propagation.
double yaw_information_after_updates(bool fej, int update_iterations, double& first) {
  const Scene scene;
  MsckfOptions options;
  options.max_clones = 5;  // the window slides: an update every frame from frame 6 on
  options.first_estimate_jacobians = fej;
  options.update_iterations = update_iterations;
  MsckfFilter filter(options, scene.T_body_cam);
  ImuState s0;
  s0.t_ns = kStart;
  s0.p_world_m = scene.p0;
  s0.v_world_m_s = scene.v_true + Vec3(0.08, -0.06, 0.03);
  Mat15 P = Mat15::Identity() * 1e-6;
  P(kTheta + 2, kTheta + 2) = 1e-2;  // yaw 0.1 rad: room to gain (spurious) information
  P.block<3, 3>(kPos, kPos) = Mat3::Identity() * 1e-4;
  P.block<3, 3>(kVel, kVel) = Mat3::Identity() * 0.01;
  P.block<3, 3>(kBa, kBa) = Mat3::Identity() * 1e-4;
  filter.initialize(s0, P);
  int64_t t_imu = kStart;
  double last = 0.0;
  for (uint64_t frame = 1; frame <= 16; ++frame) {
    const int64_t t_frame = kStart + static_cast<int64_t>(frame - 1) * 50'000'000;
    std::vector<ImuSample> samples;
    for (; t_imu <= t_frame; t_imu += 5'000'000) samples.push_back(scene.imu(t_imu));
    filter.propagate(samples, t_frame);
    // Before the clone: a fresh clone is a copy of the IMU pose and makes P singular.
    last = yaw_information(filter);
    if (frame == 1) first = last;
    filter.augment(frame);
    Clone truth;
    truth.p_world_m = scene.position(static_cast<double>(t_frame - kStart) * 1e-9);
    std::vector<Vec2> xy;
    for (const Vec3& p : scene.points)
      xy.push_back(*project_point(truth, scene.T_body_cam, p, nullptr, nullptr));
    // Each point is a new track every 4 frames, staggered: some tracks end at every frame.
    std::vector<uint64_t> ids(scene.points.size());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = 100 + i + 1000 * ((frame + i) / 4);
    filter.update_features(frame, ids, xy, true);
  }
  EXPECT_GT(filter.stats().feature_updates, 10);
  // Short tracks (4 frames): the updates correct, slowly (0.104 m/s → 0.06 m/s either way).
  EXPECT_LT((filter.state().v_world_m_s - scene.velocity(0.75)).norm(), 0.07);
  return last;
}

TEST(Consistency, FirstEstimateJacobiansGainNoYawInformationFromUpdates) {
  // With FEJ the updates' Jacobians and the propagation share one linearisation point per state,
  // so the feature updates add no information along the yaw direction (process noise only
  // removes some), iterated or not. Linearised at the corrected means, each correction makes
  // yaw look observed: 1.8x the prior's information with the plain update, 1.4x iterated (its
  // passes end nearer the truth, so each correction is smaller, but it is still spurious).
  const int iterated = MsckfOptions{}.update_iterations;
  ASSERT_GT(iterated, 1);
  for (const int iterations : {1, iterated}) {
    double first_fej = 0.0;
    const double fej = yaw_information_after_updates(true, iterations, first_fej);
    EXPECT_LE(fej, first_fej * 1.001) << iterations << ": first " << first_fej << " last " << fej;
  }
  double first_plain = 0.0;
  const double plain = yaw_information_after_updates(false, 1, first_plain);
  EXPECT_GT(plain, first_plain * 1.5) << "first " << first_plain << " last " << plain;
  double first_iterated = 0.0;
  const double no_fej = yaw_information_after_updates(false, iterated, first_iterated);
  EXPECT_GT(no_fej, first_iterated * 1.2) << "first " << first_iterated << " last " << no_fej;
  std::printf("yaw information gained without FEJ: %.2fx plain, %.2fx iterated\n",
              plain / first_plain, no_fej / first_iterated);
}

// Engine-level helpers: a still IMU with a tilt and biases, frames with fixed features.
struct StillRig {
  Mat3 R_world_body = rpy(0.08, -0.05, 0.0);
  Vec3 gyro_bias{0.004, -0.003, 0.002};
  Vec3 accel_bias{0.0, 0.0, 0.0};
  int64_t t_imu{kStart};
  void feed_imu(VioEngine& engine, int64_t until_ns) {
    for (; t_imu <= until_ns; t_imu += 5'000'000) {
      ImuSample s;
      s.t_sample_ns = t_imu;
      s.gyro_rad_s = gyro_bias;
      s.accel_m_s2 = R_world_body.transpose() * Vec3(0, 0, kG) + accel_bias;
      engine.add_imu(s);
    }
  }
  static TrackedFrame frame(int64_t t_ns, int n_features) {
    TrackedFrame f;
    f.t_cam_ns = t_ns;
    for (int i = 0; i < n_features; ++i) {
      FeatureObservation o;
      o.id = static_cast<uint64_t>(i) + 1;
      const int row = i / 10;  // ten features per row
      o.xy_norm = Vec2(-0.5 + 0.1 * (i % 10), -0.4 + 0.1 * row);
      o.px = Vec2(320 + 400 * o.xy_norm.x(), 240 + 400 * o.xy_norm.y());
      f.features.push_back(o);
    }
    f.mean_parallax_px = 0.0;
    return f;
  }
};

TEST(Initialization, StaticInitAlignsGravityAndGyroBias) {
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  StillRig rig;
  std::optional<VioEstimate> est;
  int64_t t = kStart;
  for (; t < kStart + 400'000'000; t += 50'000'000) {
    rig.feed_imu(*engine, t);
    EXPECT_FALSE(engine->add_tracked(StillRig::frame(t, 40)).has_value()) << "too early";
  }
  for (int k = 0; k < 4; ++k, t += 50'000'000) {
    rig.feed_imu(*engine, t);
    est = engine->add_tracked(StillRig::frame(t, 40));
  }
  ASSERT_TRUE(est.has_value());
  EXPECT_NE(est->state, EstimatorState::kInit);
  EXPECT_EQ(est->t_ns, t - 50'000'000);
  const Mat3 R = est->T_world_body.linear();
  // Roll/pitch agree with the truth; yaw is defined as 0.
  EXPECT_LT((R.col(2) - rig.R_world_body.col(2)).norm(), 1e-6);
  EXPECT_NEAR(std::atan2(R(1, 0), R(0, 0)), 0.0, 1e-9);
  EXPECT_LT((est->gyro_bias_rad_s - rig.gyro_bias).norm(), 1e-4);
  EXPECT_LT(est->v_world_m_s.norm(), 0.01);
}

TEST(Zupt, StillHoverDoesNotDriftAndConverges) {
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  StillRig rig;
  rig.accel_bias = Vec3(0.03, -0.02, 0.02);  // unknown to the filter: ZUPT must hold it
  std::optional<VioEstimate> est;
  std::optional<Vec3> first;
  for (int64_t t = kStart; t < kStart + 20'000'000'000; t += 50'000'000) {
    rig.feed_imu(*engine, t);
    est = engine->add_tracked(StillRig::frame(t, 40));
    if (est && !first) first = est->T_world_body.translation();
  }
  ASSERT_TRUE(est.has_value());
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(engine->reset_counter(), 0);
  EXPECT_EQ(est->state, EstimatorState::kConverged);
  EXPECT_GT(engine->filter().stats().zupt_updates, 300);
  EXPECT_LT((est->T_world_body.translation() - *first).norm(), 0.05);
  EXPECT_LT(est->v_world_m_s.norm(), 0.02);
}

// "Converged" is what the covariance says, not only an update count: pre-arm passes on it. A
// still start given a wide velocity prior (as a start the image cannot confirm gets, 1 m/s) is
// converging until the zero-velocity updates have brought every velocity axis under the limit.
TEST(Zupt, ConvergedWaitsForTheVelocitySigmaNotOnlyTheUpdateCount) {
  VioOptions options;
  options.filter.converged_after_updates = 0;  // the count alone would say converged at once
  options.filter.init_velocity_sigma_m_s = 1.0;
  options.filter.converged_max_velocity_sigma_m_s = 0.3;
  auto engine = VioEngine::create(options, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  StillRig rig;
  int converging_wide = 0;  // estimates not converged while a velocity sigma was > 0.3
  int converged = 0;
  std::optional<VioEstimate> est;
  for (int64_t t = kStart; t < kStart + 5'000'000'000; t += 50'000'000) {
    rig.feed_imu(*engine, t);
    est = engine->add_tracked(StillRig::frame(t, 40));
    if (!est) continue;
    const double worst_sigma = std::sqrt(est->velocity_covariance.diagonal().maxCoeff());
    if (est->state == EstimatorState::kConverged) {
      ++converged;
      EXPECT_LE(worst_sigma, 0.3) << "converged with a velocity sigma of " << worst_sigma;
    } else if (worst_sigma > 0.3) {
      ++converging_wide;  // converging, or degraded while the image test waits for its span
    }
  }
  ASSERT_TRUE(est.has_value());
  EXPECT_GT(converging_wide, 0) << "the start's velocity sigma was never above the limit";
  EXPECT_GT(converged, 0);
  EXPECT_EQ(est->state, EstimatorState::kConverged);
  EXPECT_FALSE(VioEngine::create(
      [] {
        VioOptions bad;
        bad.filter.converged_max_velocity_sigma_m_s = 0.0;
        return bad;
      }(),
      CameraCalibration{}));
}

TEST(Divergence, StarvationResetsAndCountsAndReinitialises) {
  VioOptions options;
  options.filter.diverge_starved_frames = 10;
  auto engine = VioEngine::create(options, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  StillRig rig;
  int64_t t = kStart;
  std::vector<EstimatorState> states;
  for (; t < kStart + 1'500'000'000; t += 50'000'000) {
    rig.feed_imu(*engine, t);
    auto est = engine->add_tracked(StillRig::frame(t, 0));  // camera sees nothing
    if (est) states.push_back(est->state);
    if (engine->reset_counter() > 0) break;
  }
  ASSERT_EQ(engine->reset_counter(), 1);
  ASSERT_FALSE(states.empty());
  EXPECT_EQ(states.back(), EstimatorState::kFailed);
  EXPECT_NE(std::find(states.begin(), states.end(), EstimatorState::kDegraded), states.end());
  // Right after the reset: no estimate until the IMU window refills, then a fresh init.
  t += 50'000'000;
  rig.feed_imu(*engine, t);
  EXPECT_FALSE(engine->add_tracked(StillRig::frame(t, 40)).has_value());
  std::optional<VioEstimate> est;
  for (int k = 0; k < 20 && !est; ++k) {
    t += 50'000'000;
    rig.feed_imu(*engine, t);
    est = engine->add_tracked(StillRig::frame(t, 40));
  }
  ASSERT_TRUE(est.has_value());
  EXPECT_EQ(est->reset_counter, 1);
  EXPECT_EQ(est->state, EstimatorState::kConverging);
}

TEST(Divergence, AbsurdVelocityResets) {
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  StillRig rig;
  int64_t t = kStart;
  for (; t < kStart + 700'000'000; t += 50'000'000) {
    rig.feed_imu(*engine, t);
    engine->add_tracked(StillRig::frame(t, 40));
  }
  ASSERT_EQ(engine->reset_counter(), 0);
  // A broken accelerometer: 60 m/s² sideways for a second.
  std::optional<VioEstimate> last;
  for (int k = 0; k < 20 && engine->reset_counter() == 0; ++k, t += 50'000'000) {
    for (; rig.t_imu <= t; rig.t_imu += 5'000'000) {
      ImuSample s;
      s.t_sample_ns = rig.t_imu;
      s.gyro_rad_s = rig.gyro_bias;
      s.accel_m_s2 = Vec3(60.0, 0.0, kG);
      engine->add_imu(s);
    }
    last = engine->add_tracked(StillRig::frame(t, 40));
  }
  EXPECT_EQ(engine->reset_counter(), 1);
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->state, EstimatorState::kFailed);
}

TEST(VioEngine, RejectsBadOptions) {
  CameraCalibration camera;
  camera.fx = 0.0;
  auto engine = VioEngine::create(VioOptions{}, camera);
  ASSERT_FALSE(engine.has_value());
  EXPECT_NE(engine.error().message.find("focal"), std::string::npos);
  // Each bad filter option is refused with an error that names it.
  const auto expect_refused = [](const auto& set, const char* name) {
    VioOptions options;
    set(options.filter);
    auto e = VioEngine::create(options, CameraCalibration{});
    ASSERT_FALSE(e.has_value()) << name;
    EXPECT_NE(e.error().message.find(name), std::string::npos) << e.error().message;
  };
  expect_refused([](MsckfOptions& f) { f.max_clones = 1; }, "max_clones");
  expect_refused([](MsckfOptions& f) { f.unresolved_baseline_sigmas = -1.0; },
                 "unresolved_baseline_sigmas");
  for (const double band : {0.0, 0.5}) {
    expect_refused([band](MsckfOptions& f) { f.ground_plane_member_band = band; },
                   "ground_plane_member_band");
  }
  for (const int iterations : {0, 11}) {
    expect_refused([iterations](MsckfOptions& f) { f.update_iterations = iterations; },
                   "update_iterations");
  }
}

TEST(VioEngine, ResetCountsUpAndForgetsTheState) {
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  StillRig rig;
  int64_t t = kStart;
  std::optional<VioEstimate> est;
  for (; t < kStart + 800'000'000; t += 50'000'000) {
    rig.feed_imu(*engine, t);
    est = engine->add_tracked(StillRig::frame(t, 40));
  }
  ASSERT_TRUE(est.has_value());
  EXPECT_EQ(engine->reset_counter(), 0);
  engine->reset();
  EXPECT_EQ(engine->reset_counter(), 1);
  EXPECT_FALSE(engine->filter().initialized());
  rig.feed_imu(*engine, t);
  EXPECT_FALSE(engine->add_tracked(StillRig::frame(t, 40)).has_value());
}

}  // namespace
}  // namespace vn::vio
