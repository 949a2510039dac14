// Cost of rendering one 640x480 simulator frame, against a plain cv::remap of a 640x480 image
// with precomputed maps (the cheapest "look up every pixel somewhere else" an image can do).
//
// Run: build/<dir>/bench/sim_render/bench_sim_render   (Release build for meaningful numbers)
#include <benchmark/benchmark.h>

#include <cstdio>
#include <map>
#include <opencv2/imgproc.hpp>
#include <string>

#include "sim/renderer.hpp"
#include "sim/simulator.hpp"

namespace {

using vn::Iso3;
using vn::Vec3;
using vn::sim::CameraModel;
using vn::sim::Renderer;

Iso3 camera_pose(double height_m, double t) {
  Iso3 body = Iso3::Identity();
  body.linear() = Eigen::AngleAxisd(0.3 * t, Vec3::UnitZ()).toRotationMatrix() *
                  Eigen::AngleAxisd(0.15, Vec3::UnitY()).toRotationMatrix();
  body.translation() = Vec3(0.7 * t, 0.2 * t, height_m);
  return body * vn::sim::default_T_body_cam();
}

// Baseline: cv::remap of a 640x480 8-bit image with precomputed float maps (a mild rotation).
void BM_RemapBaseline(benchmark::State& state) {
  cv::Mat src(480, 640, CV_8U);
  cv::randu(src, 0, 255);
  cv::Mat map_x(480, 640, CV_32F);
  cv::Mat map_y(480, 640, CV_32F);
  for (int v = 0; v < 480; ++v) {
    for (int u = 0; u < 640; ++u) {
      map_x.at<float>(v, u) = static_cast<float>(320 + 0.98 * (u - 320) - 0.17 * (v - 240));
      map_y.at<float>(v, u) = static_cast<float>(240 + 0.17 * (u - 320) + 0.98 * (v - 240));
    }
  }
  cv::Mat dst;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    cv::remap(src, dst, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REFLECT);
    benchmark::DoNotOptimize(dst.data);
  }
}
BENCHMARK(BM_RemapBaseline)->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond);

// The renderer alone (ray-plane intersection + two trilinear mip lookups per pixel).
void BM_Render(benchmark::State& state) {
  const double height_m = static_cast<double>(state.range(0)) / 10.0;
  const vn::sim::CameraIntrinsics k;
  const CameraModel camera(k);
  const Renderer renderer(camera, vn::sim::procedural_ground_texture(7, 0.6), 200);
  cv::Mat out;
  double t = 0.0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    renderer.render(camera_pose(height_m, t), out);
    benchmark::DoNotOptimize(out.data);
    t += 1.0 / 30.0;
  }
  state.SetLabel("h=" + std::to_string(height_m) + "m");
}
BENCHMARK(BM_Render)->Arg(5)->Arg(15)->Arg(100)->MeasureProcessCPUTime()->Unit(
    benchmark::kMillisecond);

// A whole Simulator::next_frame (render + pixel noise + 8-bit conversion + true flow).
void BM_NextFrame(benchmark::State& state) {
  vn::sim::SimOptions o;
  o.trajectory = "figure8";
  o.height_m = 1.5;
  o.duration_s = 3600.0;
  auto sim = vn::sim::Simulator::create(o);
  if (!sim) {
    state.SkipWithError(sim.error().describe().c_str());
    return;
  }
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto f = sim->next_frame();
    benchmark::DoNotOptimize(f);
  }
}
BENCHMARK(BM_NextFrame)->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond);

// Records every run's real time so main() can print ratios against the baseline.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.run_type == Run::RT_Iteration && r.iterations > 0) {
        const double k = multiplier(r.time_unit) * 1e3;
        times_ms_[r.benchmark_name()] = {r.GetAdjustedRealTime() * k, r.GetAdjustedCPUTime() * k};
      }
    }
  }
  struct Times {
    double real_ms;
    double cpu_ms;  // all threads of the process
  };
  [[nodiscard]] const std::map<std::string, Times>& times_ms() const { return times_ms_; }

 private:
  static double multiplier(benchmark::TimeUnit unit) {
    switch (unit) {
      case benchmark::kNanosecond:
        return 1e-9;
      case benchmark::kMicrosecond:
        return 1e-6;
      case benchmark::kMillisecond:
        return 1e-3;
      case benchmark::kSecond:
        return 1.0;
    }
    return 1.0;
  }
  std::map<std::string, Times> times_ms_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  const auto& t = reporter.times_ms();
  const auto base = t.find("BM_RemapBaseline/process_time");
  if (base == t.end() || base->second.real_ms <= 0.0) {
    std::printf("baseline BM_RemapBaseline did not run; no ratios\n");
  } else {
    // Wall time depends on how busy the machine is; process CPU time (all threads) much less,
    // so both ratios are printed.
    std::printf(
        "\nbaseline: cv::remap 640x480 CV_8U with precomputed maps: %.3f ms wall, %.3f ms CPU\n",
        base->second.real_ms, base->second.cpu_ms);
    for (const auto& [name, times] : t) {
      if (name == base->first) continue;
      std::printf("%-34s %8.3f ms wall (%5.1fx)  %8.3f ms CPU (%5.1fx)\n", name.c_str(),
                  times.real_ms, times.real_ms / base->second.real_ms, times.cpu_ms,
                  times.cpu_ms / base->second.cpu_ms);
    }
  }
  benchmark::Shutdown();
  return 0;
}
