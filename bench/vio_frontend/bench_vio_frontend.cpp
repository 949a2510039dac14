// Per-frame cost of the VIO front end (vio::FeatureTracker: pyramids reused, gyro prediction,
// forward-backward check, two-point RANSAC, grid FAST top-up) against a textbook front end doing
// the same job the VINS-Mono way (pyramidal LK from the raw images each frame — no pyramid reuse,
// no prediction — fundamental-matrix RANSAC, goodFeaturesToTrack top-up with a mask), on the same
// simulator frames (640×480 downward camera, figure-8 at 1.5 m), one thread, same process.
//
//   bench_vio_frontend [--benchmark_min_time=1]
//
// The frames are rendered once before timing (out and back, so cycling never jumps); the gyro
// rotation between consecutive frames comes from the simulator's truth.

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>
#include <vector>

#include "sim/calibration.hpp"
#include "sim/simulator.hpp"
#include "vio/frontend.hpp"

namespace {

struct Sequence {
  std::vector<cv::Mat> images;
  std::vector<vn::Mat3> R_cur_prev_cam;  // [i]: from frame i-1 (cyclically) to frame i
  vn::CameraCalibration camera;
};

const Sequence& sequence() {
  static Sequence seq;
  if (!seq.images.empty()) return seq;
  vn::sim::SimOptions o;
  o.trajectory = "figure8";
  o.height_m = 1.5;
  o.speed_m_s = 1.5;
  o.duration_s = 3.0;
  o.camera_fps = 20.0;
  auto sim = vn::sim::Simulator::create(o);
  if (!sim) {
    std::fprintf(stderr, "bench_vio_frontend: %s\n", sim.error().message.c_str());
    return seq;  // empty: each benchmark reports the error
  }
  std::vector<cv::Mat> out;
  std::vector<vn::Mat3> R_world_cam;
  while (auto f = sim->next_frame()) {
    if (out.size() >= 40) break;
    out.push_back(f->frame.gray.clone());
    R_world_cam.push_back(sim->T_world_cam_at(f->frame.t_exposure_ns).linear());
  }
  std::vector<std::size_t> order;
  for (std::size_t k = 0; k < out.size(); ++k) order.push_back(k);
  for (std::size_t k = out.size() - 2; k >= 1; --k) order.push_back(k);
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t cur = order[i];
    const std::size_t prev = order[(i + order.size() - 1) % order.size()];
    seq.images.push_back(out[cur]);
    seq.R_cur_prev_cam.push_back(R_world_cam[cur].transpose() * R_world_cam[prev]);
  }
  seq.camera = vn::sim::calibration_of(o);
  return seq;
}

void BM_FeatureTracker(benchmark::State& state) {
  const Sequence& seq = sequence();
  if (seq.images.empty()) {
    state.SkipWithError("the simulator could not make the sequence");
    return;
  }
  vn::vio::FeatureTracker tracker(vn::vio::TrackerOptions{}, seq.camera);
  const bool gyro = state.range(0) != 0;
  std::size_t k = 0;
  int64_t features = 0;
  int64_t carried = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    const std::size_t i = k++ % seq.images.size();
    std::optional<vn::Mat3> R;
    if (gyro) R = seq.R_cur_prev_cam[i];
    const auto out = tracker.track(seq.images[i], static_cast<int64_t>(k) * 50'000'000, R);
    features += static_cast<int64_t>(out.features.size());
    carried += static_cast<int64_t>(out.features.size()) - out.new_features;
    benchmark::DoNotOptimize(out.features.data());
  }
  state.counters["features"] =
      benchmark::Counter(static_cast<double>(features), benchmark::Counter::kAvgIterations);
  state.counters["carried"] =
      benchmark::Counter(static_cast<double>(carried), benchmark::Counter::kAvgIterations);
}

