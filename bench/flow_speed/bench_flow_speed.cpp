// Per-frame cost of our flow processor vs the reference pipeline (issue 4 item 6), on the same
// frames, one thread, in the same run; plus the cost of building the image pyramid alone (the
// floor for any pyramidal tracker). Prints the ratios after the Google Benchmark table.
//
//   bench_flow_speed [--benchmark_min_time=1]
//
// Frames: a textured ground moving smoothly (≈6 px/frame with a slow rotation), rendered once
// per resolution before timing; both pipelines see the identical sequence.

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>
#include <vector>

#include "flow/flow_processor.hpp"
#include "flow/reference_flow.hpp"

namespace {

cv::Mat make_texture(int width, int height, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat noise(height / 4, width / 4, CV_32F);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  cv::Mat big;
  cv::resize(noise, big, cv::Size(width, height), 0, 0, cv::INTER_CUBIC);
  cv::Mat img;
  big.convertTo(img, CV_8U, 30.0, 128.0);
  for (int i = 0; i < width * height / 900; ++i) {
    const cv::Point c(rng.uniform(0, width), rng.uniform(0, height));
    const int s = rng.uniform(3, 14);
    const cv::Scalar v(rng.uniform(38, 218));
    if (rng.uniform(0, 2) == 0) {
      cv::rectangle(img, cv::Rect(c.x, c.y, s, s + rng.uniform(0, 8)), v, cv::FILLED);
    } else {
      cv::circle(img, c, s / 2 + 1, v, cv::FILLED, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
  return img;
}

// 40 frames going out and the same 40 coming back, so cycling never jumps.
const std::vector<cv::Mat>& frames(int width) {
  static std::map<int, std::vector<cv::Mat>> cache;
  auto& seq = cache[width];
  if (!seq.empty()) return seq;
  const int height = width * 3 / 4;
  const double scale = width / 640.0;
  const cv::Mat world = make_texture(width * 3, height * 3, 42);
  std::vector<cv::Mat> out;
  for (int k = 0; k < 40; ++k) {
    const double angle = 0.01 * k;
    const double tx = -width + 6.0 * scale * k;
    const double ty = -height + 2.0 * scale * k;
    cv::Mat m = cv::getRotationMatrix2D(
        cv::Point2f(static_cast<float>(width * 1.5), static_cast<float>(height * 1.5)),
        angle * 57.29577951308232, 1.0);
    m.at<double>(0, 2) += tx;
    m.at<double>(1, 2) += ty;
    cv::Mat f;
    cv::warpAffine(world, f, m, cv::Size(width, height), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    out.push_back(f);
  }
  seq = out;
  for (int k = 38; k >= 1; --k) seq.push_back(out[static_cast<size_t>(k)]);
  return seq;
}

vn::CameraCalibration camera(int width) {
  vn::CameraCalibration c;
  c.width = width;
  c.height = width * 3 / 4;
  c.fx = c.fy = 400.0 * width / 640.0;
  c.cx = (c.width - 1) / 2.0;
  c.cy = (c.height - 1) / 2.0;
  c.distortion = {-0.06, 0.008, 0.0004, -0.0003};
  return c;
}

void BM_Ours(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0));
  const auto& seq = frames(width);
  auto proc = vn::flow::FlowProcessor::create(camera(width));
  if (!proc) {
    state.SkipWithError(proc.error().message.c_str());
    return;
  }
  size_t k = 0;
  int64_t inliers = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto m = proc->process(seq[k++ % seq.size()]);
    benchmark::DoNotOptimize(m);
    inliers += m ? m->inliers : 0;
  }
  state.counters["inliers"] =
      benchmark::Counter(static_cast<double>(inliers), benchmark::Counter::kAvgIterations);
}

void BM_Reference(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0));
  const auto& seq = frames(width);
  vn::flow::ReferenceFlowOptions o;
  o.focal_length_px = 400.0 * width / 640.0;
  vn::flow::ReferenceFlow ref(o);
  size_t k = 0;
  int64_t tracked = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto m = ref.process(seq[k++ % seq.size()]);
    benchmark::DoNotOptimize(m);
    tracked += m.tracked;
  }
  state.counters["tracked"] =
      benchmark::Counter(static_cast<double>(tracked), benchmark::Counter::kAvgIterations);
}

// The floor: one pyramid per frame with our processor's window and levels.
void BM_PyramidOnly(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0));
  const auto& seq = frames(width);
  const vn::flow::FlowOptions o;
  std::vector<cv::Mat> pyr;
  size_t k = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    cv::buildOpticalFlowPyramid(seq[k++ % seq.size()], pyr,
                                cv::Size(o.lk_window_px, o.lk_window_px), o.pyramid_levels, false);
    benchmark::DoNotOptimize(pyr.data());
  }
}

BENCHMARK(BM_Ours)->Arg(320)->Arg(640)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Reference)->Arg(320)->Arg(640)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_PyramidOnly)->Arg(320)->Arg(640)->Unit(benchmark::kMicrosecond);

class Capture : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (r.run_type == Run::RT_Iteration && !r.error_occurred)
        times[r.run_name.str()] = r.GetAdjustedCPUTime();
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> times;
};

}  // namespace

int main(int argc, char** argv) {
  cv::setNumThreads(1);  // one thread for both pipelines
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  Capture reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  // CPU time, not wall time: the ratios should not depend on what else the machine runs.
  std::printf("\nper-frame CPU time ratios (one thread, same frames):\n");
  for (const int w : {320, 640}) {
    const std::string a = "/" + std::to_string(w);
    const auto& t = reporter.times;
    if (!t.count("BM_Ours" + a) || !t.count("BM_Reference" + a) || !t.count("BM_PyramidOnly" + a)) {
      continue;
    }
    const double ours = t.at("BM_Ours" + a);
    std::printf(
        "  %dx%d: reference/ours = %.2fx (target >= 3x at 640x480), ours/pyramid = %.2fx (aim < "
        "3x)\n",
        w, w * 3 / 4, t.at("BM_Reference" + a) / ours, ours / t.at("BM_PyramidOnly" + a));
  }
  benchmark::Shutdown();
  return 0;
}
