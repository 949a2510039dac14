#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <set>
#include <variant>

#include "mavlink/crc.hpp"
#include "mavlink/encoders.hpp"
#include "mavlink/frames.hpp"
#include "mavlink/msp/msp.hpp"

namespace vn::mavlink {
namespace {

constexpr int64_t kT = 10 * kNsPerSec;  // sample time of the records below

EstimatorOutput flow_record(double ix, double iy, double gx, double gy) {
  EstimatorOutput out;
  out.t_ns = kT;
  out.output_mode = OutputMode::kOpticalFlow;
  out.state = EstimatorState::kConverged;
  FlowOutput f;
  f.integration_time_us = 33'333;
  f.integrated_x = ix;
  f.integrated_y = iy;
  f.integrated_xgyro = gx;
  f.integrated_ygyro = gy;
  f.integrated_zgyro = 0.001;
  f.flow_rate_x = ix / 0.033333;
  f.flow_rate_y = iy / 0.033333;
  f.flow_quality = 180;
  f.flow_distance_m = 2.5;
  f.flow_scale_source = ScaleSourceKind::kRangefinder;
  f.flow_dx_px = 3.14;
  f.flow_dy_px = -2.06;
  out.flow = f;
  return out;
}

RangeReading range_at(int64_t t_ns) {
  RangeReading r;
  r.t_sample_ns = t_ns;
  r.range_m = 2.5;
  r.valid = true;
  r.signal_quality = 90;
  r.min_range_m = 0.2;
  r.max_range_m = 8.0;
  return r;
}

// Independent bitwise CRC-8/DVB-S2 over flag..payload (bytes 3 .. n-2) of an MSP v2 frame.
uint8_t crc8_dvb_s2_for_test(const std::vector<uint8_t>& f) {
  uint8_t crc = 0;
  for (size_t i = 3; i + 1 < f.size(); ++i) {
    crc ^= f[i];
    for (int b = 0; b < 8; ++b)
      crc = static_cast<uint8_t>((crc & 0x80) ? (crc << 1) ^ 0xD5 : crc << 1);
  }
  return crc;
}

template <class M>
const M& nth(const Encoded& e, size_t i) {
  EXPECT_LT(i, e.messages.size());
  const M* m = std::get_if<M>(&e.messages.at(i));
  EXPECT_NE(m, nullptr) << "message " << i << " is not " << M::kName;
  return *m;
}

TEST(Refusal, EveryReasonHasItsOwnName) {
  std::set<std::string_view> names;
  for (size_t i = 0; i < static_cast<size_t>(Refusal::kCount); ++i) {
    names.insert(to_string(static_cast<Refusal>(i)));
  }
  EXPECT_EQ(names.size(), static_cast<size_t>(Refusal::kCount));
  EXPECT_EQ(names.count("?"), 0u);
  EXPECT_EQ(to_string(Refusal::kUnsupported), "unsupported");
}

TEST(Firmware, ParsesConfigNames) {
  EXPECT_EQ(*parse_firmware("px4"), Firmware::kPx4);
  EXPECT_EQ(*parse_firmware("ardupilot"), Firmware::kArduPilot);
  EXPECT_EQ(*parse_firmware("inav"), Firmware::kInav);
  auto bad = parse_firmware("betaflight");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("betaflight"), std::string::npos);
}

TEST(Px4Encoder, OpticalFlowRadCarriesIntegratedFlowOverTheExactWindow) {
  DialectEncoder enc({.firmware = Firmware::kPx4, .flow_sensor_id = 3});
  const auto range = range_at(kT - 10 * kNsPerMs);
  TimeMap tm{.offset_ns = 5 * kNsPerSec, .valid = true};
  auto e = enc.encode(flow_record(0.02, -0.01, 0.005, 0.004), &range, kT + 1 * kNsPerMs, tm);
  ASSERT_EQ(e.refusal, Refusal::kNone);
  ASSERT_EQ(e.messages.size(), 1u);  // PX4 consumes only OPTICAL_FLOW_RAD
  const auto& m = nth<OpticalFlowRad>(e, 0);
  // Our clock, not FC time: PX4 applies its own TIMESYNC offset to time_usec (sync_stamp).
  EXPECT_EQ(m.time_usec, static_cast<uint64_t>(kT / 1000));
  EXPECT_EQ(m.sensor_id, 3);
  EXPECT_EQ(m.integration_time_us, 33'333u);
  EXPECT_FLOAT_EQ(m.integrated_x_rad, 0.02f);
  EXPECT_FLOAT_EQ(m.integrated_y_rad, -0.01f);
  EXPECT_FLOAT_EQ(m.integrated_xgyro_rad, 0.005f);
  EXPECT_FLOAT_EQ(m.integrated_ygyro_rad, 0.004f);
  EXPECT_FLOAT_EQ(m.integrated_zgyro_rad, 0.001f);
  EXPECT_EQ(m.quality, 180);
  EXPECT_FLOAT_EQ(m.distance_m, 2.5f);
  EXPECT_EQ(m.time_delta_distance_us, 10'000u);
}

TEST(Px4Encoder, GyroNanAndUnknownDistanceWhenAsked) {
  DialectEncoder enc({.firmware = Firmware::kPx4, .px4_send_gyro = false});
  auto rec = flow_record(0.02, 0.01, 0.0, 0.0);
  rec.flow->flow_scale_source = ScaleSourceKind::kBaro;  // a height above take-off, not ground
  auto e = enc.encode(rec, nullptr, kT, {});
  ASSERT_EQ(e.refusal, Refusal::kNone);
  const auto& m = nth<OpticalFlowRad>(e, 0);
  EXPECT_TRUE(std::isnan(m.integrated_xgyro_rad));
  EXPECT_TRUE(std::isnan(m.integrated_ygyro_rad));
  EXPECT_TRUE(std::isnan(m.integrated_zgyro_rad));
  EXPECT_LT(m.distance_m, 0.0f);
  EXPECT_EQ(m.time_usec, static_cast<uint64_t>(kT / 1000));  // our clock
  EXPECT_EQ(m.temperature_cdegC, 0);                         // no IMU temperature: 0 = not provided
}

TEST(Px4Encoder, SignsFollowPx4CheckTable) {
  // integrated_x ≈ ∫ωx dt − vy·dt/h, integrated_y ≈ ∫ωy dt + vx·dt/h (DESIGN §6).
  const double dt = 0.033333, h = 2.0;
  DialectEncoder enc({.firmware = Firmware::kPx4});
  auto send = [&](double vx, double vy, double wx, double wy, int64_t t) {
    auto rec = flow_record(wx * dt - vy * dt / h, wy * dt + vx * dt / h, wx * dt, wy * dt);
    rec.t_ns = t;
    auto e = enc.encode(rec, nullptr, t, {});
    EXPECT_EQ(e.refusal, Refusal::kNone);
    return nth<OpticalFlowRad>(e, 0);
  };
  EXPECT_GT(send(1, 0, 0, 0, kT).integrated_y_rad, 0);       // forward → +Y
  EXPECT_LT(send(-1, 0, 0, 0, kT + 1).integrated_y_rad, 0);  // backward → −Y
  EXPECT_LT(send(0, 1, 0, 0, kT + 2).integrated_x_rad, 0);   // right → −X
  EXPECT_GT(send(0, -1, 0, 0, kT + 3).integrated_x_rad, 0);  // left → +X
  const auto rot = send(0, 0, 0.5, -0.3, kT + 4);            // pure rotation
  EXPECT_FLOAT_EQ(rot.integrated_x_rad, rot.integrated_xgyro_rad);
  EXPECT_FLOAT_EQ(rot.integrated_y_rad, rot.integrated_ygyro_rad);
}

TEST(Encoder, RefusesStaleFutureAndInconsistentSamplesWithCountedReasons) {
  DialectEncoder enc({.firmware = Firmware::kPx4});
  auto rec = flow_record(0.01, 0.01, 0, 0);
  // Older than its 33 ms window.
  EXPECT_EQ(enc.encode(rec, nullptr, kT + 34 * kNsPerMs, {}).refusal, Refusal::kStaleSample);
  EXPECT_EQ(enc.encode(rec, nullptr, kT - 10 * kNsPerMs, {}).refusal, Refusal::kFutureSample);
  auto broken = rec;
  broken.vio = VioOutput{};
  EXPECT_EQ(enc.encode(broken, nullptr, kT, {}).refusal, Refusal::kInconsistent);
  EstimatorOutput none;
  none.t_ns = kT;
  EXPECT_EQ(enc.encode(none, nullptr, kT, {}).refusal, Refusal::kNoOutput);
  auto zero_window = rec;
  zero_window.flow->integration_time_us = 0;
  EXPECT_EQ(enc.encode(zero_window, nullptr, kT, {}).refusal, Refusal::kStaleSample);
  EXPECT_EQ(enc.stats().refused_for(Refusal::kStaleSample), 2u);
  EXPECT_EQ(enc.stats().refused_for(Refusal::kFutureSample), 1u);
  EXPECT_EQ(enc.stats().flow_sent, 0u);
  EXPECT_EQ(enc.encode(rec, nullptr, kT + 33 * kNsPerMs, {}).refusal, Refusal::kNone);
  EXPECT_EQ(enc.stats().flow_sent, 1u);
}

TEST(ArduPilotEncoder, OpticalFlowRatesPlusDistanceSensorDown) {
  DialectEncoder enc({.firmware = Firmware::kArduPilot, .flow_sensor_id = 1});
  const auto range = range_at(kT - 20 * kNsPerMs);
  TimeMap tm{.offset_ns = -2 * kNsPerSec, .valid = true};
  auto e = enc.encode(flow_record(0.02, -0.01, 0, 0), &range, kT, tm);
  ASSERT_EQ(e.refusal, Refusal::kNone);
  ASSERT_EQ(e.messages.size(), 2u);
  const auto& of = nth<OpticalFlow>(e, 0);
  EXPECT_FLOAT_EQ(of.flow_rate_x_rad_s, static_cast<float>(0.02 / 0.033333));
  EXPECT_FLOAT_EQ(of.flow_rate_y_rad_s, static_cast<float>(-0.01 / 0.033333));
  EXPECT_EQ(of.flow_x_dpix, 31);   // 3.14 px → 31 dpix
  EXPECT_EQ(of.flow_y_dpix, -21);  // -2.06 px → -21 dpix (rounded)
  EXPECT_EQ(of.quality, 180);
  EXPECT_EQ(of.sensor_id, 1);
  EXPECT_FLOAT_EQ(of.ground_distance_m, 2.5f);
  // Our clock: ArduPilot's jitter correction learns the offset; a pre-applied one would only add
  // steps whenever our TIMESYNC estimate moves.
  EXPECT_EQ(of.time_usec, static_cast<uint64_t>(kT / 1000));
  const auto& ds = nth<DistanceSensor>(e, 1);
  EXPECT_EQ(ds.orientation, 25);  // MAV_SENSOR_ROTATION_PITCH_270, down
  EXPECT_EQ(ds.current_distance_cm, 250);
  EXPECT_EQ(ds.min_distance_cm, 20);
  EXPECT_EQ(ds.max_distance_cm, 800);
  EXPECT_EQ(ds.signal_quality_pct, 90);
  EXPECT_EQ(ds.covariance_cm_2, 255);
  EXPECT_EQ(ds.time_boot_ms, static_cast<uint32_t>((kT - 20 * kNsPerMs) / kNsPerMs));

  // ~20 Hz: a sample 33 ms later is rate-limited, 50 ms later passes; the same range is not resent.
  auto next = flow_record(0.01, 0.01, 0, 0);
  next.t_ns = kT + 33 * kNsPerMs;
  EXPECT_EQ(enc.encode(next, &range, next.t_ns, tm).refusal, Refusal::kRateLimited);
  next.t_ns = kT + 50 * kNsPerMs;
  auto e2 = enc.encode(next, &range, next.t_ns, tm);
  ASSERT_EQ(e2.refusal, Refusal::kNone);
  EXPECT_EQ(e2.messages.size(), 1u);
  EXPECT_EQ(enc.stats().range_sent, 1u);
}

TEST(Px4Encoder, RateLimitSumsWindowsInsteadOfDroppingMotion) {
  DialectEncoder enc({.firmware = Firmware::kPx4, .flow_min_interval_ns = 60 * kNsPerMs});
  auto at = [](int64_t t, double ix, double gx, int q) {
    auto r = flow_record(ix, -ix, gx, 0.0);
    r.t_ns = t;
    r.flow->flow_quality = q;
    return r;
  };
  const int64_t w = 33'333 * kNsPerUs;
  auto e0 = enc.encode(at(kT, 0.01, 0.001, 200), nullptr, kT, {});
  ASSERT_EQ(e0.refusal, Refusal::kNone);
  EXPECT_EQ(enc.encode(at(kT + w, 0.02, 0.002, 150), nullptr, kT + w, {}).refusal,
            Refusal::kAccumulated);
  auto e2 = enc.encode(at(kT + 2 * w, 0.03, 0.003, 180), nullptr, kT + 2 * w, {});
  ASSERT_EQ(e2.refusal, Refusal::kNone);
  const auto& m = nth<OpticalFlowRad>(e2, 0);
  EXPECT_EQ(m.integration_time_us, 66'666u);  // both windows
  EXPECT_FLOAT_EQ(m.integrated_x_rad, 0.05f);
  EXPECT_FLOAT_EQ(m.integrated_y_rad, -0.05f);
  EXPECT_FLOAT_EQ(m.integrated_xgyro_rad, 0.005f);
  EXPECT_EQ(m.quality, 150);  // the worst of the summed windows
  EXPECT_EQ(m.time_usec, static_cast<uint64_t>((kT + 2 * w) / 1000));
  // A frame lost between held and new windows: the held sum is discarded, not bridged.
  EXPECT_EQ(enc.encode(at(kT + 3 * w, 0.04, 0, 200), nullptr, kT + 3 * w, {}).refusal,
            Refusal::kAccumulated);
  auto e5 = enc.encode(at(kT + 5 * w, 0.07, 0, 200), nullptr, kT + 5 * w, {});
  ASSERT_EQ(e5.refusal, Refusal::kNone);
  EXPECT_EQ(nth<OpticalFlowRad>(e5, 0).integration_time_us, 33'333u);
  EXPECT_FLOAT_EQ(nth<OpticalFlowRad>(e5, 0).integrated_x_rad, 0.07f);
}

TEST(ArduPilotEncoder, StaleOrInvalidRangefinderNeverScalesASentSample) {
  DialectEncoder enc({.firmware = Firmware::kArduPilot});
  const auto old_range = range_at(kT - 300 * kNsPerMs);
  EXPECT_EQ(enc.encode(flow_record(0.01, 0, 0, 0), &old_range, kT, {}).refusal,
            Refusal::kStaleRange);
  auto invalid = range_at(kT);
  invalid.valid = false;
  EXPECT_EQ(enc.encode(flow_record(0.01, 0, 0, 0), &invalid, kT, {}).refusal, Refusal::kStaleRange);
  EXPECT_EQ(enc.stats().refused_for(Refusal::kStaleRange), 2u);
  // Flow scaled by another source still goes out, without a DISTANCE_SENSOR.
  auto baro = flow_record(0.01, 0, 0, 0);
  baro.flow->flow_scale_source = ScaleSourceKind::kBaro;
  auto e = enc.encode(baro, &old_range, kT, {});
  ASSERT_EQ(e.refusal, Refusal::kNone);
  ASSERT_EQ(e.messages.size(), 1u);
  EXPECT_LT(nth<OpticalFlow>(e, 0).ground_distance_m, 0.0f);
}

TEST(ArduPilotEncoder, FailedEstimatorSendsQualityZero) {
  DialectEncoder enc({.firmware = Firmware::kArduPilot});
  auto rec = flow_record(0.01, 0, 0, 0);
  rec.state = EstimatorState::kFailed;
  auto e = enc.encode(rec, nullptr, kT, {});
  EXPECT_EQ(nth<OpticalFlow>(e, 0).quality, 0);
}

EstimatorOutput vio_record(const Vec3& p, const Quat& q, const Vec3& v) {
  EstimatorOutput out;
  out.t_ns = kT;
  out.output_mode = OutputMode::kVio;
  out.state = EstimatorState::kConverged;
  VioOutput vio;
  vio.position_m = p;
  vio.orientation = q;
  vio.velocity_m_s = v;
  vio.pose_covariance = Mat6::Identity() * 0.01;
  vio.pose_covariance(0, 1) = vio.pose_covariance(1, 0) = 0.004;
  vio.pose_covariance(0, 2) = vio.pose_covariance(2, 0) = 0.002;
  vio.pose_covariance(3, 3) = vio.pose_covariance(4, 4) = vio.pose_covariance(5, 5) = 0.0004;
  vio.velocity_covariance = Mat3::Identity() * 0.05;
  vio.reset_counter = 258;  // wraps to 2 on the wire
  out.vio = vio;
  return out;
}

Quat about(const Vec3& axis, double angle) {
  return Quat(Eigen::AngleAxisd(angle, axis.normalized()));
}

TEST(Frames, KnownRotationsMapToFrdAngles) {
  const double a = 0.3;
  // FLU +roll (left wing up) is FRD +roll (right wing down).
  EXPECT_NEAR(
      euler_zyx(
          to_frd({}, about(Vec3::UnitX(), a), {}, Mat6::Identity(), Mat3::Identity()).q_frd_body)
          .x(),
      a, 1e-12);
  // FLU +rotation about y (left) pitches the nose down: FRD pitch is negative.
  EXPECT_NEAR(
      euler_zyx(
          to_frd({}, about(Vec3::UnitY(), a), {}, Mat6::Identity(), Mat3::Identity()).q_frd_body)
          .y(),
      -a, 1e-12);
  // z-up +yaw (turn left) is FRD −yaw.
  EXPECT_NEAR(
      euler_zyx(
          to_frd({}, about(Vec3::UnitZ(), a), {}, Mat6::Identity(), Mat3::Identity()).q_frd_body)
          .z(),
      -a, 1e-12);
}

TEST(ArduPilotEncoder, OdometryInLocalFrdAndBodyFrd) {
  DialectEncoder enc({.firmware = Firmware::kArduPilot});
  // Facing world +y (yawed 90° left), 3 m up, moving along world +x (to the body's right).
  auto rec = vio_record({1, 2, 3}, about(Vec3::UnitZ(), std::numbers::pi / 2), {1, 0, 0.5});
  auto e = enc.encode(rec, nullptr, kT + 5 * kNsPerMs, {});
  ASSERT_EQ(e.refusal, Refusal::kNone);
  ASSERT_EQ(e.messages.size(), 1u);
  const auto& m = nth<Odometry>(e, 0);
  EXPECT_EQ(m.frame_id, 20);        // MAV_FRAME_LOCAL_FRD
  EXPECT_EQ(m.child_frame_id, 12);  // MAV_FRAME_BODY_FRD
  EXPECT_FLOAT_EQ(m.x_m, 1.0f);
  EXPECT_FLOAT_EQ(m.y_m, -2.0f);
  EXPECT_FLOAT_EQ(m.z_m, -3.0f);  // z down: 3 m up is −3
  // Yaw −90° in FRD: q = (cos(−45°), 0, 0, sin(−45°)).
  EXPECT_NEAR(m.q[0], std::sqrt(0.5), 1e-6);
  EXPECT_NEAR(m.q[1], 0.0, 1e-6);
  EXPECT_NEAR(m.q[2], 0.0, 1e-6);
  EXPECT_NEAR(m.q[3], -std::sqrt(0.5), 1e-6);
  // Velocity in BODY_FRD: world +x is the body's right (+y FRD); world up 0.5 is −0.5 down.
  EXPECT_NEAR(m.vx_m_s, 0.0, 1e-6);
  EXPECT_NEAR(m.vy_m_s, 1.0, 1e-6);
  EXPECT_NEAR(m.vz_m_s, -0.5, 1e-6);
  EXPECT_TRUE(std::isnan(m.rollspeed_rad_s));
  // Covariance: diagonal at 0, 6, 11, 15, 18, 20; x–y and x–z cross terms flip sign (y, z flip).
  EXPECT_FLOAT_EQ(m.pose_covariance[0], 0.01f);
  EXPECT_FLOAT_EQ(m.pose_covariance[6], 0.01f);
  EXPECT_FLOAT_EQ(m.pose_covariance[11], 0.01f);
  EXPECT_FLOAT_EQ(m.pose_covariance[15], 0.0004f);
  EXPECT_FLOAT_EQ(m.pose_covariance[18], 0.0004f);
  EXPECT_FLOAT_EQ(m.pose_covariance[20], 0.0004f);
  EXPECT_FLOAT_EQ(m.pose_covariance[1], -0.004f);
  EXPECT_FLOAT_EQ(m.pose_covariance[2], -0.002f);
  EXPECT_FLOAT_EQ(m.velocity_covariance[0], 0.05f);
  EXPECT_EQ(m.reset_counter, 2);
  EXPECT_EQ(m.estimator_type, MAV_ESTIMATOR_TYPE_VIO);
}

TEST(ArduPilotEncoder, OlderFirmwareGetsVpeVseAndOriginOnce) {
  DialectEncoder enc({.firmware = Firmware::kArduPilot,
                      .target_system = 7,
                      .ardupilot_vio = ArduPilotVioMessages::kVisionPositionAndSpeed,
                      .origin = GeoOrigin{473977420, 85455940, 488000}});
  auto rec = vio_record({1, 2, 3}, about(Vec3::UnitY(), 0.2), {0, 1, 0});
  auto e = enc.encode(rec, nullptr, kT, {});
  ASSERT_EQ(e.messages.size(), 3u);
  const auto& origin = nth<SetGpsGlobalOrigin>(e, 0);
  EXPECT_EQ(origin.target_system, 7);
  EXPECT_EQ(origin.latitude_degE7, 473977420);
  EXPECT_EQ(origin.longitude_degE7, 85455940);
  EXPECT_EQ(origin.altitude_mm, 488000);
  const auto& vpe = nth<VisionPositionEstimate>(e, 1);
  EXPECT_FLOAT_EQ(vpe.x_m, 1.0f);
  EXPECT_FLOAT_EQ(vpe.y_m, -2.0f);
  EXPECT_FLOAT_EQ(vpe.z_m, -3.0f);
  EXPECT_NEAR(vpe.pitch_rad, -0.2, 1e-6);
  EXPECT_NEAR(vpe.roll_rad, 0.0, 1e-6);
  EXPECT_FLOAT_EQ(vpe.covariance[0], 0.01f);
  EXPECT_FLOAT_EQ(vpe.covariance[20], 0.0004f);
  EXPECT_EQ(vpe.reset_counter, 2);
  const auto& vse = nth<VisionSpeedEstimate>(e, 2);
  EXPECT_NEAR(vse.x_m_s, 0.0, 1e-6);
  EXPECT_NEAR(vse.y_m_s, -1.0, 1e-6);  // world +y (left) is −y in FRD
  EXPECT_NEAR(vse.z_m_s, 0.0, 1e-6);
  EXPECT_FLOAT_EQ(vse.covariance[0], 0.05f);
  EXPECT_FLOAT_EQ(vse.covariance[1], 0.0f);
  EXPECT_FLOAT_EQ(vse.covariance[8], 0.05f);
  rec.t_ns += 50 * kNsPerMs;
  auto e2 = enc.encode(rec, nullptr, rec.t_ns, {});
  EXPECT_EQ(e2.messages.size(), 2u);  // origin only once
}

TEST(Encoder, StaleVioIsNotSent) {
  DialectEncoder enc({.firmware = Firmware::kPx4});
  auto rec = vio_record({}, Quat::Identity(), {});
  EXPECT_EQ(enc.encode(rec, nullptr, kT + 101 * kNsPerMs, {}).refusal, Refusal::kStaleSample);
  auto e = enc.encode(rec, nullptr, kT + 99 * kNsPerMs, {});
  ASSERT_EQ(e.refusal, Refusal::kNone);
  EXPECT_NE(std::get_if<Odometry>(&e.messages.at(0)), nullptr);  // PX4 VIO: ODOMETRY
}

TEST(InavEncoder, MspV2FlowAndRangefinderFramesAndNoVio) {
  DialectEncoder enc({.firmware = Firmware::kInav});
  const double deg = std::numbers::pi / 180.0;
  auto rec = flow_record(2.0 * deg, -1.0 * deg, 0, 0);
  const auto range = range_at(kT - 5 * kNsPerMs);
  auto e = enc.encode(rec, &range, kT, {});
  ASSERT_EQ(e.refusal, Refusal::kNone);
  EXPECT_TRUE(e.messages.empty());
  ASSERT_EQ(e.raw.size(), 2u);
  const auto& f = e.raw[0];
  // $ X < flag cmd=0x1F02 LE size=9 LE | quality, motionX (2° × 10.5 = 21), motionY (−10.5 → −11)
  const std::vector<uint8_t> head = {'$', 'X', '<', 0, 0x02, 0x1F, 9, 0};
  ASSERT_EQ(f.size(), 8u + 9u + 1u);
  EXPECT_EQ(std::vector<uint8_t>(f.begin(), f.begin() + 8), head);
  EXPECT_EQ(f[8], 180);
  EXPECT_EQ(f[9] | (f[10] << 8) | (f[11] << 16) | (f[12] << 24), 21);
  EXPECT_EQ(static_cast<int32_t>(static_cast<uint32_t>(f[13] | (f[14] << 8) | (f[15] << 16)) |
                                 (static_cast<uint32_t>(f[16]) << 24)),
            -11);
  EXPECT_EQ(f.back(), crc8_dvb_s2_for_test(f));
  msp::Parser parser;
  std::vector<msp::Frame> frames;
  for (const auto& raw : e.raw)
    parser.feed(raw, [&](const msp::Frame& fr) { frames.push_back(fr); });
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[1].cmd, msp::kSensorRangefinder);
  ASSERT_EQ(frames[1].payload.size(), 5u);
  EXPECT_EQ(frames[1].payload[0], 229);  // 90 % → 229/255
  const auto& p = frames[1].payload;
  EXPECT_EQ(p[1] | (p[2] << 8) | (p[3] << 16) | (p[4] << 24), 2500);  // mm
  EXPECT_EQ(parser.stats().crc_errors, 0u);

  auto vio = vio_record({}, Quat::Identity(), {});
  EXPECT_EQ(enc.encode(vio, nullptr, kT, {}).refusal, Refusal::kUnsupported);
}

// The same record and the same known FC offset (+5 s): what each firmware gets in its time fields.
TEST(Timestamps, EachFirmwareGetsTheClockItConverts) {
  EXPECT_EQ(stamp_clock(Firmware::kPx4), StampClock::kCompanion);
  EXPECT_EQ(stamp_clock(Firmware::kArduPilot), StampClock::kCompanion);
  EXPECT_EQ(stamp_clock(Firmware::kInav), StampClock::kCompanion);
  const TimeMap fc{.offset_ns = 5 * kNsPerSec, .valid = true};
  const auto range = range_at(kT - 20 * kNsPerMs);
  const uint64_t local_us = static_cast<uint64_t>(kT / kNsPerUs);

  DialectEncoder px4({.firmware = Firmware::kPx4});
  auto p = px4.encode(flow_record(0.02, 0.01, 0, 0), &range, kT, fc);
  ASSERT_EQ(p.refusal, Refusal::kNone);
  // PX4: timestamp_sample = sync_stamp(time_usec) = time_usec + (PX4 − companion): the companion's
  // clock in, PX4's out. FC time in would come out 5 s late (the offset twice).
  EXPECT_EQ(nth<OpticalFlowRad>(p, 0).time_usec, local_us);

  DialectEncoder ap({.firmware = Firmware::kArduPilot});
  auto a = ap.encode(flow_record(0.02, 0.01, 0, 0), &range, kT, fc);
  ASSERT_EQ(a.refusal, Refusal::kNone);
  EXPECT_EQ(nth<OpticalFlow>(a, 0).time_usec, local_us);
  EXPECT_EQ(nth<DistanceSensor>(a, 1).time_boot_ms,
            static_cast<uint32_t>((kT - 20 * kNsPerMs) / kNsPerMs));

  // A consumer that wants FC time can still ask for it.
  DialectEncoder fc_stamped({.firmware = Firmware::kArduPilot, .stamp_clock = StampClock::kFc});
  auto f = fc_stamped.encode(flow_record(0.02, 0.01, 0, 0), &range, kT, fc);
  ASSERT_EQ(f.refusal, Refusal::kNone);
  EXPECT_EQ(nth<OpticalFlow>(f, 0).time_usec, static_cast<uint64_t>((kT + 5 * kNsPerSec) / 1000));
}

TEST(Timestamps, VioCarriesOurClockForPx4AndArduPilot) {
  EstimatorOutput out;
  out.t_ns = kT;
  out.output_mode = OutputMode::kVio;
  out.state = EstimatorState::kConverged;
  out.vio = VioOutput{};
  const TimeMap fc{.offset_ns = -3 * kNsPerSec, .valid = true};
  for (Firmware fw : {Firmware::kPx4, Firmware::kArduPilot}) {
    DialectEncoder enc({.firmware = fw});
    auto e = enc.encode(out, nullptr, kT, fc);
    ASSERT_EQ(e.refusal, Refusal::kNone) << to_string(fw);
    EXPECT_EQ(nth<Odometry>(e, 0).time_usec, static_cast<uint64_t>(kT / 1000)) << to_string(fw);
  }
  DialectEncoder vpe({.firmware = Firmware::kArduPilot,
                      .ardupilot_vio = ArduPilotVioMessages::kVisionPositionAndSpeed});
  auto e = vpe.encode(out, nullptr, kT, fc);
  ASSERT_EQ(e.refusal, Refusal::kNone);
  EXPECT_EQ(nth<VisionPositionEstimate>(e, 0).usec, static_cast<uint64_t>(kT / 1000));
  EXPECT_EQ(nth<VisionSpeedEstimate>(e, 1).usec, static_cast<uint64_t>(kT / 1000));
}

TEST(Px4Encoder, TemperatureIsTheImusOrZeroForUnknown) {
  EXPECT_EQ(flow_temperature_field(std::nullopt), 0);
  EXPECT_EQ(flow_temperature_field(int16_t{4150}), 4150);  // 41.50 °C
  EXPECT_EQ(flow_temperature_field(int16_t{-250}), -250);
  EXPECT_EQ(flow_temperature_field(int16_t{0}), 1);  // a real 0.00 °C is sent as 0.01 °C
  DialectEncoder enc({.firmware = Firmware::kPx4});
  auto e = enc.encode(flow_record(0.02, 0.01, 0, 0), nullptr, kT, {}, int16_t{3712});
  ASSERT_EQ(e.refusal, Refusal::kNone);
  EXPECT_EQ(nth<OpticalFlowRad>(e, 0).temperature_cdegC, 3712);
}

TEST(Rates, MinIntervalHasTenPercentMargin) {
  EXPECT_EQ(min_interval_ns(std::nullopt), 0);
  EXPECT_EQ(min_interval_ns(20.0), 45 * kNsPerMs);
  EXPECT_EQ(min_interval_ns(10.0), 90 * kNsPerMs);
  EXPECT_EQ(min_interval_ns(0.0), 0);
}

TEST(Rates, EncoderOptionsFollowTheConfig) {
  Config c;  // ArduPilot, rates unset
  auto o = encoder_options(c);
  EXPECT_EQ(o.firmware, Firmware::kArduPilot);
  EXPECT_EQ(o.flow_min_interval_ns, 45 * kNsPerMs);  // 20 Hz default
  EXPECT_EQ(o.distance_min_interval_ns, 0);
  EXPECT_EQ(o.vio_min_interval_ns, 0);
  c.firmware = Firmware::kPx4;
  c.mavlink.fc_system_id = 7;
  c.mavlink.rates.vio_hz = 30.0;
  o = encoder_options(c);
  EXPECT_EQ(o.firmware, Firmware::kPx4);
  EXPECT_EQ(o.target_system, 7);
  EXPECT_EQ(o.flow_min_interval_ns, 0);  // PX4: every window, up to the camera rate
  EXPECT_EQ(o.vio_min_interval_ns, 30 * kNsPerMs);
  c.firmware = Firmware::kArduPilot;
  c.mavlink.rates = {.flow_hz = 10.0, .distance_hz = 5.0, .vio_hz = std::nullopt};
  o = encoder_options(c);
  EXPECT_EQ(o.flow_min_interval_ns, 90 * kNsPerMs);
  EXPECT_EQ(o.distance_min_interval_ns, 180 * kNsPerMs);
}

TEST(Rates, ConfiguredRatesLimitTheEncodedStreams) {
  Config c;
  c.mavlink.rates = {.flow_hz = 10.0, .distance_hz = 5.0, .vio_hz = std::nullopt};
  DialectEncoder enc(encoder_options(c));
  // 30 fps flow with a fresh range reading per frame for 1 s.
  int flow = 0, distance = 0;
  for (int i = 0; i < 30; ++i) {
    const int64_t t = kT + i * 33'333'333LL;
    auto rec = flow_record(0.01, 0.0, 0, 0);
    rec.t_ns = t;
    const auto range = range_at(t - 5 * kNsPerMs);
    auto e = enc.encode(rec, &range, t, {});
    for (const auto& m : e.messages) {
      flow += std::holds_alternative<OpticalFlow>(m) ? 1 : 0;
      distance += std::holds_alternative<DistanceSensor>(m) ? 1 : 0;
    }
  }
  // 10 Hz flow from 30 fps: every third frame (100 ms ≥ 90 ms); 5 Hz range: every sixth.
  EXPECT_EQ(flow, 10);
  EXPECT_EQ(distance, 5);
  EXPECT_EQ(enc.stats().refused_for(Refusal::kRateLimited), 20u);
}

}  // namespace
}  // namespace vn::mavlink
