// Frame ring cost per 640x480 GRAY8 and 1280x720 NV12 frame: write + read through the seqlock
// ring (word-wise relaxed atomics, so the copy is race-free) against the baseline of two plain
// memcpy calls (into a buffer and out again), run in the same process.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "shim/frame_ring.hpp"

namespace {

struct Shape {
  uint32_t w, h, stride;
  vn::shim::PixelFormat format;
  std::size_t bytes;
};
constexpr Shape kVga{640, 480, 640, vn::shim::PixelFormat::kGray8, std::size_t{640} * 480};
constexpr Shape kHd{1280, 720, 1280, vn::shim::PixelFormat::kNv12, std::size_t{1280} * 720 * 3 / 2};

const Shape& shape(int64_t i) {
  return i == 0 ? kVga : kHd;
}

std::vector<uint8_t> image(std::size_t n) {
  std::vector<uint8_t> px(n);
  for (std::size_t i = 0; i < n; ++i) px[i] = static_cast<uint8_t>((i * 13u) & 0xffu);
  return px;
}

void BM_BaselineMemcpyInAndOut(benchmark::State& state) {
  const Shape& s = shape(state.range(0));
  const auto src = image(s.bytes);
  std::vector<uint8_t> shared(s.bytes), out(s.bytes);
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    std::memcpy(shared.data(), src.data(), s.bytes);
    benchmark::ClobberMemory();
    std::memcpy(out.data(), shared.data(), s.bytes);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_BaselineMemcpyInAndOut)->Arg(0)->Arg(1);

void BM_RingWriteThenRead(benchmark::State& state) {
  const Shape& s = shape(state.range(0));
  const auto src = image(s.bytes);
  auto w = vn::shim::FrameRingWriter::create(
      "/vn-bench-ring-" + std::to_string(::getpid()) + "-" + std::to_string(state.range(0)), 4,
      static_cast<uint32_t>(s.bytes));
  if (!w) {
    state.SkipWithError(w.error().message.c_str());
    return;
  }
  auto r = vn::shim::FrameRingReader::open(w->name(), 4, static_cast<uint32_t>(s.bytes));
  if (!r) {
    state.SkipWithError(r.error().message.c_str());
    return;
  }
  std::vector<uint8_t> out;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto info = w->write(s.w, s.h, s.stride, s.format, 0, src);
    auto got = r->read_slot(info->slot, info->seq, out);
    benchmark::DoNotOptimize(got);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RingWriteThenRead)->Arg(0)->Arg(1);

class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.run_type == Run::RT_Iteration && r.iterations > 0) {
        ns_[r.benchmark_name()] =
            r.GetAdjustedRealTime() * (r.time_unit == benchmark::kNanosecond    ? 1.0
                                       : r.time_unit == benchmark::kMicrosecond ? 1e3
                                       : r.time_unit == benchmark::kMillisecond ? 1e6
                                                                                : 1e9);
      }
    }
  }
  std::map<std::string, double> ns_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  std::printf("\n");
  for (const char* arg : {"0", "1"}) {
    const auto b = reporter.ns_.find(std::string("BM_BaselineMemcpyInAndOut/") + arg);
    const auto o = reporter.ns_.find(std::string("BM_RingWriteThenRead/") + arg);
    if (b == reporter.ns_.end() || o == reporter.ns_.end() || o->second <= 0.0) continue;
    std::printf(
        "%s: ring %.0f frames/s (%.1f us) vs memcpy baseline %.0f frames/s (%.1f us): "
        "ring costs %.2fx the baseline\n",
        arg[0] == '0' ? "640x480 GRAY8" : "1280x720 NV12", 1e9 / o->second, o->second / 1e3,
        1e9 / b->second, b->second / 1e3, o->second / b->second);
  }
  benchmark::Shutdown();
  return 0;
}
