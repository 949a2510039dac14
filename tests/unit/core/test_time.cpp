#include <gtest/gtest.h>

#include "core/time.hpp"

namespace vn {
namespace {

TEST(Time, MonotonicClockNeverGoesBack) {
  const auto& clock = MonotonicClock::instance();
  int64_t prev = clock.now_ns();
  EXPECT_GT(prev, 0);
  for (int i = 0; i < 1000; ++i) {
    const int64_t now = clock.now_ns();
    EXPECT_GE(now, prev);
    prev = now;
  }
}

TEST(Time, FakeClockMovesOnlyWhenTold) {
  FakeClock clock(5 * kNsPerSec);
  EXPECT_EQ(clock.now_ns(), 5 * kNsPerSec);
  clock.advance_ns(250 * kNsPerMs);
  EXPECT_EQ(clock.now_ns(), 5'250'000'000);
  clock.set_ns(1);
  EXPECT_EQ(clock.now_ns(), 1);
  const Clock& base = clock;
  EXPECT_EQ(base.now_ns(), 1);
}

TEST(Time, Conversions) {
  EXPECT_EQ(s_to_ns(1.5), 1'500'000'000);
  EXPECT_EQ(s_to_ns(-0.000000001), -1);
  EXPECT_DOUBLE_EQ(ns_to_s(2'500'000'000), 2.5);
  EXPECT_EQ(ns_to_us(1'999), 1);
}

}  // namespace
}  // namespace vn