// The textbook front end (VINS-Mono's feature_tracker without its image equalisation).
void BM_Baseline(benchmark::State& state) {
  const Sequence& seq = sequence();
  if (seq.images.empty()) {
    state.SkipWithError("the simulator could not make the sequence");
    return;
  }
  const vn::vio::TrackerOptions o;
  const cv::Mat K = (cv::Mat_<double>(3, 3) << seq.camera.fx, 0, seq.camera.cx, 0, seq.camera.fy,
                     seq.camera.cy, 0, 0, 1);
  const cv::Mat D = (cv::Mat_<double>(1, 4) << seq.camera.distortion[0], seq.camera.distortion[1],
                     seq.camera.distortion[2], seq.camera.distortion[3]);
  cv::Mat prev;
  std::vector<cv::Point2f> pts;
  std::size_t k = 0;
  int64_t features = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    const cv::Mat& cur = seq.images[k++ % seq.images.size()];
    if (!prev.empty() && !pts.empty()) {
      std::vector<cv::Point2f> next;
      std::vector<uchar> status;
      std::vector<float> err;
      cv::calcOpticalFlowPyrLK(prev, cur, pts, next, status, err,
                               cv::Size(o.klt_window_px, o.klt_window_px), o.pyramid_levels);
      std::vector<cv::Point2f> a;
      std::vector<cv::Point2f> b;
      for (std::size_t i = 0; i < pts.size(); ++i) {
        if (status[i] != 0 && next[i].x >= 0 && next[i].y >= 0 &&
            next[i].x < static_cast<float>(cur.cols) && next[i].y < static_cast<float>(cur.rows)) {
          a.push_back(pts[i]);
          b.push_back(next[i]);
        }
      }
      pts.clear();
      if (a.size() >= 8) {
        std::vector<cv::Point2f> ua;
        std::vector<cv::Point2f> ub;
        cv::undistortPoints(a, ua, K, D, cv::noArray(), K);
        cv::undistortPoints(b, ub, K, D, cv::noArray(), K);
        std::vector<uchar> inlier;
        cv::findFundamentalMat(ua, ub, cv::FM_RANSAC, o.ransac_threshold_px, 0.99, inlier);
        for (std::size_t i = 0; i < b.size(); ++i) {
          if (i < inlier.size() && inlier[i] != 0) pts.push_back(b[i]);
        }
      }
    }
    const int want = o.max_features - static_cast<int>(pts.size());
    if (want > 0) {
      cv::Mat mask(cur.size(), CV_8UC1, cv::Scalar(255));
      for (const auto& p : pts) cv::circle(mask, p, o.min_distance_px, cv::Scalar(0), -1);
      std::vector<cv::Point2f> fresh;
      cv::goodFeaturesToTrack(cur, fresh, want, 0.01, o.min_distance_px, mask);
      pts.insert(pts.end(), fresh.begin(), fresh.end());
    }
    features += static_cast<int64_t>(pts.size());
    prev = cur;
  }
  state.counters["features"] =
      benchmark::Counter(static_cast<double>(features), benchmark::Counter::kAvgIterations);
}

BENCHMARK(BM_FeatureTracker)->Arg(1)->Arg(0)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Baseline)->Unit(benchmark::kMicrosecond);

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
  cv::setNumThreads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  (void)sequence();  // render before timing
  Capture reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  const auto& t = reporter.times;
  if (t.count("BM_FeatureTracker/1") && t.count("BM_Baseline")) {
    const double ours = t.at("BM_FeatureTracker/1");
    std::printf(
        "\n640x480 per-frame CPU time (one thread, same frames): tracker %.0f us, "
        "baseline/tracker = %.2fx",
        ours, t.at("BM_Baseline") / ours);
    if (t.count("BM_FeatureTracker/0")) {
      std::printf(", tracker without gyro / with = %.2fx", t.at("BM_FeatureTracker/0") / ours);
    }
    std::printf("\n");
  }
  benchmark::Shutdown();
  return 0;
}
