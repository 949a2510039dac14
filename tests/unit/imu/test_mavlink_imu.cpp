#include <gtest/gtest.h>

#include <vector>

#include "core/time.hpp"
#include "imu/mavlink_imu.hpp"

namespace vn::imu {
namespace {

TEST(MavlinkImu, RawImuUnitsAxesAndFcTime) {
  hal::FixedFcClockMap fc(7 * kNsPerSec);  // local = fc + 7 s
  MavlinkRawImuSource src(fc);
  std::vector<ImuSample> got;
  src.set_sink([&](const ImuSample& s) { got.push_back(s); });
  mavlink::RawImu m;
  m.time_usec = 12'345'678;
  m.xacc = 100;  // mG, FRD
  m.yacc = -50;
  m.zacc = -1000;  // level and still: specific force points up = −z in FRD
  m.xgyro = 250;   // mrad/s
  m.ygyro = -125;
  m.zgyro = 10;
  ASSERT_TRUE(src.on_message(m));
  ASSERT_EQ(got.size(), 1u);
  const auto& s = got[0];
  EXPECT_EQ(s.t_sample_ns, 12'345'678 * kNsPerUs + 7 * kNsPerSec);
  EXPECT_NEAR(s.accel_m_s2.x(), 0.100 * kGravity, 1e-9);
  EXPECT_NEAR(s.accel_m_s2.y(), 0.050 * kGravity, 1e-9);  // FRD y right → FLU y left
  EXPECT_NEAR(s.accel_m_s2.z(), 1.000 * kGravity, 1e-9);  // +g up at rest in FLU
  EXPECT_NEAR(s.gyro_rad_s.x(), 0.250, 1e-12);
  EXPECT_NEAR(s.gyro_rad_s.y(), 0.125, 1e-12);
  EXPECT_NEAR(s.gyro_rad_s.z(), -0.010, 1e-12);
}

TEST(MavlinkImu, ScaledImu2UsesTimeBootMs) {
  hal::FixedFcClockMap fc(-500 * kNsPerMs);
  MavlinkScaledImu2Source src(fc);
  std::vector<ImuSample> got;
  src.set_sink([&](const ImuSample& s) { got.push_back(s); });
  mavlink::ScaledImu2 m;
  m.time_boot_ms = 60'000;
  m.zacc_mG = -981;
  m.zgyro_mrad_s = 1000;
  ASSERT_TRUE(src.on_message(m));
  EXPECT_EQ(got[0].t_sample_ns, 60 * kNsPerSec - 500 * kNsPerMs);
  EXPECT_NEAR(got[0].accel_m_s2.z(), 0.981 * kGravity, 1e-9);
  EXPECT_NEAR(got[0].gyro_rad_s.z(), -1.0, 1e-12);  // yaw right (FRD +z) is −z in FLU
}

TEST(MavlinkImu, DropsUntilClockKnownAndOutOfOrder) {
  hal::FixedFcClockMap fc;  // no TIMESYNC yet
  MavlinkRawImuSource src(fc);
  int n = 0;
  src.set_sink([&](const ImuSample&) { ++n; });
  mavlink::RawImu m;
  m.time_usec = 1'000'000;
  EXPECT_FALSE(src.on_message(m));
  EXPECT_EQ(n, 0);
  auto h = src.health(0);
  EXPECT_EQ(h.dropped_count, 1u);
  EXPECT_NE(h.detail.find("TIMESYNC"), std::string::npos);
  fc.set_offset_ns(0);
  EXPECT_TRUE(src.on_message(m));
  EXPECT_FALSE(src.on_message(m));  // duplicate timestamp (re-sent packet)
  m.time_usec = 999'000;
  EXPECT_FALSE(src.on_message(m));  // older
  EXPECT_EQ(n, 1);
  m.id = 1;  // another IMU
  m.time_usec = 2'000'000;
  EXPECT_FALSE(src.on_message(m));
}

TEST(MavlinkImu, RateFromFcTimestampsNotArrival) {
  hal::FixedFcClockMap fc(0);
  MavlinkScaledImu2Source src(fc);
  mavlink::ScaledImu2 m;
  for (uint32_t i = 0; i < 50; ++i) {
    m.time_boot_ms = 1000 + i * 20;  // 50 Hz on the FC
    src.on_message(m);
  }
  auto h = src.health(int64_t{1000 + 49 * 20} * kNsPerMs);
  EXPECT_NEAR(h.rate_hz, 50.0, 1e-9);
  EXPECT_TRUE(h.healthy);
  auto later = src.health(int64_t{1000 + 49 * 20 + 150} * kNsPerMs);
  EXPECT_FALSE(later.healthy);
  EXPECT_NE(later.detail.find("no sample"), std::string::npos);
}

}  // namespace
}  // namespace vn::imu
