// Calibration accuracy and speed on the simulator (issue 8 item 7).
//
// Part 1 (accuracy): >= 20 random sessions — random intrinsics, radtan distortion, camera-IMU
// mount and time offset (−46…−20 ms), 25 frames at 640×480 rendered with blur and noise and
// real (jittered) stamps — through the full runner; errors against the targets.
// Part 2 (search): fast hand-shake motion, coarse grid + golden refine vs golden-section alone
// (the reference's approach), on the same rotations.
// Part 3 (speed, Google Benchmark): the runner on 25 frames vs detection alone (the baseline the
// ratio is printed against), both in this process.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "calibration/detector.hpp"
#include "calibration/runner.hpp"
#include "calibration/testing/board_view.hpp"
#include "calibration/timeshift.hpp"

namespace {

using namespace vn;
using namespace vn::calibration;

testing::SessionOptions random_options(uint64_t seed) {
  sim::Rng rng(sim::stream_seed(seed, 900));
  testing::SessionOptions o;
  o.camera.fx = rng.uniform(430.0, 500.0);
  o.camera.fy = o.camera.fx * rng.uniform(0.99, 1.01);
  o.camera.cx = 319.5 + rng.uniform(-8.0, 8.0);
  o.camera.cy = 239.5 + rng.uniform(-8.0, 8.0);
  // Redraw until the simulator accepts the lens (strong barrel can fold over at the corners).
  do {
    o.camera.radtan = {rng.uniform(-0.30, -0.05), rng.uniform(0.0, 0.08),
                       rng.uniform(-0.001, 0.001), rng.uniform(-0.001, 0.001)};
  } while (!sim::validate(o.camera, "camera"));
  o.timeshift_cam_imu_s = rng.uniform(-0.046, -0.020);
  o.frames = 25;
  return o;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}
double max_of(const std::vector<double>& v) {
  return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end());
}

CalibrationInput to_input(const testing::Session& s) {
  CalibrationInput in;
  for (size_t i = 0; i < s.images.size(); ++i) {
    std::vector<uchar> png;
    cv::imencode(".png", s.images[i], png);
    in.frames.push_back({s.t_cam_ns[i], std::string(png.begin(), png.end()), cv::Mat()});
  }
  in.imu = s.imu;
  in.target = testing::SessionOptions{}.grid;
  return in;
}

void accuracy_study(int runs) {
  std::vector<double> efx, efy, ecx, ecy, rms, eshift, t_runner, t_detect;
  int failures = 0;
  std::printf("\n== accuracy: %d random sessions, 25 frames 640x480, blur + noise ==\n", runs);
  std::printf("%4s %8s %8s %7s %7s %7s %8s %8s %6s\n", "seed", "fx%", "fy%", "cx px", "cy px",
              "rms px", "shift ms", "err ms", "used");
  for (int k = 0; k < runs; ++k) {
    const auto seed = uint64_t{1000} + static_cast<uint64_t>(k);
    const auto o = random_options(seed);
    auto s = testing::simulate_session(o, seed);
    if (!s) {
      std::printf("%4d session failed: %s\n", static_cast<int>(seed), s.error().message.c_str());
      ++failures;
      continue;
    }
    const CalibrationInput in = to_input(*s);
    const auto t0 = std::chrono::steady_clock::now();
    auto r = run_calibration(in, RunnerOptions{}, nullptr);
    const auto t1 = std::chrono::steady_clock::now();
    // Baseline in the same process: decode + detection alone.
    auto det = BoardDetector::create(o.grid, DetectorOptions{});
    for (const auto& f : in.frames) {
      const cv::Mat buf(1, static_cast<int>(f.png.size()), CV_8U, const_cast<char*>(f.png.data()));
      benchmark::DoNotOptimize((*det)->detect(cv::imdecode(buf, cv::IMREAD_GRAYSCALE)));
    }
    const auto t2 = std::chrono::steady_clock::now();
    if (!r) {
      std::printf("%4d runner failed: %s\n", static_cast<int>(seed), r.error().message.c_str());
      ++failures;
      continue;
    }
    efx.push_back(100.0 * std::abs(r->fx - o.camera.fx) / o.camera.fx);
    efy.push_back(100.0 * std::abs(r->fy - o.camera.fy) / o.camera.fy);
    ecx.push_back(std::abs(r->cx - o.camera.cx));
    ecy.push_back(std::abs(r->cy - o.camera.cy));
    rms.push_back(r->reprojection_rms_px);
    eshift.push_back(1e3 * std::abs(r->timeshift_cam_imu_s - o.timeshift_cam_imu_s));
    t_runner.push_back(std::chrono::duration<double>(t1 - t0).count());
    t_detect.push_back(std::chrono::duration<double>(t2 - t1).count());
    std::printf("%4d %8.3f %8.3f %7.3f %7.3f %7.3f %8.2f %8.3f %6d\n", static_cast<int>(seed),
                efx.back(), efy.back(), ecx.back(), ecy.back(), rms.back(),
                1e3 * r->timeshift_cam_imu_s, eshift.back(), r->frames_used);
  }
  const auto verdict = [](bool ok) { return ok ? "PASS" : "FAIL"; };
  std::printf("\n%-28s %10s %10s %12s\n", "metric", "median", "max", "target");
  std::printf("%-28s %10.3f %10.3f %12s %s\n", "fx error [%]", median(efx), max_of(efx), "<= 0.3",
              verdict(max_of(efx) <= 0.3));
  std::printf("%-28s %10.3f %10.3f %12s %s\n", "fy error [%]", median(efy), max_of(efy), "<= 0.3",
              verdict(max_of(efy) <= 0.3));
  std::printf("%-28s %10.3f %10.3f %12s %s\n", "cx error [px]", median(ecx), max_of(ecx), "<= 1",
              verdict(max_of(ecx) <= 1.0));
  std::printf("%-28s %10.3f %10.3f %12s %s\n", "cy error [px]", median(ecy), max_of(ecy), "<= 1",
              verdict(max_of(ecy) <= 1.0));
  std::printf("%-28s %10.3f %10.3f %12s %s\n", "reprojection RMS [px]", median(rms), max_of(rms),
              "< 0.2", verdict(max_of(rms) < 0.2));
  std::printf("%-28s %10.3f %10.3f %12s %s\n", "time offset error [ms]", median(eshift),
              max_of(eshift), "<=1 med, <=3",
              verdict(median(eshift) <= 1.0 && max_of(eshift) <= 3.0));
  std::printf("%-28s %d of %d\n", "failed runs", failures, runs);
  std::printf(
      "runner total for 25 frames: median %.1f ms (max %.1f); decode+detection alone %.1f ms; "
      "ratio runner/detection = %.2f\n",
      1e3 * median(t_runner), 1e3 * max_of(t_runner), 1e3 * median(t_detect),
      median(t_runner) / median(t_detect));
}

