#include <gtest/gtest.h>

#include "core/records.hpp"

namespace vn {
namespace {

TEST(Records, EstimatorOutputHalvesAreExclusive) {
  EstimatorOutput out;
  EXPECT_TRUE(out.is_consistent());
  out.output_mode = OutputMode::kOpticalFlow;
  EXPECT_FALSE(out.is_consistent());
  out.flow = FlowOutput{};
  EXPECT_TRUE(out.is_consistent());
  out.vio = VioOutput{};
  EXPECT_FALSE(out.is_consistent());
  out.flow.reset();
  out.output_mode = OutputMode::kVio;
  EXPECT_TRUE(out.is_consistent());
}

TEST(Records, WireNames) {
  EXPECT_EQ(to_string(ScaleSourceKind::kStatic), "static");
  EXPECT_EQ(to_string(ScaleSourceKind::kRangefinder), "rangefinder");
  EXPECT_EQ(to_string(EstimatorState::kConverged), "converged");
  EXPECT_EQ(to_string(OutputMode::kOpticalFlow), "optical_flow");
}

TEST(Records, TimeInMicroseconds) {
  EstimatorOutput out;
  out.t_ns = 1'234'567'890;
  EXPECT_EQ(out.t_us(), 1'234'567);
}

}  // namespace
}  // namespace vn
