#include <gtest/gtest.h>

#include "rangefinder/relay.hpp"
#include "rangefinder/sim.hpp"

namespace vn::rangefinder {
namespace {

mavlink::DistanceSensor downward(uint16_t cm, uint32_t t_ms, uint8_t quality = 0) {
  mavlink::DistanceSensor m;
  m.time_boot_ms = t_ms;
  m.min_distance_cm = 20;
  m.max_distance_cm = 1200;
  m.current_distance_cm = cm;
  m.orientation = 25;
  m.signal_quality_pct = quality;
  return m;
}

TEST(Relay, MapsFcTimeAndUnits) {
  FakeClock clock(50 * kNsPerSec);
  hal::FixedFcClockMap fc(40 * kNsPerSec);  // local = fc + 40 s
  DistanceSensorRelay relay(&fc, clock);
  ASSERT_TRUE(relay.on_message(downward(345, 9'990, 80), 50 * kNsPerSec));
  auto st = relay.latest();
  ASSERT_TRUE(st.reading);
  EXPECT_NEAR(st.reading->range_m, 3.45, 1e-9);
  EXPECT_DOUBLE_EQ(st.reading->min_range_m, 0.2);
  EXPECT_DOUBLE_EQ(st.reading->max_range_m, 12.0);
  EXPECT_EQ(st.reading->t_sample_ns, 9'990 * kNsPerMs + 40 * kNsPerSec);  // not the arrival time
  EXPECT_EQ(st.reading->signal_quality, 80);
  EXPECT_TRUE(st.reading->valid);
  EXPECT_TRUE(st.healthy);
  EXPECT_TRUE(relay.probe());
}

TEST(Relay, UnknownClockFallsBackToArrival) {
  FakeClock clock(10 * kNsPerSec);
  hal::FixedFcClockMap fc;  // offset not known yet
  DistanceSensorRelay relay(&fc, clock);
  ASSERT_TRUE(relay.on_message(downward(100, 123), 10 * kNsPerSec - 5 * kNsPerMs));
  EXPECT_EQ(relay.latest().reading->t_sample_ns, 10 * kNsPerSec - 5 * kNsPerMs);
}

TEST(Relay, AStampFromTheFutureIsTheMappingsFaultNotTheReadings) {
  // The FC clock jumped +10 s and TIMESYNC has not caught up: mapped, the reading would be 10 s
  // in the future and look fresh for 10 s. It is taken at its arrival instead.
  FakeClock clock(50 * kNsPerSec);
  hal::FixedFcClockMap fc(40 * kNsPerSec);
  DistanceSensorRelay relay(&fc, clock);
  ASSERT_TRUE(relay.on_message(downward(345, 20'000), 50 * kNsPerSec));
  EXPECT_EQ(relay.latest().reading->t_sample_ns, 50 * kNsPerSec);
}

TEST(Relay, IgnoresOtherOrientationsAndEnforcesLimits) {
  FakeClock clock(kNsPerSec);
  DistanceSensorRelay relay(nullptr, clock);
  auto forward = downward(300, 1);
  forward.orientation = 0;
  EXPECT_FALSE(relay.on_message(forward, kNsPerSec));
  EXPECT_FALSE(relay.latest().reading);
  EXPECT_FALSE(relay.probe());
  relay.on_message(downward(10, 2), kNsPerSec);  // below 20 cm min
  EXPECT_FALSE(relay.latest().reading->valid);
  relay.on_message(downward(1201, 3), kNsPerSec);
  EXPECT_FALSE(relay.latest().reading->valid);
  relay.on_message(downward(500, 4, 1), kNsPerSec);  // quality 1 = invalid per MAVLink
  EXPECT_FALSE(relay.latest().reading->valid);
  relay.on_message(downward(500, 5, 100), kNsPerSec);
  EXPECT_TRUE(relay.latest().reading->valid);
}

TEST(Relay, GoesStaleWhenTheFcStopsSending) {
  FakeClock clock(kNsPerSec);
  DistanceSensorRelay relay(nullptr, clock);
  relay.on_message(downward(500, 1), kNsPerSec);
  EXPECT_TRUE(relay.latest().fresh);
  clock.advance_ns(251 * kNsPerMs);
  EXPECT_FALSE(relay.latest().fresh);
  EXPECT_FALSE(relay.latest().reading->valid);
  clock.advance_ns(3 * kNsPerSec);
  EXPECT_FALSE(relay.probe());
}

TEST(SimRange, MeasuresTruthAndFailsOnDemand) {
  FakeClock clock(0);
  SimRangeOptions o;
  o.noise_sigma_m = 0.0;
  SimRangeSensor s([](int64_t t) { return 1.0 + ns_to_s(t); }, clock, o);
  clock.set_ns(2 * kNsPerSec);
  ASSERT_TRUE(s.step());
  EXPECT_NEAR(s.latest().reading->range_m, 3.0, 1e-12);
  EXPECT_TRUE(s.latest().reading->valid);
  s.set_failing(true);
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(s.step());
  EXPECT_FALSE(s.latest().healthy);
  s.set_failing(false);
  EXPECT_TRUE(s.step());
  EXPECT_TRUE(s.latest().healthy);
  clock.set_ns(10 * kNsPerSec);  // 11 m: beyond the 8 m limit
  ASSERT_TRUE(s.step());
  EXPECT_FALSE(s.latest().reading->valid);
}

}  // namespace
}  // namespace vn::rangefinder
