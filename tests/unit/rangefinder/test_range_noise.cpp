// The base's noise verdict: a noisy rangefinder (readings inside its limits, but scattered) is
// reported unhealthy with its readings invalid, while a climb, a descent or a step onto a table
// with a normal sensor's noise is not.

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rangefinder/sim.hpp"

namespace vn::rangefinder {
namespace {

std::deque<std::pair<int64_t, double>> climb(int n, double noise_sigma_m, uint32_t seed,
                                             double step_at_m = 0.0) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_sigma_m);
  std::uniform_int_distribution<int64_t> dt_ms(8, 12);  // uneven sampling
  std::deque<std::pair<int64_t, double>> out;
  int64_t t = 0;
  for (int i = 0; i < n; ++i) {
    t += dt_ms(rng) * kNsPerMs;
    const double truth = 1.0 + 1.5 * ns_to_s(t) - (i >= n / 2 ? step_at_m : 0.0);  // 1.5 m/s
    out.emplace_back(t, truth + noise(rng));
  }
  return out;
}

TEST(RangeNoise, RobustSigmaMatchesTheNoiseOnAClimbWithUnevenSampling) {
  for (uint32_t seed = 1; seed <= 5; ++seed) {
    const double sigma = robust_noise_sigma_m(climb(200, 0.05, seed));
    EXPECT_NEAR(sigma, 0.05, 0.012) << "seed " << seed;
  }
  EXPECT_LT(robust_noise_sigma_m(climb(24, 0.0, 1)), 1e-9) << "a steady climb is not noise";
  EXPECT_TRUE(std::isnan(robust_noise_sigma_m(climb(2, 0.05, 1))));
}

TEST(RangeNoise, AStepOntoATableIsNotNoise) {
  const double sigma = robust_noise_sigma_m(climb(24, 0.01, 3, /*step_at_m=*/0.8));
  EXPECT_LT(sigma, 0.03) << "one 0.8 m step in 24 readings moved the estimate to " << sigma;
}

// A simulated sensor whose noise can be switched, read at 100 Hz.
struct NoisyRig {
  FakeClock clock{0};
  double extra_noise_m{0.0};
  std::mt19937 rng{7};
  SimRangeSensor sensor;
  NoisyRig()
      : sensor(
            [this](int64_t t) {
              std::uniform_real_distribution<double> u(-extra_noise_m, extra_noise_m);
              // Slow descent from 3 m: the noise check must not take motion for noise.
              return 3.0 - 0.5 * ns_to_s(t) + (extra_noise_m > 0 ? u(rng) : 0.0);
            },
            clock, SimRangeOptions{.noise_sigma_m = 0.01, .seed = 3}) {}
  // Steps n readings (10 ms apart); returns how many until noisy == want, or -1.
  int steps_until(int n, bool want_noisy) {
    for (int i = 1; i <= n; ++i) {
      clock.advance_ns(10 * kNsPerMs);
      EXPECT_TRUE(sensor.step());
      if (sensor.latest().noisy == want_noisy) return i;
    }
    return -1;
  }
};

TEST(RangeNoise, ANoisySensorIsUnhealthyWithInvalidReadingsAndRecovers) {
  NoisyRig rig;
  EXPECT_EQ(rig.steps_until(150, true), -1) << "1 cm noise on a descent was called noisy";
  auto st = rig.sensor.latest();
  EXPECT_TRUE(st.healthy);
  EXPECT_TRUE(st.reading->valid);
  EXPECT_LT(st.noise_sigma_m, 0.03);
  EXPECT_EQ(st.problem(), "");

  rig.extra_noise_m = 0.4;  // ±0.4 m uniform: σ ≈ 0.23 m, every reading still inside 0.2–8 m
  const int to_noisy = rig.steps_until(100, true);
  ASSERT_GT(to_noisy, 0) << "±0.4 m noise never detected";
  EXPECT_LE(to_noisy, 15) << "detected only after " << to_noisy << " readings";
  EXPECT_EQ(rig.steps_until(30, false), -1) << "the verdict flickered while the noise went on";
  st = rig.sensor.latest();
  EXPECT_FALSE(st.healthy);
  ASSERT_TRUE(st.reading.has_value());
  EXPECT_FALSE(st.reading->valid) << "a noisy sensor's reading was offered as valid";
  EXPECT_GT(st.noise_sigma_m, 0.15);
  EXPECT_NE(st.problem().find("noisy"), std::string::npos) << st.problem();

  rig.extra_noise_m = 0.0;
  const int to_clear = rig.steps_until(100, false);
  ASSERT_GT(to_clear, 0) << "never recovered after the noise stopped";
  EXPECT_LE(to_clear, 20);
  st = rig.sensor.latest();
  EXPECT_TRUE(st.healthy);
  EXPECT_TRUE(st.reading->valid);
}

TEST(RangeNoise, TheLimitIsSettableAndZeroTurnsTheCheckOff) {
  NoisyRig rig;
  rig.extra_noise_m = 0.4;
  ASSERT_GT(rig.steps_until(100, true), 0);
  rig.sensor.set_noise_limit(0.0);  // the operator trusts this sensor
  auto st = rig.sensor.latest();
  EXPECT_FALSE(st.noisy);
  EXPECT_TRUE(st.healthy);
  EXPECT_EQ(rig.steps_until(50, true), -1) << "noisy again with the check off";
  EXPECT_GT(rig.sensor.latest().noise_sigma_m, 0.1) << "σ is still measured and reported";
  rig.sensor.set_noise_limit(0.5);  // above σ ≈ 0.23 m
  EXPECT_EQ(rig.steps_until(50, true), -1);
  rig.sensor.set_noise_limit(0.1);
  EXPECT_GT(rig.steps_until(5, true), 0) << "the lower limit was not applied to the next reading";
}

TEST(RangeNoise, TooFewRecentReadingsGiveNoVerdict) {
  FakeClock clock(0);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.4, 0.4);
  SimRangeSensor s([&](int64_t) { return 2.0 + u(rng); }, clock,
                   SimRangeOptions{.noise_sigma_m = 0.0});
  for (int i = 0; i < 30; ++i) {  // 2 Hz: never 12 readings within 2 s
    clock.advance_ns(500 * kNsPerMs);
    ASSERT_TRUE(s.step());
    EXPECT_FALSE(s.latest().noisy);
    EXPECT_TRUE(std::isnan(s.latest().noise_sigma_m));
  }
}

TEST(RangeNoise, ProblemNamesOutOfRangeAndAWeakReturn) {
  FakeClock clock(kNsPerSec);
  double truth = 20.0;
  SimRangeSensor s([&](int64_t) { return truth; }, clock, SimRangeOptions{.noise_sigma_m = 0.0});
  ASSERT_TRUE(s.step());
  EXPECT_EQ(s.latest().problem(), "rangefinder out of range: reads 20.00 m, usable 0.20–8.00 m");
  truth = 2.0;
  SimRangeSensor weak([&](int64_t) { return truth; }, clock,
                      SimRangeOptions{.noise_sigma_m = 0.0, .dropout_prob = 1.0});
  ASSERT_TRUE(weak.step());
  EXPECT_EQ(weak.latest().problem(), "rangefinder reports no valid return (weak signal)");
  clock.advance_ns(kNsPerSec);
  EXPECT_EQ(weak.latest().problem(), "no range reading for 1.00 s");
}

}  // namespace
}  // namespace vn::rangefinder
