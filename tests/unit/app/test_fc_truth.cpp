// FcPoseTracker: the autopilot's true state (ArduPilot SIM_STATE, PX4 HIL_STATE_QUATERNION) in
// the simulator's world (x north, y west, z up; body FLU), and the EKF fallback's place.
#include <gtest/gtest.h>

#include <cmath>

#include "app/fc_truth.hpp"

namespace vn::app {
namespace {

constexpr double kLat0 = 47.0;
constexpr double kLon0 = 8.0;
constexpr double kHomeAltM = 400.0;
constexpr double kEarthRadiusM = 6'378'137.0;

// North 10 m, east 5 m, 3 m above home, heading east (yaw +90° NED), flying north at 1 m/s.
struct Pose {
  double lat_deg = kLat0 + 10.0 / kEarthRadiusM * 180.0 / M_PI;
  double lon_deg = kLon0 + 5.0 / (kEarthRadiusM * std::cos(kLat0 * M_PI / 180.0)) * 180.0 / M_PI;
  double alt_m = kHomeAltM + 3.0;
  Quat q_ned_frd{Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ())};
};

void feed_home(FcPoseTracker& t) {
  mavlink::GlobalPositionInt g;
  g.alt_mm = static_cast<int32_t>(kHomeAltM * 1000.0);
  g.relative_alt_mm = 0;
  t.on_global_position(g, 0);
}

mavlink::SimState sim_state(const Pose& p, bool origin) {
  mavlink::SimState m;
  m.lat_int_degE7 = static_cast<int32_t>(std::lround((origin ? kLat0 : p.lat_deg) * 1e7));
  m.lon_int_degE7 = static_cast<int32_t>(std::lround((origin ? kLon0 : p.lon_deg) * 1e7));
  m.alt_m = static_cast<float>(p.alt_m);
  m.q1 = static_cast<float>(p.q_ned_frd.w());
  m.q2 = static_cast<float>(p.q_ned_frd.x());
  m.q3 = static_cast<float>(p.q_ned_frd.y());
  m.q4 = static_cast<float>(p.q_ned_frd.z());
  m.vn_m_s = 1.0f;
  m.zgyro_rad_s = 0.1f;  // yawing right (FRD +z)
  return m;
}

mavlink::HilStateQuaternion hil_state(const Pose& p, bool origin) {
  mavlink::HilStateQuaternion m;
  m.lat_degE7 = static_cast<int32_t>(std::lround((origin ? kLat0 : p.lat_deg) * 1e7));
  m.lon_degE7 = static_cast<int32_t>(std::lround((origin ? kLon0 : p.lon_deg) * 1e7));
  m.alt_mm = static_cast<int32_t>(std::lround(p.alt_m * 1000.0));
  m.attitude_quaternion = {static_cast<float>(p.q_ned_frd.w()), static_cast<float>(p.q_ned_frd.x()),
                           static_cast<float>(p.q_ned_frd.y()),
                           static_cast<float>(p.q_ned_frd.z())};
  m.vx_cm_s = 100;
  m.yawspeed_rad_s = 0.1f;
  return m;
}

void expect_pose(const FcPoseTracker& t, int64_t now_ns) {
  const auto g = t.truth_at(now_ns);
  ASSERT_TRUE(g.has_value());
  // World: x north, y west (flip of east), z up.
  EXPECT_NEAR(g->T_world_body.translation().x(), 10.0, 0.02);
  EXPECT_NEAR(g->T_world_body.translation().y(), -5.0, 0.02);
  EXPECT_NEAR(g->T_world_body.translation().z(), 3.0, 0.01);
  // Nose east = body FLU x along world −y (east); level, so body up stays world up.
  const Mat3 R = g->T_world_body.linear();
  EXPECT_NEAR((R * Vec3::UnitX() - Vec3(0, -1, 0)).norm(), 0.0, 1e-5);
  EXPECT_NEAR((R * Vec3::UnitZ() - Vec3(0, 0, 1)).norm(), 0.0, 1e-5);
  EXPECT_NEAR((g->v_world_m_s - Vec3(1, 0, 0)).norm(), 0.0, 1e-5);
  // FRD yaw right (+z down) is FLU −z.
  EXPECT_NEAR(g->omega_body_rad_s.z(), -0.1, 1e-6);
}

TEST(FcPoseTracker, ArduPilotSimStateBecomesTheSimulatorsWorldPose) {
  FcPoseTracker t;
  feed_home(t);
  EXPECT_FALSE(t.has_true_state());
  const Pose p;
  t.on_sim_state(sim_state(p, true), 1'000);  // the first sample sets the origin
  t.on_sim_state(sim_state(p, false), 2'000);
  EXPECT_TRUE(t.has_true_state());
  expect_pose(t, 2'000);
}

TEST(FcPoseTracker, Px4HilStateQuaternionBecomesTheSamePose) {
  FcPoseTracker t;
  feed_home(t);
  const Pose p;
  t.on_hil_state_quaternion(hil_state(p, true), 1'000);
  t.on_hil_state_quaternion(hil_state(p, false), 2'000);
  EXPECT_TRUE(t.has_true_state());
  expect_pose(t, 2'000);
}

TEST(FcPoseTracker, TheEkfEstimateIsOnlyTheFallback) {
  FcPoseTracker t;
  feed_home(t);
  // Before any true state the EKF's LOCAL_POSITION_NED + ATTITUDE is used.
  mavlink::LocalPositionNed lp;
  lp.x_m = 1.0f;
  lp.y_m = 2.0f;
  lp.z_m = -4.0f;
  t.on_local_position(lp, 1'000);
  t.on_attitude(mavlink::Attitude{}, 1'000);
  auto g = t.truth_at(1'000);
  ASSERT_TRUE(g.has_value());
  EXPECT_NEAR(g->T_world_body.translation().y(), -2.0, 1e-6);
  EXPECT_NEAR(g->T_world_body.translation().z(), 4.0, 1e-6);
  // Once the true state streams, the estimate no longer moves the pose.
  const Pose p;
  t.on_hil_state_quaternion(hil_state(p, true), 2'000);
  t.on_hil_state_quaternion(hil_state(p, false), 3'000);
  lp.x_m = 50.0f;
  t.on_local_position(lp, 3'500);
  expect_pose(t, 3'000);
}

TEST(FcPoseTracker, AQuietAutopilotGivesNoPoseRatherThanAGuess) {
  FcPoseTracker t;
  feed_home(t);
  const Pose p;
  t.on_sim_state(sim_state(p, false), 0);
  EXPECT_TRUE(t.truth_at(100 * kNsPerMs).has_value());
  EXPECT_FALSE(t.truth_at(2 * kNsPerSec).has_value());
  // An all-zero quaternion is no attitude: ignored.
  FcPoseTracker u;
  feed_home(u);
  u.on_hil_state_quaternion(mavlink::HilStateQuaternion{}, 0);
  EXPECT_FALSE(u.has_true_state());
}

}  // namespace
}  // namespace vn::app
