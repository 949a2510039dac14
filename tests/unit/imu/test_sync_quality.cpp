// Sync quality from image rotation vs gyro: a known camera delay must be found, and a correct
// calibration must read as ~0 ms.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/time.hpp"
#include "imu/sync_quality.hpp"

namespace vn::imu {
namespace {

// Angular rate of a vehicle wobbling on all axes [rad/s] at IMU time t [s].
Vec3 omega(double t) {
  return Vec3(0.8 * std::sin(2 * M_PI * 1.3 * t), 0.6 * std::sin(2 * M_PI * 0.9 * t + 1.0),
              0.4 * std::sin(2 * M_PI * 2.1 * t + 2.0));
}
// Its exact integral from a to b.
Vec3 angle(double a, double b) {
  auto F = [](double t) {
    return Vec3(-0.8 * std::cos(2 * M_PI * 1.3 * t) / (2 * M_PI * 1.3),
                -0.6 * std::cos(2 * M_PI * 0.9 * t + 1.0) / (2 * M_PI * 0.9),
                -0.4 * std::cos(2 * M_PI * 2.1 * t + 2.0) / (2 * M_PI * 2.1));
  };
  return F(b) - F(a);
}

struct Scenario {
  TimeAligner aligner;
  SyncQualityMeter meter;
  // The camera clock lags: a frame stamped t_cam was really taken at IMU time t_cam + delay.
  Scenario(double delay_s, double image_noise_rad = 0.0, bool constant_rate = false) {
    for (int i = 0; i < 400 * 8; ++i) {
      const double t = 0.0025 * i;
      ImuSample s;
      s.t_sample_ns = s_to_ns(t);
      s.gyro_rad_s = constant_rate ? Vec3(0.3, 0.0, 0.0) : omega(t);
      EXPECT_TRUE(aligner.push(s));
    }
    std::mt19937 rng(3);
    std::normal_distribution<double> n(0.0, image_noise_rad);
    for (int k = 10; k < 200; ++k) {
      const double t0 = k / 30.0;
      const double t1 = (k + 1) / 30.0;
      Vec3 d = constant_rate ? Vec3(0.3 / 30.0, 0, 0) : angle(t0 + delay_s, t1 + delay_s);
      if (image_noise_rad > 0) d += Vec3(n(rng), n(rng), n(rng));
      meter.add_image_rotation(s_to_ns(t0), s_to_ns(t1), d);
    }
  }
};

TEST(SyncQuality, Bands) {
  EXPECT_EQ(sync_band(0.0), SyncBand::kGreen);
  EXPECT_EQ(sync_band(10.0), SyncBand::kGreen);
  EXPECT_EQ(sync_band(10.5), SyncBand::kYellow);
  EXPECT_EQ(sync_band(-30.0), SyncBand::kYellow);
  EXPECT_EQ(sync_band(30.1), SyncBand::kRed);
  EXPECT_EQ(to_string(SyncBand::kYellow), "yellow");
}

TEST(SyncQuality, FindsAnUncalibratedDelay) {
  Scenario sc(0.020);
  auto q = sc.meter.measure(sc.aligner, 0.0);
  ASSERT_TRUE(q);
  EXPECT_NEAR(q->offset_ms, 20.0, 0.5);
  EXPECT_EQ(q->band, SyncBand::kYellow);
  EXPECT_GT(q->residual_rms_rad_s, 5 * q->best_residual_rms_rad_s);
  EXPECT_FALSE(q->at_search_limit);
}

TEST(SyncQuality, CalibratedShiftReadsNearZero) {
  Scenario sc(0.020, 0.0005);
  auto q = sc.meter.measure(sc.aligner, 0.020);
  ASSERT_TRUE(q);
  EXPECT_LT(q->abs_offset_ms, 1.0);
  EXPECT_EQ(q->band, SyncBand::kGreen);
}

TEST(SyncQuality, NegativeAndLargeOffsets) {
  Scenario neg(-0.012);
  auto q = neg.meter.measure(neg.aligner, 0.0);
  ASSERT_TRUE(q);
  EXPECT_NEAR(q->offset_ms, -12.0, 0.5);
  Scenario big(0.045);
  auto r = big.meter.measure(big.aligner, 0.0);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->offset_ms, 45.0, 0.5);
  EXPECT_EQ(r->band, SyncBand::kRed);
}

TEST(SyncQuality, BeyondTheSearchRangeIsFlaggedRed) {
  Scenario sc(0.120);  // 120 ms: outside the ±80 ms search
  auto q = sc.meter.measure(sc.aligner, 0.0);
  ASSERT_TRUE(q);
  EXPECT_TRUE(q->at_search_limit);
  EXPECT_EQ(q->band, SyncBand::kRed);
  EXPECT_GE(q->abs_offset_ms, 79.0);
}

TEST(SyncQuality, NoEstimateWithoutExcitationOrData) {
  Scenario flat(0.020, 0.0, true);
  EXPECT_FALSE(flat.meter.measure(flat.aligner, 0.0));  // constant rate: timing unobservable
  TimeAligner empty;
  Scenario sc(0.0);
  EXPECT_FALSE(sc.meter.measure(empty, 0.0));  // gyro does not cover the frames
  SyncQualityMeter few;
  EXPECT_FALSE(few.measure(sc.aligner, 0.0));
}

}  // namespace
}  // namespace vn::imu
