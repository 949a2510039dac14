// Trajectories: smoothness, bounds, attitude consistent with acceleration, file splines.
#include <gtest/gtest.h>

#include "sim/simulator.hpp"
#include "sim/trajectory.hpp"
#include "sim_test_util.hpp"

namespace vn::sim {
namespace {

std::shared_ptr<const Trajectory> builtin(const std::string& name, double h, double speed,
                                          double yaw_rate = 1.0) {
  TrajectoryParams p;
  p.height_m = h;
  p.speed_m_s = speed;
  p.yaw_rate_rad_s = yaw_rate;
  auto t = make_builtin_trajectory(name, p);
  EXPECT_TRUE(t) << name;
  return *t;
}

TEST(SimTrajectory, BuiltinsAreSmoothAndWithinSpeedHeightAndRateBounds) {
  for (const char* name : {"hover", "straight", "figure8", "yaw_spin", "aggressive"}) {
    for (double h : {0.3, 1.5, 10.0}) {
      const double speed = 5.0;
      const auto traj = builtin(name, h, speed, name == std::string("yaw_spin") ? 4.0 : 2.0);
      SCOPED_TRACE(std::string(name) + " h=" + std::to_string(h));
      double max_speed = 0.0;
      double max_rate = 0.0;
      double max_jump_a = 0.0;
      double max_jump_w = 0.0;
      double max_fd_v = 0.0;
      double max_fd_a = 0.0;
      double min_z = 1e9;
      double max_z = -1e9;
      constexpr double kDt = 1e-3;
      Pva prev = traj->pva(0.0);
      Vec3 prev_w = traj->omega_body(0.0);
      for (double t = kDt; t < 60.0; t += kDt) {
        const Pva s = traj->pva(t);
        const Vec3 w = traj->omega_body(t);
        max_speed = std::max(max_speed, s.v.head<2>().norm());
        max_rate = std::max(max_rate, w.norm());
        min_z = std::min(min_z, s.p.z());
        max_z = std::max(max_z, s.p.z());
        max_jump_a = std::max(max_jump_a, (s.a - prev.a).norm());
        max_jump_w = std::max(max_jump_w, (w - prev_w).norm());
        // Derivatives are consistent with the positions (central differences over ±kDt).
        const Pva lo = traj->pva(t - kDt);
        const Pva hi = traj->pva(t + kDt);
        max_fd_v = std::max(max_fd_v, ((hi.p - lo.p) / (2 * kDt) - s.v).norm());
        max_fd_a = std::max(max_fd_a, ((hi.v - lo.v) / (2 * kDt) - s.a).norm());
        prev = s;
        prev_w = w;
      }
      if (std::string(name) != "hover" && std::string(name) != "yaw_spin") {
        EXPECT_GT(max_speed, 0.97 * speed);
      }
      EXPECT_LE(max_speed, 1.001 * speed);
      EXPECT_LE(max_rate, 4.2);
      EXPECT_GE(min_z, 0.85 * h);
      EXPECT_LE(max_z, 1.15 * h);
      EXPECT_LT(max_fd_v, 1e-3);
      EXPECT_LT(max_fd_a, 1e-3);
      // Continuity: in 1 ms acceleration and rate change by little (no steps).
      EXPECT_LT(max_jump_a, 0.05);
      EXPECT_LT(max_jump_w, 0.05);
    }
  }
}

TEST(SimTrajectory, AttitudeTiltsIntoTheAccelerationLikeAQuadrotor) {
  const auto traj = builtin("aggressive", 2.0, 4.0);
  double max_tilt = 0.0;
  for (double t = 0.0; t < 20.0; t += 0.05) {
    const Vec3 f = traj->specific_force_body(t);
    // Thrust only: the specific force has no body x/y part and points up the body z axis.
    EXPECT_LT(f.head<2>().norm(), 1e-9) << t;
    EXPECT_GT(f.z(), 0.0);
    const Mat3 r = traj->rotation(t);
    max_tilt = std::max(max_tilt, std::acos(std::clamp(r(2, 2), -1.0, 1.0)));
    // Forward tilt sign: accelerating along body +x pitches the nose down (body z leans +x).
    const Vec3 a_body = r.transpose() * traj->pva(t).a;
    const Vec3 up_in_body = r.transpose() * Vec3::UnitZ();
    if (a_body.x() > 1.0) {
      EXPECT_LT(up_in_body.x(), 0.0) << t;
    }
  }
  EXPECT_GT(max_tilt, 0.1);  // it really manoeuvres
  EXPECT_LT(max_tilt, 0.9);  // and keeps the ground in view
}

TEST(SimTrajectory, UnknownNameIsRejectedByName) {
  TrajectoryParams p;
  auto t = make_builtin_trajectory("loop_the_loop", p);
  ASSERT_FALSE(t);
  EXPECT_NE(t.error().message.find("loop_the_loop"), std::string::npos);
}

TEST(SimTrajectory, FileSplineFollowsThePosesAndIsSmooth) {
  test::TempDir dir("spline");
  // A circle of radius 2 m at 0.5 rad/s, yaw following the tangent, written at 120 Hz.
  const double radius = 2.0;
  const double w = 0.5;
  auto pose = [&](double t) {
    return test::yaw_pose(Vec3(radius * std::cos(w * t), radius * std::sin(w * t), 3.0),
                          w * t + std::numbers::pi / 2);
  };
  const auto path = test::write_pose_file(dir.path() / "circle.txt", 12.0, 120.0, pose);
  auto samples = load_pose_file(path);
  ASSERT_TRUE(samples) << samples.error().describe();
  ASSERT_EQ(samples->size(), 1441U);
  TrajectoryParams params;
  params.height_m = 3.0;
  params.knot_dt_s = 0.05;
  for (bool file_attitude : {true, false}) {
    params.file_attitude = file_attitude;
    auto traj = make_spline_trajectory(*samples, params);
    ASSERT_TRUE(traj) << traj.error().describe();
    const double t0 = params.knot_dt_s;  // sim time 0 is the first knot with full support
    EXPECT_NEAR((*traj)->span_s(), 12.0 - 2 * params.knot_dt_s, 1e-6);
    for (double t = 0.0; t < (*traj)->span_s(); t += 0.137) {
      const Iso3 truth = pose(t + t0);
      const Pva s = (*traj)->pva(t);
      // Cubic B-spline with control points on the curve: error ~ dt²/6 · |a| = 0.2 mm.
      EXPECT_LT((s.p - truth.translation()).norm(), 1e-3) << t;
      const Vec3 v_truth(-radius * w * std::sin(w * (t + t0)), radius * w * std::cos(w * (t + t0)),
                         0);
      EXPECT_LT((s.v - v_truth).norm(), 1e-3) << t;
      EXPECT_NEAR(s.a.norm(), radius * w * w, 1e-3) << t;
      const Mat3 r = (*traj)->rotation(t);
      // Heading (body x projected) follows the file's yaw in both attitude modes.
      const Vec3 x_file = truth.linear().col(0);
      EXPECT_GT(r.col(0).head<2>().normalized().dot(x_file.head<2>()), 0.9999) << t;
      if (file_attitude) {
        EXPECT_LT(log_so3(r.transpose() * truth.linear()).norm(), 1e-3) << t;
        EXPECT_LT(((*traj)->omega_body(t) - Vec3(0, 0, w)).norm(), 1e-3) << t;
      }
    }
  }
}

TEST(SimTrajectory, FileHeightIsShiftedToTheRequestedMeanAndCheckedAgainstTheGround) {
  std::vector<PoseSample> samples;
  for (int i = 0; i <= 100; ++i) {
    PoseSample s;
    s.t_s = 5.0 + i * 0.01;
    s.p_world = Vec3(0.0, 0.0, -0.9 + 0.5 * std::sin(i * 0.05));  // below z = 0 in its own frame
    samples.push_back(s);
  }
  TrajectoryParams params;
  params.height_m = 2.0;
  auto traj = make_spline_trajectory(samples, params);
  ASSERT_TRUE(traj) << traj.error().describe();
  EXPECT_GT((*traj)->pva(0.3).p.z(), 1.4);
  params.height_m = 0.3;  // then the path dips under the ground
  auto bad = make_spline_trajectory(samples, params);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("height_m"), std::string::npos);
}

TEST(SimTrajectory, ParserRejectsBadLinesWithTheLineNumber) {
  auto r = parse_pose_samples("# c\n0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0\n");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("line 3"), std::string::npos);
  r = parse_pose_samples("0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("does not increase"), std::string::npos);
  // Extra columns (UZH-FPV covariance terms) are ignored.
  r = parse_pose_samples("0 1 2 3 0 0 0 1 9 9 9\n0.5 1 2 3 0 0 0 1 9 9 9\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->size(), 2U);
  EXPECT_EQ(r->at(1).p_world, Vec3(1, 2, 3));
}

}  // namespace
}  // namespace vn::sim
