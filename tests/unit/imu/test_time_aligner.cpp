#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>

#include "core/time.hpp"
#include "imu/time_aligner.hpp"

namespace vn::imu {
namespace {

ImuSample sample_at(int64_t t_ns, const Vec3& gyro, const Vec3& accel = Vec3(0, 0, 9.81)) {
  ImuSample s;
  s.t_sample_ns = t_ns;
  s.gyro_rad_s = gyro;
  s.accel_m_s2 = accel;
  return s;
}

// Fills a 400 Hz ring from t_begin to t_end with gyro = f(t).
template <class F>
void fill(TimeAligner& aligner, int64_t t_begin_ns, int64_t t_end_ns, F gyro_of_t,
          int64_t period_ns = 2'500'000) {
  for (int64_t t = t_begin_ns; t <= t_end_ns; t += period_ns) {
    ASSERT_TRUE(aligner.push(sample_at(t, gyro_of_t(ns_to_s(t)))).has_value());
  }
}

TEST(TimeAligner, ConstantRateIntegratesExactlyOverAnOffGridWindow) {
  TimeAligner aligner;
  fill(aligner, 0, kNsPerSec, [](double) { return Vec3(0.5, -1.0, 2.0); });
  // Window ends fall between samples (1.3 ms and 34.6 ms past the grid).
  const auto w = aligner.integrate_gyro(101'300'000, 134'600'000, 0.0);
  ASSERT_TRUE(w.has_value()) << w.error().describe();
  const double dt = 0.0333;
  EXPECT_NEAR(w->delta_angle_rad.x(), 0.5 * dt, 1e-12);
  EXPECT_NEAR(w->delta_angle_rad.y(), -1.0 * dt, 1e-12);
  EXPECT_NEAR(w->delta_angle_rad.z(), 2.0 * dt, 1e-12);
  EXPECT_NEAR(w->accel_mean_m_s2.z(), 9.81, 1e-12);
  // Samples at 102.5, 105, ..., 132.5 ms: 13 of them.
  EXPECT_EQ(w->sample_count, 13);
}

TEST(TimeAligner, LinearRampIsIntegratedExactlyWithInterpolatedEnds) {
  TimeAligner aligner;
  // gyro_x(t) = 3 t: exact integral over [a, b] is 1.5 (b² − a²).
  fill(aligner, 0, kNsPerSec, [](double t) { return Vec3(3.0 * t, 0, 0); });
  const double a = 0.2011;
  const double b = 0.2437;
  const auto w = aligner.integrate_gyro(s_to_ns(a), s_to_ns(b), 0.0);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(w->delta_angle_rad.x(), 1.5 * (b * b - a * a), 1e-9);
}

TEST(TimeAligner, TimeshiftMovesTheWindowOnTheImuClock) {
  TimeAligner aligner;
  // A rate step at t = 0.5 s on the IMU clock: 0 before, 1 rad/s after.
  fill(
      aligner, 0, kNsPerSec, [](double t) { return Vec3(0, 0, t >= 0.4995 ? 1.0 : 0.0); },
      1'000'000);
  // Camera window [0.47, 0.50] with shift 0: entirely before the step (except the ramp sample).
  const auto before = aligner.integrate_gyro(s_to_ns(0.47), s_to_ns(0.499), 0.0);
  ASSERT_TRUE(before.has_value());
  EXPECT_NEAR(before->delta_angle_rad.z(), 0.0, 1e-12);
  // Same camera window, shift +0.04 s (t_imu = t_cam + shift) → IMU [0.51, 0.539]: all after.
  const auto after = aligner.integrate_gyro(s_to_ns(0.47), s_to_ns(0.499), 0.04);
  ASSERT_TRUE(after.has_value());
  EXPECT_NEAR(after->delta_angle_rad.z(), 0.029, 1e-9);
  EXPECT_EQ(after->t0_imu_ns, s_to_ns(0.51));
  // Negative shift (typical USB cameras: −20…−46 ms) moves the window earlier.
  const auto earlier = aligner.integrate_gyro(s_to_ns(0.53), s_to_ns(0.56), -0.046);
  ASSERT_TRUE(earlier.has_value());
  // IMU [0.484, 0.514]: 14 ms after the step plus half of the 1 ms ramp into it.
  EXPECT_NEAR(earlier->delta_angle_rad.z(), 0.014 + 0.0005, 1e-9);
  const auto earlier2 = aligner.integrate_gyro(s_to_ns(0.53), s_to_ns(0.56), -0.02);
  ASSERT_TRUE(earlier2.has_value());
  EXPECT_NEAR(earlier2->delta_angle_rad.z(), 0.03, 1e-9);  // IMU [0.51, 0.54]
}

TEST(TimeAligner, NegativeShiftStraddlingTheStepIntegratesOnlyThePartAfterIt) {
  TimeAligner aligner;
  fill(
      aligner, 0, kNsPerSec, [](double t) { return Vec3(0, 0, t >= 0.4995 ? 1.0 : 0.0); },
      1'000'000);
  // IMU window [0.49, 0.52]: the ramp between the 0.499 and 0.500 samples contributes 0.5 ms.
  const auto w = aligner.integrate_gyro(s_to_ns(0.53), s_to_ns(0.56), -0.04);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(w->delta_angle_rad.z(), 0.020 + 0.0005, 1e-9);
}

TEST(TimeAligner, WindowBeyondNewestSampleIsUnavailableNotStale) {
  TimeAligner aligner;
  fill(aligner, 0, 100'000'000, [](double) { return Vec3(1, 1, 1); });
  const auto w = aligner.integrate_gyro(80'000'000, 110'000'000, 0.0);
  ASSERT_FALSE(w.has_value());
  EXPECT_EQ(w.error().code, ErrorCode::kUnavailable);
  // A positive shift can push an otherwise covered window past the newest sample.
  const auto shifted = aligner.integrate_gyro(60'000'000, 90'000'000, 0.02);
  ASSERT_FALSE(shifted.has_value());
  EXPECT_EQ(shifted.error().code, ErrorCode::kUnavailable);
}

TEST(TimeAligner, WindowBeforeOldestSampleIsNotFound) {
  TimeAligner aligner;
  fill(aligner, 50'000'000, 200'000'000, [](double) { return Vec3(1, 1, 1); });
  const auto w = aligner.integrate_gyro(40'000'000, 70'000'000, 0.0);
  ASSERT_FALSE(w.has_value());
  EXPECT_EQ(w.error().code, ErrorCode::kNotFound);
}

TEST(TimeAligner, HoleLongerThanAFewPeriodsIsAGap) {
  TimeAligner aligner;
  // 400 Hz, then nothing for 20 ms (8 periods), then 400 Hz again.
  fill(aligner, 0, 100'000'000, [](double) { return Vec3(1, 0, 0); });
  fill(aligner, 120'000'000, 300'000'000, [](double) { return Vec3(1, 0, 0); });
  EXPECT_EQ(aligner.nominal_period_ns(), 2'500'000);
  const auto across = aligner.integrate_gyro(90'000'000, 130'000'000, 0.0);
  ASSERT_FALSE(across.has_value());
  EXPECT_EQ(across.error().code, ErrorCode::kNotFound);
  EXPECT_NE(across.error().message.find("gap"), std::string::npos);
  // Windows on either side of the hole still work.
  EXPECT_TRUE(aligner.integrate_gyro(60'000'000, 95'000'000, 0.0).has_value());
  EXPECT_TRUE(aligner.integrate_gyro(125'000'000, 160'000'000, 0.0).has_value());
}

TEST(TimeAligner, ShortHoleOfOneMissedSampleIsTolerated) {
  TimeAligner aligner;
  fill(aligner, 0, 100'000'000, [](double) { return Vec3(2, 0, 0); });
  // One dropped sample: a 5 ms hole at 400 Hz.
  fill(aligner, 105'000'000, 200'000'000, [](double) { return Vec3(2, 0, 0); });
  const auto w = aligner.integrate_gyro(90'000'000, 120'000'000, 0.0);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(w->delta_angle_rad.x(), 2.0 * 0.03, 1e-12);
  EXPECT_EQ(w->max_hole_ns, 5'000'000);
}

TEST(TimeAligner, GapLimitFollowsTheImuRate) {
  TimeAligner aligner;
  // A 50 Hz MAVLink IMU: 20 ms spacing is normal, not a gap.
  fill(
      aligner, 0, kNsPerSec, [](double) { return Vec3(0, 0, 1); }, 20'000'000);
  EXPECT_EQ(aligner.nominal_period_ns(), 20'000'000);
  EXPECT_EQ(aligner.gap_limit_ns(), 70'000'000);
  const auto w = aligner.integrate_gyro(405'000'000, 438'000'000, 0.0);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(w->delta_angle_rad.z(), 0.033, 1e-12);
}

TEST(TimeAligner, AccelMeanIsTimeWeighted) {
  TimeAligner aligner;
  for (int64_t t = 0; t <= 100'000'000; t += 2'500'000) {
    const double ts = ns_to_s(t);
    ASSERT_TRUE(aligner.push(sample_at(t, Vec3::Zero(), Vec3(10.0 * ts, 0, 9.81))).has_value());
  }
  // Mean of a linear ramp over [0.02, 0.06] is its value at 0.04.
  const auto w = aligner.integrate_gyro(20'000'000, 60'000'000, 0.0);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(w->accel_mean_m_s2.x(), 0.4, 1e-12);
}

TEST(TimeAligner, RejectsOutOfOrderAndEmptyWindows) {
  TimeAligner aligner;
  ASSERT_TRUE(aligner.push(sample_at(1000, Vec3::Zero())).has_value());
  const auto again = aligner.push(sample_at(1000, Vec3::Ones()));
  ASSERT_FALSE(again.has_value());
  EXPECT_EQ(again.error().code, ErrorCode::kInvalidArgument);
  EXPECT_FALSE(aligner.push(sample_at(500, Vec3::Ones())).has_value());
  EXPECT_EQ(aligner.size(), 1u);
  const auto empty = aligner.integrate_gyro(2000, 2000, 0.0);
  ASSERT_FALSE(empty.has_value());
  EXPECT_EQ(empty.error().code, ErrorCode::kInvalidArgument);
  TimeAligner none;
  EXPECT_EQ(none.integrate_gyro(0, 10, 0.0).error().code, ErrorCode::kUnavailable);
}

TEST(TimeAligner, RingCapacityAndPruneKeepTheBracketingSample) {
  TimeAlignerOptions options;
  options.capacity = 100;
  TimeAligner aligner(options);
  fill(aligner, 0, kNsPerSec, [](double) { return Vec3(1, 0, 0); });
  EXPECT_EQ(aligner.size(), 100u);
  EXPECT_EQ(aligner.newest_ns(), kNsPerSec);
  aligner.prune_before(900'000'000 + 1'000'000);
  // The sample at 900 ms is kept to interpolate a window starting at 901 ms.
  const auto w = aligner.integrate_gyro(901'000'000, 950'000'000, 0.0);
  ASSERT_TRUE(w.has_value());
  EXPECT_NEAR(w->delta_angle_rad.x(), 0.049, 1e-12);
  EXPECT_FALSE(aligner.integrate_gyro(899'000'000, 950'000'000, 0.0).has_value());
  aligner.clear();
  EXPECT_EQ(aligner.size(), 0u);
}

TEST(TimeAligner, ConcurrentPushAndQueryAgree) {
  TimeAligner aligner;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (int64_t t = 0; t <= 2 * kNsPerSec; t += 2'500'000) {
      (void)aligner.push(sample_at(t, Vec3(1.0, 0, 0)));
    }
    done.store(true);
  });
  int answered = 0;
  while (!done.load() || answered == 0) {
    const int64_t newest = aligner.newest_ns();
    if (newest > 50'000'000) {
      const auto w = aligner.integrate_gyro(newest - 40'000'000, newest - 5'000'000, 0.0);
      if (w.has_value()) {
        EXPECT_NEAR(w->delta_angle_rad.x(), 0.035, 1e-12);
        ++answered;
      }
    }
  }
  producer.join();
  EXPECT_GT(answered, 0);
}

}  // namespace
}  // namespace vn::imu
