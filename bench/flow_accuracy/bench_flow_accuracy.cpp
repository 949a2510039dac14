// Accuracy of our optical-flow estimator vs the reference pipeline (issue 4 item 5) on a fixed
// suite of simulated sequences. Both see the same frames, IMU and range in the same run. Per
// sequence: RMS error of the compensated flow rate [rad/s] and of the recovered horizontal body
// velocity [m/s] over the outputs each pipeline marks valid (quality ≥ 50, the default
// flow_quality_min), and the fraction of valid outputs.
//
//   bench_flow_accuracy [--benchmark_filter=run_1m]
//
// Reference pipeline (flow/reference_flow.hpp): goodFeaturesToTrack + LK on the full frame every
// frame, fixed focal length, median displacement, quality = min(255, 5 × tracked), gyro
// compensation by subtracting gyro × FOV/2 with the latest gyro sample, height = latest range.
// Every sequence uses a camera-IMU offset of −25 ms (a typical USB camera); our estimator is
// given the calibrated value, the reference design had no notion of it.

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <opencv2/core/utility.hpp>
#include <string>
#include <vector>

#include "core/time.hpp"
#include "estimators/optical_flow.hpp"
#include "estimators/optical_flow_sim.hpp"
#include "flow/reference_flow.hpp"
#include "sim/simulator.hpp"

namespace {

namespace sr = vn::estimators::simrun;
using vn::Vec2;
using vn::Vec3;

struct Sequence {
  std::string name;
  std::function<void(vn::sim::SimOptions&)> setup;
  std::function<void(vn::Frame&, int)> edit;  // image edit per frame (same for both pipelines)
};

struct Stats {
  double sq_rate{0.0};
  double sq_vel{0.0};
  int valid{0};
  int total{0};
  void add(bool ok, const Vec2& rate_err, const Vec2& vel_err) {
    ++total;
    if (!ok || !rate_err.allFinite() || !vel_err.allFinite()) return;
    ++valid;
    sq_rate += rate_err.squaredNorm();
    sq_vel += vel_err.squaredNorm();
  }
  [[nodiscard]] double rate_rms() const {
    return valid ? std::sqrt(sq_rate / valid) : std::nan("");
  }
  [[nodiscard]] double vel_rms() const { return valid ? std::sqrt(sq_vel / valid) : std::nan(""); }
  [[nodiscard]] double valid_fraction() const { return total ? double(valid) / total : 0.0; }
};

struct Result {
  std::string name;
  Stats ours;
  Stats ref;
};
std::vector<Result> g_results;

constexpr int kQualityGate = 50;

void run_sequence(benchmark::State& state, const Sequence& seq) {
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    vn::sim::SimOptions o;
    o.duration_s = 10.0;
    o.seed = 11;
    o.timeshift_cam_imu_s = -0.025;
    seq.setup(o);
    auto sim = vn::sim::Simulator::create(o);
    if (!sim) {
      state.SkipWithError(sim.error().message.c_str());
      return;
    }
    vn::estimators::EstimatorParams p;
    p.config.mode = vn::Mode::kOpticalFlow;
    p.config.flow_quality_min = kQualityGate;
    p.camera = sr::calibration_of(*sim);
    auto est = vn::estimators::OpticalFlowEstimator::create(p);
    if (!est) {
      state.SkipWithError(est.error().message.c_str());
      return;
    }
    vn::flow::ReferenceFlowOptions ro;
    ro.focal_length_px = o.camera.fx;  // its fixed focal length: the nominal lens, no calibration
    vn::flow::ReferenceFlow ref(ro);
    Result res{seq.name, {}, {}};
    const int64_t shift_ns = vn::s_to_ns(o.timeshift_cam_imu_s);
    const vn::Mat3 frd = Vec3(1, -1, -1).asDiagonal();
    vn::ImuSample last_imu;
    double last_range = -1.0;
    int64_t prev_t = -1;
    int k = 0;
    while (auto sf = sim->next_frame()) {
      const int64_t t_imu = sf->frame.t_exposure_ns + shift_ns;
      // Our estimator gets everything up to the frame's true (shifted) time; the reference uses
      // what has arrived by the frame's stamp (it does not know about the offset).
      for (const auto& s : sim->imu_until(t_imu + 3'000'000)) {
        (*est)->add_imu(s);
        if (s.t_sample_ns <= sf->frame.t_exposure_ns) last_imu = s;
      }
      for (const auto& r : sim->range_until(t_imu)) {
        (*est)->add_range(r);
        if (r.valid) last_range = r.range_m;
      }
      if (seq.edit) seq.edit(sf->frame, k);
      ++k;
      if (auto out = (*est)->add_frame(sf->frame)) {
        const auto& f = *out->flow;
        const double dt = static_cast<double>(f.integration_time_us) * 1e-6;
        const auto truth = sr::truth_for(*sim, out->t_ns - f.integration_time_us * 500);
        const Vec2 comp((f.integrated_x - f.integrated_xgyro) / dt,
                        (f.integrated_y - f.integrated_ygyro) / dt);
        res.ours.add(f.flow_quality >= kQualityGate, comp - truth.comp_rate,
                     sr::velocity_of(f) - truth.v_frd.head<2>());
      }
      const auto m = ref.process(sf->frame.gray);
      if (prev_t >= 0 && m.valid) {
        const double dt = vn::ns_to_s(sf->frame.t_exposure_ns - prev_t);
        const Vec3 g = frd * last_imu.gyro_rad_s;
        const Vec2 comp = ref.compensate(m.flow_rad / dt, g.head<2>(), o.camera.width);
        const Vec2 v(last_range * comp.y(), -last_range * comp.x());
        const auto truth = sr::truth_for(*sim, (prev_t + sf->frame.t_exposure_ns) / 2 + shift_ns);
        res.ref.add(m.quality >= kQualityGate && last_range > 0, comp - truth.comp_rate,
                    v - truth.v_frd.head<2>());
      } else if (prev_t >= 0) {
        res.ref.add(false, Vec2::Zero(), Vec2::Zero());
      }
      prev_t = sf->frame.t_exposure_ns;
    }
    state.counters["ours_vel_rms"] = res.ours.vel_rms();
    state.counters["ref_vel_rms"] = res.ref.vel_rms();
    state.counters["ref/ours"] = res.ref.vel_rms() / res.ours.vel_rms();
    state.counters["ours_valid"] = res.ours.valid_fraction();
    state.counters["ref_valid"] = res.ref.valid_fraction();
    g_results.push_back(res);
  }
}

