// Engine pose → VioOutput → the MAVLink messages the autopilot parses, with exact numbers for
// known poses: world axes (engine heading / ENU), child frame (IMU / camera with T_cam_imu and
// the lever arm), quaternion, velocity (world and body), pose and velocity covariance.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "mavlink/encoders.hpp"
#include "shim/vio_estimator.hpp"

namespace vn::shim {
namespace {

constexpr double kEps = 1e-9;
constexpr float kEpsF = 1e-6f;
const double kS = std::sqrt(0.5);  // cos 45° = sin 45°

Pose base_pose() {
  Pose p;
  p.ts_us = 1'000'000;
  p.state = "converged";
  p.feature_count = 80;
  return p;
}

void set_diag_cov(Pose& p, std::array<double, 6> d) {
  p.covariance.fill(0.0);
  // Diagonal of the row-major upper triangle sits at 0, 6, 11, 15, 18, 20.
  const std::array<std::size_t, 6> at{0, 6, 11, 15, 18, 20};
  for (std::size_t i = 0; i < 6; ++i) p.covariance[at[i]] = d[i];
}

EstimatorOutput record(const VioOutput& v) {
  EstimatorOutput out;
  out.t_ns = 1 * kNsPerSec;
  out.output_mode = OutputMode::kVio;
  out.state = EstimatorState::kConverged;
  out.vio = v;
  return out;
}

TEST(VioFrames, ImuPoseInHeadingWorldReachesOdometryAsFrd) {
  // Body yawed +90° (nose toward world +y, left of the reference heading), moving along world +x
  // (to its right) at 0.5 m/s, at (1, 2, 3) with z up.
  Pose p = base_pose();
  p.position = {1.0, 2.0, 3.0};
  p.orientation_quat = {kS, 0.0, 0.0, kS};
  p.velocity = {0.5, 0.0, 0.0};
  set_diag_cov(p, {0.01, 0.02, 0.03, 0.004, 0.005, 0.006});
  p.velocity_covariance = std::array<double, 6>{0.1, 0.0, 0.0, 0.2, 0.0, 0.3};
  const VioOutput v = to_vio_output(p, 3);
  // Passed through: same world, the IMU is the body.
  EXPECT_EQ(v.orientation.coeffs(), Quat(kS, 0.0, 0.0, kS).coeffs());  // kept bit for bit
  EXPECT_NEAR(v.position_m.y(), 2.0, kEps);
  EXPECT_NEAR(v.velocity_covariance(1, 1), 0.2, kEps);
  EXPECT_EQ(v.reset_counter, 3);
  EXPECT_EQ(v.feature_count, 80);

  const auto m = mavlink::odometry(record(v), v, mavlink::TimeMap{});
  EXPECT_EQ(m.time_usec, 1'000'000u);  // the pose's time
  EXPECT_EQ(m.frame_id, mavlink::MAV_FRAME_LOCAL_FRD);
  EXPECT_EQ(m.child_frame_id, mavlink::MAV_FRAME_BODY_FRD);
  EXPECT_NEAR(m.x_m, 1.0f, kEpsF);
  EXPECT_NEAR(m.y_m, -2.0f, kEpsF);  // left → −right
  EXPECT_NEAR(m.z_m, -3.0f, kEpsF);  // up → −down
  // Yaw +90° about z-up is −90° about z-down.
  EXPECT_NEAR(m.q[0], static_cast<float>(kS), kEpsF);
  EXPECT_NEAR(m.q[1], 0.0f, kEpsF);
  EXPECT_NEAR(m.q[2], 0.0f, kEpsF);
  EXPECT_NEAR(m.q[3], static_cast<float>(-kS), kEpsF);
  // Moving to the vehicle's right: +y in BODY_FRD.
  EXPECT_NEAR(m.vx_m_s, 0.0f, kEpsF);
  EXPECT_NEAR(m.vy_m_s, 0.5f, kEpsF);
  EXPECT_NEAR(m.vz_m_s, 0.0f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[0], 0.01f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[6], 0.02f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[11], 0.03f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[20], 0.006f, kEpsF);
  // Velocity covariance in BODY_FRD: a 90° yaw swaps the horizontal variances.
  EXPECT_NEAR(m.velocity_covariance[0], 0.2f, kEpsF);
  EXPECT_NEAR(m.velocity_covariance[6], 0.1f, kEpsF);
  EXPECT_NEAR(m.velocity_covariance[11], 0.3f, kEpsF);
  EXPECT_EQ(m.reset_counter, 3);
}

TEST(VioFrames, EnuWorldReachesTheAutopilotAsNed) {
  // 1 m east, body nose east (identity in ENU), flying north at 2 m/s.
  Pose p = base_pose();
  p.position = {1.0, 0.0, 0.0};
  p.orientation_quat = {1.0, 0.0, 0.0, 0.0};
  p.velocity = {0.0, 2.0, 0.0};
  set_diag_cov(p, {0.01, 0.04, 0.09, 0.001, 0.002, 0.003});
  VioFrameOptions f;
  f.world = EngineWorld::kEnu;
  const VioOutput v = to_vio_output(p, 0, f);
  const auto m = mavlink::odometry(record(v), v, mavlink::TimeMap{});
  EXPECT_NEAR(m.x_m, 0.0f, kEpsF);  // ENU +x east → NED +y
  EXPECT_NEAR(m.y_m, 1.0f, kEpsF);
  EXPECT_NEAR(m.z_m, 0.0f, kEpsF);
  // Nose east: NED yaw +90°.
  EXPECT_NEAR(m.q[0], static_cast<float>(kS), kEpsF);
  EXPECT_NEAR(m.q[3], static_cast<float>(kS), kEpsF);
  // North while facing east: to the vehicle's left, −y in BODY_FRD.
  EXPECT_NEAR(m.vx_m_s, 0.0f, kEpsF);
  EXPECT_NEAR(m.vy_m_s, -2.0f, kEpsF);
  // Variances follow their axes: NED north = ENU y, east = ENU x; roll/pitch errors swap too.
  EXPECT_NEAR(m.pose_covariance[0], 0.04f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[6], 0.01f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[11], 0.09f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[15], 0.002f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[18], 0.001f, kEpsF);
  EXPECT_NEAR(m.pose_covariance[20], 0.003f, kEpsF);
  // No velocity covariance from the engine: unknown (NaN first element), not invented.
  EXPECT_TRUE(std::isnan(m.velocity_covariance[0]));

  // ArduPilot's legacy pair: VPE position/attitude in NED, VSE velocity in NED.
  const auto vpe = mavlink::vision_position_estimate(record(v), v, mavlink::TimeMap{});
  EXPECT_NEAR(vpe.x_m, 0.0f, kEpsF);
  EXPECT_NEAR(vpe.y_m, 1.0f, kEpsF);
  EXPECT_NEAR(vpe.yaw_rad, static_cast<float>(std::numbers::pi / 2), kEpsF);
  EXPECT_NEAR(vpe.roll_rad, 0.0f, kEpsF);
  EXPECT_NEAR(vpe.covariance[0], 0.04f, kEpsF);
  const auto vse = mavlink::vision_speed_estimate(record(v), v, mavlink::TimeMap{});
  EXPECT_NEAR(vse.x_m_s, 2.0f, kEpsF);  // north
  EXPECT_NEAR(vse.y_m_s, 0.0f, kEpsF);
  EXPECT_NEAR(vse.z_m_s, 0.0f, kEpsF);
  EXPECT_EQ(vse.usec, 1'000'000u);
}

TEST(VioFrames, CameraPoseBecomesTheBodyThroughTcamImuAndLeverArm) {
  // Downward camera 10 cm ahead of and 5 cm below the IMU.
  Iso3 T_body_cam = Iso3::Identity();
  T_body_cam.linear() = R_body_cam_downward();
  T_body_cam.translation() = Vec3(0.1, 0.0, -0.05);
  // Truth: body at (2, 3, 1.5), yawed +90°, flying world +x at 0.3 m/s, yawing at 1 rad/s.
  const Quat q_world_body(Eigen::AngleAxisd(std::numbers::pi / 2, Vec3::UnitZ()));
  const Vec3 p_body(2.0, 3.0, 1.5);
  const Vec3 omega_body(0.0, 0.0, 1.0);
  // What an engine reporting the camera sees: p_cam = (2, 3.1, 1.45), v_cam = (0.2, 0, 0).
  const Quat q_world_cam = q_world_body * Quat(T_body_cam.linear());
  Pose p = base_pose();
  p.position = {2.0, 3.1, 1.45};
  p.orientation_quat = {q_world_cam.w(), q_world_cam.x(), q_world_cam.y(), q_world_cam.z()};
  p.velocity = {0.2, 0.0, 0.0};
  set_diag_cov(p, {0.0, 0.0, 0.0, 0.0, 0.0, 0.01});  // only yaw is uncertain
  VioFrameOptions f;
  f.body = EngineBody::kCamera;
  const VioOutput v = to_vio_output(p, 0, f, T_body_cam, omega_body);
  EXPECT_NEAR(v.position_m.x(), p_body.x(), kEps);
  EXPECT_NEAR(v.position_m.y(), p_body.y(), kEps);
  EXPECT_NEAR(v.position_m.z(), p_body.z(), kEps);
  EXPECT_NEAR(v.orientation.angularDistance(q_world_body), 0.0, 1e-9);
  EXPECT_NEAR(v.velocity_m_s.x(), 0.3, kEps);  // ω × r taken out
  EXPECT_NEAR(v.velocity_m_s.y(), 0.0, kEps);
  // Yaw uncertainty swings the body about the camera: r = (0, 0.1, −0.05) world, [r]× e_z = x.
  EXPECT_NEAR(v.pose_covariance(0, 0), 0.1 * 0.1 * 0.01, 1e-12);
  EXPECT_NEAR(v.pose_covariance(0, 5), 0.1 * 0.01, 1e-12);
  EXPECT_NEAR(v.pose_covariance(1, 1), 0.0, 1e-12);
  EXPECT_NEAR(v.pose_covariance(5, 5), 0.01, 1e-12);
}

TEST(VioFrames, EncoderSendsOdometryToPx4AndTheLegacyPairToArduPilotStampedWithThePose) {
  Pose p = base_pose();
  p.position = {1.0, 2.0, 3.0};
  const VioOutput v = to_vio_output(p, 0);
  EstimatorOutput out = record(v);
  mavlink::TimeMap tm;
  tm.valid = true;
  tm.offset_ns = 7 * kNsPerSec;
  const int64_t now = out.t_ns + 40 * kNsPerMs;  // 40 ms of pipeline latency
  mavlink::EncoderOptions px4;
  px4.firmware = Firmware::kPx4;
  mavlink::DialectEncoder ep(px4);
  auto e = ep.encode(out, nullptr, now, tm);
  ASSERT_EQ(e.messages.size(), 1u);
  const auto* odo = std::get_if<mavlink::Odometry>(&e.messages[0]);
  ASSERT_NE(odo, nullptr);
  // The pose's time on our clock (PX4 and ArduPilot map it with their own TIMESYNC / jitter
  // correction), not the send time 40 ms later, and without our offset applied first.
  EXPECT_EQ(odo->time_usec, 1'000'000u);
  mavlink::EncoderOptions ap;
  ap.ardupilot_vio = mavlink::ArduPilotVioMessages::kVisionPositionAndSpeed;
  mavlink::DialectEncoder ea(ap);
  auto e2 = ea.encode(out, nullptr, now, tm);
  ASSERT_EQ(e2.messages.size(), 2u);
  EXPECT_TRUE(std::holds_alternative<mavlink::VisionPositionEstimate>(e2.messages[0]));
  EXPECT_TRUE(std::holds_alternative<mavlink::VisionSpeedEstimate>(e2.messages[1]));
  // Older than the encoder's limit: refused, never sent late.
  out.t_ns -= 200 * kNsPerMs;
  EXPECT_EQ(ea.encode(out, nullptr, now, tm).refusal, mavlink::Refusal::kStaleSample);
}

}  // namespace
}  // namespace vn::shim