void search_study(int runs) {
  testing::SessionOptions o;
  o.render_images = false;
  o.sweep.base_hz = 8.0;
  o.sweep.roll_deg = 4.0;
  o.sweep.look_deg = 3.0;
  o.frame_interval_s = 1.0 / 30.0;
  o.frames = 30;
  o.timeshift_cam_imu_s = -0.030;
  std::vector<double> e_grid, e_golden;
  int grid_fail = 0, golden_fail = 0;
  for (int k = 0; k < runs; ++k) {
    const auto seed = uint64_t{5000} + static_cast<uint64_t>(k);
    auto s = testing::simulate_session(o, seed);
    if (!s) continue;
    sim::Rng rng(seed);
    std::vector<CameraRotationSample> rot;
    for (size_t i = 0; i < s->t_cam_ns.size(); ++i) {
      // PnP-level orientation noise (0.03°) on the true rotations.
      const Vec3 n(rng.normal(), rng.normal(), rng.normal());
      rot.push_back({s->t_cam_ns[i], exp_so3(0.0005 * n) * s->T_cam_board[i].linear()});
    }
    TimeshiftOptions golden;
    golden.coarse_grid = false;
    auto a = estimate_timeshift(rot, s->imu, TimeshiftOptions{});
    auto b = estimate_timeshift(rot, s->imu, golden);
    if (!a || !b) continue;
    e_grid.push_back(1e3 * std::abs(a->timeshift_cam_imu_s + 0.030));
    e_golden.push_back(1e3 * std::abs(b->timeshift_cam_imu_s + 0.030));
    grid_fail += e_grid.back() > 3.0 ? 1 : 0;
    golden_fail += e_golden.back() > 3.0 ? 1 : 0;
  }
  std::printf(
      "\n== time-offset search on fast motion (8 Hz shake, 30 fps, %zu runs, true −30 ms) ==\n",
      e_grid.size());
  std::printf("coarse 2 ms grid + golden: median %.3f ms, max %.3f ms, runs off by > 3 ms: %d\n",
              median(e_grid), max_of(e_grid), grid_fail);
  std::printf("golden-section alone     : median %.3f ms, max %.3f ms, runs off by > 3 ms: %d\n",
              median(e_golden), max_of(e_golden), golden_fail);
}

struct SpeedFixture {
  CalibrationInput input;
  SpeedFixture() {
    const auto o = random_options(77);
    auto s = testing::simulate_session(o, 77);
    input = to_input(*s);
  }
};
const SpeedFixture& fixture() {
  static const SpeedFixture f;
  return f;
}

void BM_Runner25Frames(benchmark::State& state) {
  const auto& in = fixture().input;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto r = run_calibration(in, RunnerOptions{}, nullptr);
    if (!r) state.SkipWithError(r.error().message.c_str());
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_Runner25Frames)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_DetectionOnly25Frames(benchmark::State& state) {
  const auto& in = fixture().input;
  auto det = BoardDetector::create(*in.target, DetectorOptions{});
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    for (const auto& f : in.frames) {
      const cv::Mat buf(1, static_cast<int>(f.png.size()), CV_8U, const_cast<char*>(f.png.data()));
      benchmark::DoNotOptimize((*det)->detect(cv::imdecode(buf, cv::IMREAD_GRAYSCALE)));
    }
  }
}
BENCHMARK(BM_DetectionOnly25Frames)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

int main(int argc, char** argv) {
  int runs = 20;
  for (int i = 1; i < argc; ++i) {
    if (std::string_view(argv[i]).rfind("--runs=", 0) == 0) {
      char* end = nullptr;
      const long n = std::strtol(argv[i] + 7, &end, 10);
      if (end == argv[i] + 7 || *end != '\0' || n < 1 || n > 100000) {
        std::fprintf(stderr, "bench_calibration: --runs wants a count in 1..100000, got '%s'\n",
                     argv[i] + 7);
        return 2;
      }
      runs = static_cast<int>(n);
    }
  }
  accuracy_study(runs);
  search_study(runs);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