// Frame edits.
void low_contrast(vn::Frame& f, int /*k*/) {
  // A faint floor: 12 % of the contrast around mid-grey (plus the renderer's sensor noise).
  f.gray.convertTo(f.gray, CV_8U, 0.12, 128.0 * 0.88);
}
void flicker(vn::Frame& f, int k) {
  // Mains flicker beating with the frame rate plus auto-exposure steps every 20 frames.
  const double gain =
      1.0 + 0.25 * std::sin(2.0 * 3.14159265 * 0.37 * k) + ((k / 20) % 2 ? 0.2 : -0.1);
  f.gray.convertTo(f.gray, CV_8U, gain, 0.0);
}

const std::vector<Sequence>& suite() {
  static const std::vector<Sequence> s = {
      {"hover_1m",
       [](auto& o) {
         o.trajectory = "hover";
         o.height_m = 1.0;
       },
       {}},
      {"run_1m_1ms",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 1.0;
         o.speed_m_s = 1.0;
       },
       {}},
      {"run_1m_3ms",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 1.0;
         o.speed_m_s = 3.0;
       },
       {}},
      {"run_5m_1ms",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 5.0;
         o.speed_m_s = 1.0;
       },
       {}},
      {"run_5m_3ms",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 5.0;
         o.speed_m_s = 3.0;
       },
       {}},
      {"yaw_spin_2rads",
       [](auto& o) {
         o.trajectory = "yaw_spin";
         o.height_m = 1.5;
         o.yaw_rate_rad_s = 2.0;
       },
       {}},
      {"aggressive",
       [](auto& o) {
         o.trajectory = "aggressive";
         o.height_m = 1.5;
         o.speed_m_s = 2.0;
         o.yaw_rate_rad_s = 1.0;
       },
       {}},
      {"low_texture",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 1.5;
         o.speed_m_s = 1.0;
       },
       low_contrast},
      {"motion_blur",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 1.0;
         o.speed_m_s = 2.0;
         o.render.motion_blur_samples = 8;
         o.render.exposure_s = 0.02;
       },
       {}},
      {"lighting_flicker",
       [](auto& o) {
         o.trajectory = "straight";
         o.height_m = 1.5;
         o.speed_m_s = 1.0;
       },
       flicker},
  };
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  cv::setNumThreads(1);
  for (const auto& seq : suite()) {
    benchmark::RegisterBenchmark(seq.name.c_str(),
                                 [&seq](benchmark::State& st) { run_sequence(st, seq); })
        ->Iterations(1)
        ->Unit(benchmark::kMillisecond);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  std::printf("\n%-18s | %-33s | %-33s | %s\n", "sequence", "ours: rate rad/s  vel m/s  valid",
              "reference: rate rad/s  vel m/s  valid", "vel ref/ours");
  bool all_half = true;
  for (const auto& r : g_results) {
    const double ratio = r.ref.vel_rms() / r.ours.vel_rms();
    // A sequence where the reference has no valid output at all counts as a win only if ours has.
    const bool half = std::isnan(r.ref.vel_rms()) ? r.ours.valid > 0 : ratio >= 2.0;
    all_half = all_half && half;
    std::printf(
        "%-18s |   %8.4f  %8.4f  %5.1f%%      |   %8.4f  %8.4f  %5.1f%%            | %6.2fx %s\n",
        r.name.c_str(), r.ours.rate_rms(), r.ours.vel_rms(), 100.0 * r.ours.valid_fraction(),
        r.ref.rate_rms(), r.ref.vel_rms(), 100.0 * r.ref.valid_fraction(), ratio,
        half ? "" : "(< 2x)");
  }
  for (const auto& r : g_results) {
    if (r.name == "run_1m_1ms") {
      std::printf("\ntarget: velocity RMS < 0.1 m/s at 1 m, 1 m/s: %.4f m/s %s\n", r.ours.vel_rms(),
                  r.ours.vel_rms() < 0.1 ? "(met)" : "(NOT met)");
    }
  }
  std::printf("target: ours <= half the reference's velocity RMS on every sequence: %s\n",
              all_half ? "met" : "NOT met");
  benchmark::Shutdown();
  return 0;
}
