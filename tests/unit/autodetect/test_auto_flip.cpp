#include <gtest/gtest.h>

#include "autodetect/auto_flip.hpp"

namespace vn::autodetect {
namespace {

TEST(AutoFlip, OpticalFlowWithoutAnyRangefinderDegrades) {
  auto r = resolve_mode(Mode::kOpticalFlow, {.companion_healthy = false, .fc_relay_fresh = false});
  EXPECT_EQ(r.effective, Mode::kOpticalFlowDegraded);
  EXPECT_TRUE(r.flipped);
  EXPECT_NE(r.reason.find("rangefinder"), std::string::npos);
  EXPECT_NE(r.reason.find("optical_flow_degraded"), std::string::npos);
}

TEST(AutoFlip, EitherRangefinderKeepsOpticalFlow) {
  for (auto ra : {RangeAvailability{true, false}, RangeAvailability{false, true},
                  RangeAvailability{true, true}}) {
    auto r = resolve_mode(Mode::kOpticalFlow, ra);
    EXPECT_EQ(r.effective, Mode::kOpticalFlow);
    EXPECT_FALSE(r.flipped);
    EXPECT_TRUE(r.reason.empty());
  }
}

TEST(AutoFlip, OtherModesNeverFlip) {
  for (Mode m : all_modes()) {
    if (m == Mode::kOpticalFlow) continue;
    auto r = resolve_mode(m, {});
    EXPECT_EQ(r.effective, m) << to_string(m);
    EXPECT_FALSE(r.flipped);
  }
}

}  // namespace
}  // namespace vn::autodetect
