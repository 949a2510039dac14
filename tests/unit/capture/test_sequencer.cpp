// FrameSequencer: drops from driver sequence gaps, gaps across reopens, stamps that do not advance.
#include <gtest/gtest.h>

#include "capture/base.hpp"
#include "core/time.hpp"

namespace vn::capture {
namespace {

constexpr int64_t kT0 = 5 * kNsPerSec;
constexpr int64_t kPeriod = kNsPerSec / 30;

TEST(FrameSequencer, ContiguousFramesHaveNoDrops) {
  FrameSequencer s({30.0});
  for (uint64_t i = 0; i < 5; ++i) {
    const auto v = s.observe(100 + i, kT0 + static_cast<int64_t>(i) * kPeriod);
    EXPECT_TRUE(v.accept);
    EXPECT_EQ(v.seq, i);
    EXPECT_EQ(v.dropped, 0u);
  }
  EXPECT_EQ(s.dropped(), 0u);
  EXPECT_EQ(s.accepted(), 5u);
}

TEST(FrameSequencer, SequenceGapCountsDropsAndShowsInOurCounter) {
  FrameSequencer s({30.0});
  s.observe(7, kT0);
  s.observe(8, kT0 + kPeriod);
  const auto v = s.observe(11, kT0 + 4 * kPeriod);  // 9 and 10 were lost
  EXPECT_TRUE(v.accept);
  EXPECT_EQ(v.dropped, 2u);
  EXPECT_EQ(v.seq, 4u);
  EXPECT_EQ(s.dropped(), 2u);
}

TEST(FrameSequencer, BackwardsAndRepeatedStampsAreRejected) {
  FrameSequencer s({30.0});
  s.observe(0, kT0);
  s.observe(1, kT0 + kPeriod);
  auto back = s.observe(2, kT0);  // went backwards
  EXPECT_FALSE(back.accept);
  auto same = s.observe(3, kT0 + kPeriod);  // equal to the last accepted
  EXPECT_FALSE(same.accept);
  auto good = s.observe(4, kT0 + 4 * kPeriod);
  EXPECT_TRUE(good.accept);
  // The consumer's counter still jumps over the two discarded frames.
  EXPECT_EQ(good.seq, 4u);
  EXPECT_EQ(s.rejected(), 2u);
  EXPECT_EQ(s.dropped(), 0u);
}

TEST(FrameSequencer, ReopenGapIsSizedFromElapsedTime) {
  FrameSequencer s({30.0});
  s.observe(500, kT0);
  s.on_reopen();
  // Driver counter restarted at 0; half a second passed: 15 periods → 14 frames missed.
  const auto v = s.observe(0, kT0 + kNsPerSec / 2);
  EXPECT_TRUE(v.accept);
  EXPECT_EQ(v.dropped, 14u);
  EXPECT_EQ(v.seq, 15u);
  const auto w = s.observe(1, kT0 + kNsPerSec / 2 + kPeriod);
  EXPECT_EQ(w.seq, 16u);
  EXPECT_EQ(w.dropped, 0u);
}

TEST(FrameSequencer, ReopenAlwaysShowsAtLeastOneMissingFrame) {
  FrameSequencer s({0.0});  // rate unknown
  s.observe(3, kT0);
  s.on_reopen();
  const auto v = s.observe(0, kT0 + 10 * kNsPerSec);
  EXPECT_EQ(v.dropped, 1u);
  EXPECT_EQ(v.seq, 2u);
}

TEST(FrameSequencer, DriverCounterGoingBackwardsIsTreatedAsARestart) {
  FrameSequencer s({30.0});
  s.observe(40, kT0);
  const auto v = s.observe(2, kT0 + 3 * kPeriod);
  EXPECT_TRUE(v.accept);
  EXPECT_EQ(v.dropped, 2u);  // sized from time, not a 2^32 wrap
  EXPECT_EQ(v.seq, 3u);
}

}  // namespace
}  // namespace vn::capture
