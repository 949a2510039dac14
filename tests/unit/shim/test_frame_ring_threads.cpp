#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <thread>

#include "shim/frame_ring.hpp"

namespace vn::shim {
namespace {

// Each frame's shape and every pixel derive from its seq, so a frame stitched from two writes
// cannot pass the check.
uint8_t px_of(uint64_t seq, std::size_t i) {
  return static_cast<uint8_t>((seq * 131u + i) & 0xffu);
}
uint32_t width_of(uint64_t seq) {
  return 32u + static_cast<uint32_t>(seq % 5u) * 8u;
}

TEST(FrameRingThreads, ConcurrentReadersNeverSeeATornFrame) {
  constexpr uint32_t kSlots = 3;
  constexpr uint32_t kHeight = 32;
  constexpr uint32_t kSlotSize = 64 * kHeight;
  constexpr uint64_t kFrames = 4000;
  auto w =
      FrameRingWriter::create(fmt::format("/vn-test-stress-{}", ::getpid()), kSlots, kSlotSize);
  ASSERT_TRUE(w);
  std::atomic<bool> done{false};
  std::atomic<uint64_t> torn{0}, good{0}, lapped{0};

  auto reader_fn = [&](bool latest_mode) {
    auto r = FrameRingReader::open(w->name(), kSlots, kSlotSize);
    ASSERT_TRUE(r);
    std::vector<uint8_t> px;
    uint64_t next = 0;
    uint64_t last_seq = 0;
    bool have_last = false;
    while (!done.load(std::memory_order_acquire)) {
      RingFrameInfo info;
      if (latest_mode) {
        auto f = r->read_latest(next, px);
        if (!f || !f->has_value()) continue;
        info = **f;
        next = info.seq + 1;
      } else {
        // Chase one slot by the seq the writer is about to publish there (lapping is expected).
        const uint64_t pub = r->published();
        if (pub == 0) continue;
        auto f = r->read_slot(static_cast<uint32_t>((pub - 1) % kSlots), pub - 1, px);
        if (!f) {
          lapped.fetch_add(1, std::memory_order_relaxed);
          continue;
        }
        info = *f;
      }
      bool ok_frame = info.width == width_of(info.seq) && info.height == kHeight &&
                      info.ts_ns == static_cast<int64_t>(info.seq) * 1000 &&
                      px.size() == std::size_t{info.width} * kHeight;
      for (std::size_t i = 0; ok_frame && i < px.size(); ++i)
        ok_frame = px[i] == px_of(info.seq, i);
      if (have_last && latest_mode && info.seq <= last_seq) ok_frame = false;  // never goes back
      last_seq = info.seq;
      have_last = true;
      (ok_frame ? good : torn).fetch_add(1, std::memory_order_relaxed);
    }
  };
  std::thread r1(reader_fn, true);
  std::thread r2(reader_fn, false);
  std::vector<uint8_t> frame;
  for (uint64_t s = 0; s < kFrames; ++s) {
    const uint32_t width = width_of(s);
    frame.resize(std::size_t{width} * kHeight);
    for (std::size_t i = 0; i < frame.size(); ++i) frame[i] = px_of(s, i);
    ASSERT_TRUE(w->write(width, kHeight, width, PixelFormat::kGray8, static_cast<int64_t>(s) * 1000,
                         frame));
  }
  done.store(true, std::memory_order_release);
  r1.join();
  r2.join();
  EXPECT_EQ(torn.load(), 0u);
  EXPECT_GT(good.load(), 0u);
  RecordProperty("good_reads", std::to_string(good.load()));
  RecordProperty("lapped_reads", std::to_string(lapped.load()));
}

}  // namespace
}  // namespace vn::shim
