#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>

#include "shim/frame_ring.hpp"

namespace vn::shim {
namespace {

std::string ring_name(const char* tag) {
  return fmt::format("/vn-test-{}-{}", tag, ::getpid());
}

std::vector<uint8_t> pattern(uint64_t seq, std::size_t n) {
  std::vector<uint8_t> px(n);
  for (std::size_t i = 0; i < n; ++i) px[i] = static_cast<uint8_t>((seq * 31u + i * 7u) & 0xffu);
  return px;
}

TEST(FrameRing, SeqZeroIsAValidFrameAndRoundTrips) {
  auto w = FrameRingWriter::create(ring_name("zero"), 4, 64);
  ASSERT_TRUE(w) << w.error().message;
  auto r = FrameRingReader::open(w->name(), 4, 64);
  ASSERT_TRUE(r) << r.error().message;
  std::vector<uint8_t> px;
  auto none = r->read_latest(0, px);
  ASSERT_TRUE(none);
  EXPECT_FALSE(none->has_value());
  EXPECT_EQ(r->read_slot(0, 0, px).error().code, ErrorCode::kNotFound);  // never written
  const auto in = pattern(0, 5 * 3);  // 15 bytes: exercises the partial last word
  auto info = w->write(5, 3, 5, PixelFormat::kGray8, 1234, in);
  ASSERT_TRUE(info);
  EXPECT_EQ(info->seq, 0u);
  EXPECT_EQ(info->slot, 0u);
  auto got = r->read_slot(info->slot, 0, px);
  ASSERT_TRUE(got) << got.error().message;
  EXPECT_EQ(got->seq, 0u);
  EXPECT_EQ(got->width, 5u);
  EXPECT_EQ(got->height, 3u);
  EXPECT_EQ(got->ts_ns, 1234);
  EXPECT_EQ(px, in);
  auto latest = r->read_latest(0, px);
  ASSERT_TRUE(latest && latest->has_value());
  EXPECT_EQ((*latest)->seq, 0u);
  auto newer = r->read_latest(1, px);
  ASSERT_TRUE(newer);
  EXPECT_FALSE(newer->has_value());
}

TEST(FrameRing, SlowReaderSkipsToNewestAndLappedSlotIsReported) {
  auto w = FrameRingWriter::create(ring_name("skip"), 3, 16);
  ASSERT_TRUE(w);
  auto r = FrameRingReader::open(w->name(), 3, 16);
  ASSERT_TRUE(r);
  for (uint64_t s = 0; s < 10; ++s) {
    ASSERT_TRUE(w->write(4, 4, 4, PixelFormat::kGray8, static_cast<int64_t>(s), pattern(s, 16)));
  }
  std::vector<uint8_t> px;
  auto latest = r->read_latest(1, px);
  ASSERT_TRUE(latest && latest->has_value());
  EXPECT_EQ((*latest)->seq, 9u);
  EXPECT_EQ(px, pattern(9, 16));
  // seq 3 lived in slot 0, now overwritten by seq 9.
  auto lapped = r->read_slot(0, 3, px);
  ASSERT_FALSE(lapped);
  EXPECT_EQ(lapped.error().code, ErrorCode::kNotFound);
  EXPECT_NE(lapped.error().message.find("holds seq 9"), std::string::npos);
}

TEST(FrameRing, RejectsBadShapesAndMismatchedOpen) {
  EXPECT_FALSE(FrameRingWriter::create(ring_name("bad1"), 1, 16));
  EXPECT_FALSE(FrameRingWriter::create(ring_name("bad2"), 4, 0));
  auto w = FrameRingWriter::create(ring_name("shape"), 4, 16);
  ASSERT_TRUE(w);
  auto too_big = w->write(5, 5, 5, PixelFormat::kGray8, 0, pattern(0, 25));
  ASSERT_FALSE(too_big);
  EXPECT_EQ(too_big.error().code, ErrorCode::kOutOfRange);
  EXPECT_FALSE(w->write(4, 4, 3, PixelFormat::kGray8, 0, pattern(0, 12)));  // stride < width
  EXPECT_FALSE(w->write(4, 4, 4, PixelFormat::kGray8, 0, pattern(0, 15)));  // size mismatch
  EXPECT_TRUE(w->write(4, 2, 4, PixelFormat::kNv12, 0, pattern(0, 12)));    // 4x2 NV12 = 12 B
  auto mismatch = FrameRingReader::open(w->name(), 8, 16);
  ASSERT_FALSE(mismatch);
  EXPECT_NE(mismatch.error().message.find("command line said 8"), std::string::npos);
  EXPECT_FALSE(FrameRingReader::open("/vn-test-does-not-exist", 4, 16));
  // A second writer on the same name must not silently share the ring.
  EXPECT_FALSE(FrameRingWriter::create(w->name(), 4, 16));
}

}  // namespace
}  // namespace vn::shim
