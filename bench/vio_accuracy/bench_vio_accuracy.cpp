// VIO evaluation suite (issue 11 item 2): simulated sequences (images + IMU with noise, bias,
// a camera-IMU time offset and motion blur) streamed through vio::VioEngine, scored against the
// simulator's truth. Per sequence and seed: ATE RMSE after position+yaw (4-DOF) alignment, ATE
// as % of the path, RPE at 8/16/24/32/40 m (DESIGN §9), the hover test's final error, fraction
// of frames converged, resets, and the real-time factor (engine CPU time / sequence time, one
// thread: CLOCK_THREAD_CPUTIME_ID around add_imu/add_range/add_frame only, OpenCV single
// threaded). Baseline in the same process: IMU-only dead reckoning from the true initial state
// on the same IMU samples, scored the same way ("VIO/IMU" ratio).
//
//   bench_vio_accuracy [--seeds 3] [--sequences a,b,c,d_fwd,d_down] [--width 640 --height 480]
//                      [--camera-hz 20] [--imu-hz 200] [--quick]
//                      [--trajectories /work/shared/data/trajectories] [--benchmark_filter=...]
//
// Sequences:
//   a       room-scale flight along a real drone path (euroc_V1_01_easy.txt from --trajectories,
//           default <repo>/../shared/data/trajectories; figure8 if absent), forward camera, room
//   b       corridor_run (60 m) in a 3 m × 2.5 m × 80 m corridor, forward camera
//   b_dash  (not in the default list; a diagnostic) the same corridor and weave flown as
//           corridor_dash: up to speed at a multirotor's 1 m/s², cruise, brake
//   b_range (not in the default list; a diagnostic) b with a downward rangefinder over the
//           corridor's floor: what a height measurement adds to the slow ramp's scale
//   c       survey: downward camera + rangefinder over the floor, height sweeping 1–5 m
//   d_fwd   hover_square (take off to 3 m, hover 60 s ±2.5 cm, 10 m square, hover 50 s),
//           forward camera in a room whose front wall is 6 m ahead of the hover point
//   d_down  the same flight, downward camera + rangefinder
// Frames are rendered and fed one at a time (never held: 640×480×20 Hz×160 s would be ~1 GB).
#include <benchmark/benchmark.h>
#include <time.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <opencv2/core/utility.hpp>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <unordered_map>
#include <vector>

#include "app/replay.hpp"
#include "core/time.hpp"
#include "sim/calibration.hpp"
#include "sim/simulator.hpp"
#include "vio/engine.hpp"

#ifndef VN_SOURCE_DIR
#define VN_SOURCE_DIR "."
#endif

namespace {

using vn::Iso3;
using vn::Mat3;
using vn::Vec3;
using vn::app::StampedPose;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr std::array<double, 5> kRpeSegments_m{8.0, 16.0, 24.0, 32.0, 40.0};

struct BenchOptions {
  int seeds{3};                                 // seeds per sequence (1, 2, ...)
  std::string sequences{"a,b,c,d_fwd,d_down"};  // which sequences, comma separated
  int width{640};                               // image width [px]; intrinsics scale with it
  int height{480};                              // image height [px]
  double camera_hz{20.0};                       // camera rate [Hz]
  double imu_hz{200.0};                         // IMU rate [Hz]
  bool quick{false};           // 1 seed, every sequence cut to 40 s (smoke test, not the table)
  double max_duration_s{0.0};  // every sequence cut to this (tuning experiments), 0 = full
  double start_at_s{0.0};      // the engine joins this far in (an in-motion start), 0 = at start
  std::string trajectories{std::string(VN_SOURCE_DIR) + "/../shared/data/trajectories"};
  std::string trace;           // per-frame CSV of engine vs truth (diagnosis), "" = none
  int max_clones{0};           // engine window override (tuning experiments), 0 = engine default
  int clone_every{0};          // engine clone spacing override, 0 = engine default
  double pixel_noise_px{0.0};  // engine feature sigma override [px], 0 = engine default
  double zupt_quantile{-1.0};  // engine ZUPT image-test quantile override, < 0 = engine default
  double zupt_sigma{-1.0};     // engine ZUPT velocity sigma [m/s], < 0 = engine default
  double engine_accel_walk{-1.0};  // engine's accel bias walk [m/s^3/sqrt(Hz)], < 0 = default
  double engine_ba_sigma{-1.0};    // engine's initial accel bias std [m/s^2], < 0 = default
  int zupt_span{0};                // engine ZUPT image-test span override [frames], 0 = default
  double still_bg_sigma{0.0};      // engine gyro-bias std after a still init override, 0 = default
  double init_window_s{0.0};       // engine init IMU window override [s], 0 = default
  double bias_rot{-1.0};  // engine ZUPT bias-rotation allowance [sigmas] override, < 0 = default
  double zupt_max_gyro{0.0};  // engine ZUPT gyro gate override [rad/s], 0 = default
  int rate_update{-1};        // engine still-image gyro-bias update on (1) / off (0), < 0 = default
  double rate_trans_px{0.0};  // engine rate-update translation allowance override [px], 0 = default
  int zupt_release{-1};       // drop pre-still clones when a still spell ends: 1 / 0, < 0 = default
  int zupt{-1};               // engine's zero-velocity updates 1 / 0, < 0 = default
  int clahe{-1};              // front end's CLAHE on low-contrast images 1 / 0, < 0 = default
  int affine{-1};             // front end's affine alignment to each track's first look 1 / 0
  int affine_half{-1};        // its template half-side [px], < 0 = default
  int affine_iterations{-1};  // its Gauss-Newton step cap, < 0 = default
  double affine_eps{-1.0};    // its convergence step [px], < 0 = default
  double unresolved{-1.0};    // engine's unresolved-baseline sigmas (0 = off), < 0 = default
  double unresolved_cap{-1.0};  // its noise cap in pixel sigmas, < 0 = default
  int fej{-1};                  // first-estimate Jacobians on (1) / off (0), < 0 = default
  int floor_tracks{-1};         // a forward camera's floor tracks on (1) / off (0), < 0 = default
  int update_iterations{0};     // engine feature-update iterations override, 0 = default
  int dynamic_init{-1};  // engine in-motion solve on (1) / off (0: v = 0 guess), < 0 = default
  double dynamic_init_patience_s{-1.0};  // engine in-motion solve retry time [s], < 0 = default
  std::string tracks{"klt"};       // what the filter sees: klt (the front end) | truth (diagnosis)
  double truth_noise_px{0.0};      // truth tracks: white pixel noise added per observation [px]
  bool track_stats{false};         // measure the front end's tracks against the truth, by age
  double track_stats_from_s{0.0};  // those statistics skip the first seconds (e.g. a climb)
  double imu_noise_scale{1.0};  // simulated IMU noise densities and bias walks × this (diagnosis)
  double imu_bias_scale{1.0};   // simulated IMU initial biases × this (diagnosis)
  double imu_walk_scale{1.0};   // simulated IMU bias walks only × this (diagnosis)
};

struct Sequence {
  std::string id;
  std::string description;
  bool hover_test{false};  // report the final error (the vehicle ends where it hovered first)
  bool range{false};       // feed the rangefinder
  std::function<void(vn::sim::SimOptions&)> setup;
};

struct RunResult {
  std::string id;
  uint64_t seed{0};
  std::string error;  // non-empty: the run could not be made (message names why)
  double duration_s{0.0};
  double path_m{0.0};
  int frames{0};
  int outputs{0};
  double ate_m{kNaN};
  double ate_max_m{kNaN};
  double ate_percent{kNaN};
  std::array<vn::app::RpeResult, kRpeSegments_m.size()> rpe{};
  double final_m{kNaN};  // first-pose (position+yaw) aligned end error
  double converged_fraction{0.0};
  int resets{0};
  bool failed_state{false};
  double rtf{kNaN};
  double imu_only_ate_m{kNaN};
  std::string track_stats;  // --track-stats: the front end's error by track age
  [[nodiscard]] bool diverged() const {
    return resets > 0 || failed_state || !(ate_max_m < 2.0) || outputs == 0;
  }
};

std::vector<RunResult> g_results;
std::vector<std::string> g_notes;

// Ground truth for the front end's tracks (diagnosis). A track's landmark is where the ray of
// its first observation meets the scene from the true camera pose; each later observation is
// compared with that landmark's true projection. The error at age k is therefore relative to
// the first observation: white noise of sigma s gives sqrt(2)·s at every age, drift grows.
class TrackTruth {
 public:
  static constexpr int kMaxAge = 1200;

  TrackTruth(const vn::sim::Simulator& sim, double focal_px, double noise_px, double from_s,
             uint64_t seed)
      : sim_(sim),
        focal_px_(focal_px),
        noise_px_(noise_px),
        from_ns_(vn::s_to_ns(from_s)),
        sim_camera_(sim.camera()),
        rng_(seed) {}

  // Measures `tracked` (and replaces it by the truth when `replace`); observations whose
  // landmark the ray cast misses are dropped from a replaced frame.
  void process(vn::vio::TrackedFrame& tracked, bool replace) {
    const Iso3 T_world_cam = sim_.T_world_cam_at(tracked.t_cam_ns);
    const Iso3 T_cam_world = T_world_cam.inverse();
    std::unordered_map<uint64_t, Landmark> next;
    std::vector<vn::vio::FeatureObservation> kept;
    std::normal_distribution<double> noise(0.0, noise_px_ / focal_px_);
    const bool counted = tracked.t_cam_ns - sim_.start_ns() >= from_ns_;
    if (counted) {
      affine_refined_ += tracked.affine_refined;
      affine_reanchored_ += tracked.affine_reanchored;
    }
    for (auto& f : tracked.features) {
      if (const auto ray = sim_camera_.unproject(f.px)) {
        model_sq_ += ((ray->head<2>() - f.xy_norm) * focal_px_).squaredNorm();
        ++model_n_;
      }
      auto it = landmarks_.find(f.id);
      Landmark lm;
      if (it == landmarks_.end()) {
        const Vec3 dir =
            T_world_cam.linear() * Vec3(f.xy_norm.x(), f.xy_norm.y(), 1.0).normalized();
        const auto hit = sim_.scene().intersect(T_world_cam.translation(), dir);
        if (!hit) continue;
        lm.p_world = hit->p_world;
        lm.first_xy = f.xy_norm;
        lm.first_depth_m = (T_cam_world * hit->p_world).z();
      } else {
        lm = it->second;
      }
      const Vec3 p_cam = T_cam_world * lm.p_world;
      if (!(p_cam.z() > 0.05)) continue;
      const vn::Vec2 ideal(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z());
      const int age = f.track_length - 1;
      if (counted && age >= 1 && age <= kMaxAge) {
        const vn::Vec2 e_px = (f.xy_norm - ideal) * focal_px_;
        const vn::Vec2 flow = ideal - lm.first_xy;
        Bucket& b = by_age_[static_cast<size_t>(age)];
        b.sq += e_px.squaredNorm();
        b.mean += e_px;
        if (flow.norm() * focal_px_ > 1.0) {
          const vn::Vec2 u = flow.normalized();
          const double along = e_px.dot(u);
          const double perp = u.x() * e_px.y() - u.y() * e_px.x();
          b.along += along;
          b.sq_along += along * along;
          b.sq_perp += perp * perp;
          ++b.n_flow;
        }
        ++b.n;
        const double zoom = std::abs(std::log(lm.first_depth_m / p_cam.z()));
        size_t zb = 0;
        while (zb + 1 < kZoomEdges.size() && zoom >= kZoomEdges[zb + 1]) ++zb;
        by_zoom_[zb].sq += e_px.squaredNorm();
        ++by_zoom_[zb].n;
      }
      next[f.id] = lm;
      if (replace) {
        f.xy_norm = ideal + vn::Vec2(noise(rng_), noise(rng_));
        kept.push_back(f);
      }
    }
    landmarks_ = std::move(next);
    if (replace) tracked.features = std::move(kept);
  }

  // The report [px]: undistortion check, RMS by depth change, and for a few ages the RMS, mean,
  // and the parts along / across the track's flow since its first observation.
  [[nodiscard]] std::string summary() const {
    std::string out;
    if (model_n_ > 0) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "\n   engine vs simulator undistortion: rms %.4f px (n %d)",
                    std::sqrt(model_sq_ / model_n_), model_n_);
      out += buf;
    }
    {
      char buf[96];
      std::snprintf(buf, sizeof buf, "\n   affine alignment: %ld refined, %ld re-anchored",
                    affine_refined_, affine_reanchored_);
      out += buf;
    }
    for (size_t i = 0; i < kZoomEdges.size(); ++i) {
      if (by_zoom_[i].n == 0) continue;
      char buf[96];
      std::snprintf(buf, sizeof buf, "\n   |ln zoom| >= %.2f: rms %.3f n %d", kZoomEdges[i],
                    std::sqrt(by_zoom_[i].sq / by_zoom_[i].n), by_zoom_[i].n);
      out += buf;
    }
    for (int age : {1, 2, 4, 8, 12, 16, 20, 30, 40, 80, 160, 320, 640, 1000}) {
      const Bucket& b = by_age_[static_cast<size_t>(age)];
      if (b.n == 0) continue;
      char buf[128];
      const double nf = std::max(1, b.n_flow);
      std::snprintf(
          buf, sizeof buf,
          "\n   age %2d: rms %.3f mean (%+.3f,%+.3f) along %+.3f rms %.3f perp rms %.3f n %d", age,
          std::sqrt(b.sq / b.n), b.mean.x() / b.n, b.mean.y() / b.n, b.along / nf,
          std::sqrt(b.sq_along / nf), std::sqrt(b.sq_perp / nf), b.n);
      out += buf;
    }
    return out;
  }

 private:
  long affine_refined_{0};     // tracks the front end moved onto their first look
  long affine_reanchored_{0};  // tracks whose look it re-took
  struct Landmark {
    Vec3 p_world{Vec3::Zero()};
    vn::Vec2 first_xy{vn::Vec2::Zero()};
    double first_depth_m{1.0};
  };
  struct Bucket {
    double sq{0.0};
    vn::Vec2 mean{vn::Vec2::Zero()};
    double along{0.0};
    double sq_along{0.0};
    double sq_perp{0.0};
    int n{0};
    int n_flow{0};
  };
  const vn::sim::Simulator& sim_;
  double focal_px_;
  double noise_px_;
  int64_t from_ns_;  // statistics count observations from this far into the sequence on
  vn::sim::CameraModel sim_camera_;  // the simulator's lens, to check the engine's undistortion
  std::mt19937_64 rng_;
  std::unordered_map<uint64_t, Landmark> landmarks_;
  std::array<Bucket, kMaxAge + 1> by_age_{};
  double model_sq_{0.0};
  int model_n_{0};
  static constexpr std::array<double, 6> kZoomEdges{0.0, 0.02, 0.05, 0.1, 0.2, 0.4};
  std::array<Bucket, kZoomEdges.size()> by_zoom_{};
};

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double yaw_of(const Mat3& r) {
  return std::atan2(r(1, 0), r(0, 0));
}

// Strapdown integration of raw IMU samples (no bias knowledge) from a known initial state.
class DeadReckoning {
 public:
  DeadReckoning(const Iso3& T_world_body, const Vec3& v_world, int64_t t_ns)
      : r_(T_world_body.linear()), p_(T_world_body.translation()), v_(v_world), t_ns_(t_ns) {}
  void add(const vn::ImuSample& s) {
    if (s.t_sample_ns <= t_ns_) return;
    const double dt = vn::ns_to_s(s.t_sample_ns - t_ns_);
    const Vec3 a_world = r_ * s.accel_m_s2 + vn::sim::kGravityWorld;
    p_ += v_ * dt + 0.5 * a_world * dt * dt;
    v_ += a_world * dt;
    r_ = r_ * vn::exp_so3(s.gyro_rad_s * dt);
    t_ns_ = s.t_sample_ns;
  }
  [[nodiscard]] StampedPose pose() const {
    Iso3 t = Iso3::Identity();
    t.linear() = r_;
    t.translation() = p_;
    return {t_ns_, t};
  }

 private:
  Mat3 r_;
  Vec3 p_;
  Vec3 v_;
  int64_t t_ns_;
};

std::vector<Sequence> make_suite(const BenchOptions& bo) {
  using vn::sim::SimOptions;
  const std::filesystem::path euroc =
      std::filesystem::path(bo.trajectories) / "euroc_V1_01_easy.txt";
  const bool have_euroc = std::filesystem::exists(euroc);
  if (!have_euroc) {
    g_notes.push_back("a: " + euroc.string() +
                      " not found: sequence a flies the built-in figure8 instead of the real path");
  }
  auto forward_room = [](SimOptions& o) {
    o.T_body_cam = vn::sim::forward_T_body_cam();
    o.scene.kind = "room";
  };
  std::vector<Sequence> s;
  s.push_back({"a",
               have_euroc ? "room, forward camera, EuRoC V1_01 path" : "room, forward, figure8",
               false, false, [=](SimOptions& o) {
                 forward_room(o);
                 if (have_euroc) {
                   o.trajectory = "file:" + euroc.string();
                   o.duration_s = 3600.0;  // clipped to the file (145 s)
                 } else {
                   o.trajectory = "figure8";
                   o.speed_m_s = 1.0;
                   o.duration_s = 120.0;
                 }
                 o.height_m = 1.4;
               }});
  // The corridor flights differ only in how the 60 m are flown.
  auto corridor = [](const char* trajectory) {
    return [trajectory](SimOptions& o) {
      o.T_body_cam = vn::sim::forward_T_body_cam();
      o.scene.kind = "corridor";
      o.trajectory = trajectory;
      o.height_m = 1.3;
      o.speed_m_s = 1.5;
      vn::sim::TrajectoryParams p;
      p.speed_m_s = o.speed_m_s;
      o.duration_s = vn::sim::builtin_trajectory_end_s(o.trajectory, p);
    };
  };
  s.push_back({"b", "corridor 3x2.5x80 m, forward camera, 60 m run", false, false,
               corridor("corridor_run")});
  s.push_back({"b_dash", "corridor as b, run at a multirotor's 1 m/s2 (diagnostic)", false, false,
               corridor("corridor_dash")});
  s.push_back({"b_range", "corridor as b, plus a downward rangefinder (diagnostic)", false, true,
               corridor("corridor_run")});
  s.push_back(
      {"c", "floor, downward camera + range, figure8 at 1-5 m", false, true, [](SimOptions& o) {
         o.trajectory = "survey";
         o.height_m = 3.0;
         o.speed_m_s = 1.5;
         o.duration_s = 90.0;
       }});
  auto hover = [](SimOptions& o) {
    o.trajectory = "hover_square";
    o.height_m = 3.0;
    o.speed_m_s = 2.0;
    vn::sim::TrajectoryParams p;
    p.height_m = o.height_m;
    p.speed_m_s = o.speed_m_s;
    o.duration_s = vn::sim::builtin_trajectory_end_s(o.trajectory, p);
  };
  s.push_back({"d_fwd", "hover test, forward camera, room (wall 6 m ahead)", true, false,
               [=](SimOptions& o) {
                 hover(o);
                 forward_room(o);
                 o.scene.room_min_x_m = -16.0;
                 o.scene.room_min_y_m = -7.0;
                 o.scene.room_max_y_m = 7.0;
               }});
  s.push_back({"d_down", "hover test, downward camera + range", true, true,
               [=](SimOptions& o) { hover(o); }});
  return s;
}

RunResult run_one(const BenchOptions& bo, const Sequence& seq, uint64_t seed) {
  RunResult res;
  res.id = seq.id;
  res.seed = seed;
  vn::sim::SimOptions o;
  o.seed = seed;
  o.camera.width = bo.width;
  o.camera.height = bo.height;
  o.camera.fx = o.camera.fy = 400.0 * bo.width / 640.0;
  o.camera.cx = 0.5 * (bo.width - 1);
  o.camera.cy = 0.5 * (bo.height - 1);
  o.camera_fps = bo.camera_hz;
  o.imu_rate_hz = bo.imu_hz;
  // A few ms of camera-IMU offset (the engine is given the calibrated value), different biases
  // per seed, sensor noise and a 6 ms exposure rendered as 3 sub-frames of motion blur.
  o.timeshift_cam_imu_s = 0.002 + 0.002 * static_cast<double>(seed % 3);
  const double k = 1.0 + 0.5 * static_cast<double>((seed - 1) % 3);
  const double sign = seed % 2 == 0 ? -1.0 : 1.0;
  o.imu.gyro_bias_initial = sign * k * Vec3(0.003, -0.002, 0.001);
  o.imu.accel_bias_initial = sign * k * Vec3(0.05, -0.04, 0.03);
  o.imu.gyro_bias_initial *= bo.imu_bias_scale;
  o.imu.accel_bias_initial *= bo.imu_bias_scale;
  o.imu.gyro_noise_density *= bo.imu_noise_scale;
  o.imu.gyro_random_walk *= bo.imu_noise_scale;
  o.imu.accel_noise_density *= bo.imu_noise_scale;
  o.imu.accel_random_walk *= bo.imu_noise_scale;
  o.imu.gyro_random_walk *= bo.imu_walk_scale;
  o.imu.accel_random_walk *= bo.imu_walk_scale;
  o.render.image_noise_std = 2.0;
  o.render.motion_blur_samples = 3;
  o.render.exposure_s = 0.006;
  seq.setup(o);
  if (bo.quick) o.duration_s = std::min(o.duration_s, 40.0);
  if (bo.max_duration_s > 0.0) o.duration_s = std::min(o.duration_s, bo.max_duration_s);
  auto sim = vn::sim::Simulator::create(o);
  if (!sim) {
    res.error = sim.error().message;
    return res;
  }
  const vn::CameraCalibration calib = vn::sim::calibration_of(o);
  vn::vio::VioOptions vio_options;
  if (bo.max_clones > 0) vio_options.filter.max_clones = bo.max_clones;
  if (bo.clone_every > 0) vio_options.filter.clone_every_frames = bo.clone_every;
  if (bo.pixel_noise_px > 0.0) vio_options.filter.pixel_noise_px = bo.pixel_noise_px;
  if (bo.zupt_quantile >= 0.0) vio_options.filter.zupt_span_quantile = bo.zupt_quantile;
  if (bo.zupt_sigma > 0.0) vio_options.filter.zupt_velocity_sigma_m_s = bo.zupt_sigma;
  if (bo.engine_accel_walk >= 0.0) vio_options.filter.accel_random_walk = bo.engine_accel_walk;
  if (bo.engine_ba_sigma >= 0.0) vio_options.filter.init_accel_bias_sigma_m_s2 = bo.engine_ba_sigma;
  if (bo.zupt_span > 0) vio_options.filter.zupt_span_frames = bo.zupt_span;
  if (bo.init_window_s > 0.0) vio_options.filter.init_window_s = bo.init_window_s;
  if (bo.bias_rot >= 0.0) vio_options.filter.zupt_bias_rotation_sigmas = bo.bias_rot;
  if (bo.zupt_max_gyro > 0.0) vio_options.filter.zupt_max_gyro_rad_s = bo.zupt_max_gyro;
  if (bo.rate_update >= 0) vio_options.filter.rate_update = bo.rate_update != 0;
  if (bo.rate_trans_px > 0.0) vio_options.filter.rate_update_translation_px = bo.rate_trans_px;
  if (bo.still_bg_sigma > 0.0) {
    vio_options.filter.init_still_gyro_bias_sigma_rad_s = bo.still_bg_sigma;
  }
  if (bo.zupt_release >= 0) vio_options.filter.zupt_release_clones = bo.zupt_release != 0;
  if (bo.zupt >= 0) vio_options.filter.zupt = bo.zupt != 0;
  if (bo.clahe >= 0) vio_options.tracker.use_clahe = bo.clahe != 0;
  if (bo.affine >= 0) vio_options.tracker.affine_refine = bo.affine != 0;
  if (bo.affine_half > 0) vio_options.tracker.affine_half_px = bo.affine_half;
  if (bo.affine_iterations > 0) vio_options.tracker.affine_max_iterations = bo.affine_iterations;
  if (bo.affine_eps > 0.0) vio_options.tracker.affine_epsilon_px = bo.affine_eps;
  if (bo.fej >= 0) vio_options.filter.first_estimate_jacobians = bo.fej != 0;
  if (bo.floor_tracks >= 0) vio_options.filter.ground_plane_tracks = bo.floor_tracks != 0;
  if (bo.update_iterations > 0) vio_options.filter.update_iterations = bo.update_iterations;
  if (bo.unresolved >= 0.0) vio_options.filter.unresolved_baseline_sigmas = bo.unresolved;
  if (bo.unresolved_cap >= 0.0) {
    vio_options.filter.unresolved_baseline_max_noise_sigmas = bo.unresolved_cap;
  }
  if (bo.dynamic_init >= 0) vio_options.filter.dynamic_init_solve = bo.dynamic_init != 0;
  if (bo.dynamic_init_patience_s >= 0.0) {
    vio_options.filter.dynamic_init_patience_s = bo.dynamic_init_patience_s;
  }
  auto engine = vn::vio::VioEngine::create(vio_options, calib);
  if (!engine) {
    res.error = engine.error().message;
    return res;
  }
  const bool replace_tracks = bo.tracks == "truth";
  std::optional<TrackTruth> truth_tracks;
  if (replace_tracks || bo.track_stats)
    truth_tracks.emplace(*sim, o.camera.fx, bo.truth_noise_px, bo.track_stats_from_s, seed);
  const int64_t shift_ns = vn::s_to_ns(o.timeshift_cam_imu_s);
  const int64_t imu_period_ns = vn::s_to_ns(1.0 / o.imu_rate_hz);
  std::ofstream trace;
  std::string last_init_error;  // the engine's last in-motion refusal (printed with --trace)
  if (!bo.trace.empty()) {
    const std::string path = bo.trace + "_" + seq.id + "_seed" + std::to_string(seed) + ".csv";
    trace.open(path);
    trace << "t_s,px,py,pz,vx,vy,vz,ex,ey,ez,evx,evy,evz,feat,used,rej,upd,zupt,"
             "chi2,starved,state,resets,bgx,bgy,bgz,bax,bay,baz,tbgx,tbgy,tbgz,tbax,tbay,tbaz,"
             "still,zref,svx,svy,svz,sbax,sbay,sbaz,syaw,tiltx,tilty,yawerr,dvux,dvuy,dvuz,aerrx,"
             "aerry,aerrz,stiltx,stilty\n";
  }
  vn::sim::ImuTruthSample last_truth_imu;
  // The engine (and the baseline) may join late: everything before is drained unseen.
  const int64_t join_ns = sim->start_ns() + vn::s_to_ns(bo.start_at_s);
  const auto truth0 = sim->truth_at(join_ns);
  DeadReckoning dr(truth0.T_world_body, truth0.v_world_m_s, join_ns);
  std::vector<StampedPose> est;
  std::vector<StampedPose> gt;
  std::vector<StampedPose> imu_only;
  std::vector<StampedPose> imu_only_gt;
  int converged = 0;
  double cpu_s = 0.0;
  int64_t first_ns = -1;
  int64_t last_ns = -1;
  while (auto sf = sim->next_frame()) {  // rendering is not timed
    const int64_t t_imu = sf->frame.t_exposure_ns + shift_ns;
    if (t_imu < join_ns) {
      (void)sim->imu_truth_until(t_imu + imu_period_ns);
      if (seq.range) (void)sim->range_until(t_imu);
      continue;
    }
    ++res.frames;
    if (first_ns < 0) first_ns = sf->frame.t_exposure_ns;
    last_ns = sf->frame.t_exposure_ns;
    // What a driver would have delivered by the time the frame arrives: IMU a sample past the
    // frame's IMU time, range up to it.
    std::vector<vn::ImuSample> imu;
    for (const auto& ts : sim->imu_truth_until(t_imu + imu_period_ns)) {
      imu.push_back(ts.sample);
      last_truth_imu = ts;
    }
    const auto range = seq.range ? sim->range_until(t_imu) : std::vector<vn::RangeReading>{};
    const double c0 = thread_cpu_s();
    double truth_cpu_s = 0.0;  // the truth tracks' ray casts are not the engine's time
    for (const auto& s : imu) engine->add_imu(s);
    for (const auto& r : range) engine->add_range(r);
    const auto out = truth_tracks ? engine->add_frame(sf->frame,
                                                      [&](vn::vio::TrackedFrame& tf) {
                                                        const double t0 = thread_cpu_s();
                                                        truth_tracks->process(tf, replace_tracks);
                                                        truth_cpu_s += thread_cpu_s() - t0;
                                                      })
                                  : engine->add_frame(sf->frame);
    cpu_s += thread_cpu_s() - c0 - truth_cpu_s;
    if (trace.is_open() && engine->last_init_error() != last_init_error) {
      last_init_error = engine->last_init_error();
      std::fprintf(stderr, "%.2f s: in-motion solve: %s\n", vn::ns_to_s(t_imu - sim->start_ns()),
                   last_init_error.empty() ? "(solved)" : last_init_error.c_str());
    }
    for (const auto& s : imu) dr.add(s);
    if (trace.is_open()) {
      const auto tr = sim->truth_at(t_imu);
      const auto& st = engine->filter().stats();
      const Vec3 p = tr.T_world_body.translation();
      const Vec3 ep = out ? Vec3(out->T_world_body.translation()) : Vec3::Zero();
      const Vec3 ev = out ? out->v_world_m_s : Vec3::Zero();
      const Vec3 bg = out ? out->gyro_bias_rad_s : Vec3::Zero();
      const Vec3 ba = out ? out->accel_bias_m_s2 : Vec3::Zero();
      // Filter sigmas (velocity, accel bias, yaw, tilt): is the error within what the filter
      // admits?
      const auto& P = engine->filter().covariance();
      auto sigma = [&](int i) { return P.rows() > i ? std::sqrt(std::max(P(i, i), 0.0)) : 0.0; };
      // World-frame attitude error (x, y: tilt; z: yaw) and this frame's feature-update dv
      // (features_used is reset every frame and set only when an update ran).
      const Vec3 dth =
          out ? vn::log_so3(out->T_world_body.rotation() * tr.T_world_body.rotation().transpose())
              : Vec3::Zero();
      const Vec3 dvu = st.features_used > 0 ? st.last_update_dv_m_s : Vec3::Zero();
      // World acceleration error the engine's attitude and accel bias make of the last sample.
      const Vec3 f_meas = last_truth_imu.sample.accel_m_s2;
      const Vec3 aerr =
          out ? Vec3(out->T_world_body.rotation() * (f_meas - ba) -
                     tr.T_world_body.rotation() * (f_meas - last_truth_imu.accel_bias_m_s2))
              : Vec3::Zero();
      char line[1024];
      std::snprintf(line, sizeof line,
                    "%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%d,%d,"
                    "%d,%d,%d,%.3f,%d,%d,%d,%.5f,%.5f,%.5f,%.4f,%.4f,%.4f,%.5f,%.5f,%.5f,%.4f,%.4f,"
                    "%.4f,%d,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.5f,"
                    "%.6f,%.6f,%.6f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.6f,%.6f\n",
                    vn::ns_to_s(t_imu - sim->start_ns()), p.x(), p.y(), p.z(), tr.v_world_m_s.x(),
                    tr.v_world_m_s.y(), tr.v_world_m_s.z(), ep.x(), ep.y(), ep.z(), ev.x(), ev.y(),
                    ev.z(), out ? out->feature_count : 0, st.features_used, st.features_rejected,
                    st.feature_updates, st.zupt_updates, st.last_chi2_ratio,
                    engine->filter().starved_frames(), out ? static_cast<int>(out->state) : -1,
                    engine->reset_counter(), bg.x(), bg.y(), bg.z(), ba.x(), ba.y(), ba.z(),
                    last_truth_imu.gyro_bias_rad_s.x(), last_truth_imu.gyro_bias_rad_s.y(),
                    last_truth_imu.gyro_bias_rad_s.z(), last_truth_imu.accel_bias_m_s2.x(),
                    last_truth_imu.accel_bias_m_s2.y(), last_truth_imu.accel_bias_m_s2.z(),
                    out && out->image_still ? 1 : 0, static_cast<int>(st.zupt_refused),
                    sigma(vn::vio::kVel), sigma(vn::vio::kVel + 1), sigma(vn::vio::kVel + 2),
                    sigma(vn::vio::kBa), sigma(vn::vio::kBa + 1), sigma(vn::vio::kBa + 2),
                    sigma(vn::vio::kTheta + 2), dth.x(), dth.y(), dth.z(), dvu.x(), dvu.y(),
                    dvu.z(), aerr.x(), aerr.y(), aerr.z(), sigma(vn::vio::kTheta),
                    sigma(vn::vio::kTheta + 1));
      trace << line;
    }
    if (!out) continue;
    ++res.outputs;
    if (out->state == vn::EstimatorState::kConverged) ++converged;
    if (out->state == vn::EstimatorState::kFailed) res.failed_state = true;
    if (!out->T_world_body.matrix().allFinite()) {
      res.failed_state = true;
      continue;
    }
    est.push_back({out->t_ns, out->T_world_body});
    gt.push_back({out->t_ns, sim->truth_at(out->t_ns).T_world_body});
    const StampedPose b = dr.pose();
    imu_only.push_back(b);
    imu_only_gt.push_back({b.t_ns, sim->truth_at(b.t_ns).T_world_body});
  }
  if (truth_tracks) res.track_stats = truth_tracks->summary();
  res.resets = engine->reset_counter();
  res.duration_s = vn::ns_to_s(last_ns - first_ns);
  res.converged_fraction = res.frames > 0 ? static_cast<double>(converged) / res.frames : 0.0;
  res.rtf = res.duration_s > 0.0 ? cpu_s / res.duration_s : kNaN;
  for (size_t i = 1; i < gt.size(); ++i) {
    res.path_m += (gt[i].T_world_body.translation() - gt[i - 1].T_world_body.translation()).norm();
  }
  if (est.size() >= 3) {
    if (auto ate = vn::app::compute_ate_yaw(est, gt)) {
      res.ate_m = ate->rmse_m;
      res.ate_max_m = ate->max_m;
      res.ate_percent = res.path_m > 0.0 ? 100.0 * ate->rmse_m / res.path_m : kNaN;
    } else {
      res.error = "ATE: " + ate.error().message;
    }
    if (auto base = vn::app::compute_ate_yaw(imu_only, imu_only_gt)) {
      res.imu_only_ate_m = base->rmse_m;
    }
    for (size_t i = 0; i < kRpeSegments_m.size(); ++i) {
      res.rpe[i] = vn::app::compute_rpe(est, gt, kRpeSegments_m[i]);
    }
    // End error with the estimate's world tied to the truth at the first output (yaw and
    // position only): the drift a pilot sees after the flight, not hidden by a global fit.
    const Iso3& e0 = est.front().T_world_body;
    const Iso3& g0 = gt.front().T_world_body;
    const Mat3 r = Eigen::AngleAxisd(yaw_of(g0.linear()) - yaw_of(e0.linear()), Vec3::UnitZ())
                       .toRotationMatrix();
    const Vec3 p_end =
        r * (est.back().T_world_body.translation() - e0.translation()) + g0.translation();
    res.final_m = (p_end - gt.back().T_world_body.translation()).norm();
  }
  return res;
}

void run_benchmark(benchmark::State& state, const BenchOptions& bo, const Sequence& seq,
                   uint64_t seed) {
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    RunResult r = run_one(bo, seq, seed);
    if (!r.error.empty() && r.outputs == 0) {
      state.SkipWithError(r.error.c_str());
    }
    state.counters["ate_m"] = r.ate_m;
    state.counters["rtf"] = r.rtf;
    state.counters["vio/imu"] = r.ate_m / r.imu_only_ate_m;
    g_results.push_back(std::move(r));
  }
}

std::string num(double v, int width, int precision) {
  if (!std::isfinite(v)) return std::string(static_cast<size_t>(std::max(width, 1)) - 1, ' ') + "-";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%*.*f", width, precision, v);
  return buf;
}

void print_tables(const BenchOptions& bo, const std::vector<Sequence>& suite) {
  std::printf("\nVIO accuracy: %dx%d, camera %.0f Hz, IMU %.0f Hz, %d seed(s)%s\n", bo.width,
              bo.height, bo.camera_hz, bo.imu_hz, bo.seeds, bo.quick ? ", QUICK (40 s cap)" : "");
  for (const auto& n : g_notes) std::printf("note: %s\n", n.c_str());
  std::printf(
      "\n%-7s %4s %6s %6s %4s | %7s %6s | %6s %6s %6s %6s %6s | %7s %6s %3s %5s | %9s %8s | %s\n",
      "seq", "seed", "dur_s", "path_m", "out", "ATE_m", "ATE_%", "RPE8", "RPE16", "RPE24", "RPE32",
      "RPE40", "final_m", "conv%", "rst", "RTF", "IMUonly_m", "VIO/IMU", "diverged");
  bool any_skipped_rpe = false;
  for (const auto& r : g_results) {
    if (!r.error.empty() && r.outputs == 0) {
      std::printf("%-7s %4llu  ERROR: %s\n", r.id.c_str(), static_cast<unsigned long long>(r.seed),
                  r.error.c_str());
      continue;
    }
    std::string rpe;
    for (const auto& x : r.rpe) {
      if (x.segments == 0) any_skipped_rpe = true;
      // Appended in two steps: GCC 12 reports `" " + std::string&&` as a -Wrestrict overlap
      // (its bug 105651), which the release build shows as a warning.
      rpe += ' ';
      rpe += x.segments > 0 ? num(x.trans_rmse_m, 6, 3) : std::string("     -");
    }
    std::printf("%-7s %4llu %6.1f %6.1f %4d | %7s %6s |%s | %7s %6.1f %3d %5s | %9s %8s | %s%s\n",
                r.id.c_str(), static_cast<unsigned long long>(r.seed), r.duration_s, r.path_m,
                r.outputs, num(r.ate_m, 7, 3).c_str(), num(r.ate_percent, 6, 2).c_str(),
                rpe.c_str(), num(r.final_m, 7, 3).c_str(), 100.0 * r.converged_fraction, r.resets,
                num(r.rtf, 5, 3).c_str(), num(r.imu_only_ate_m, 9, 2).c_str(),
                num(r.ate_m / r.imu_only_ate_m, 8, 4).c_str(), r.diverged() ? "YES" : "no",
                r.error.empty() ? "" : ("  (" + r.error + ")").c_str());
  }
  for (const auto& r : g_results) {
    if (r.track_stats.empty()) continue;
    std::printf("tracks %s/seed%llu against the truth [px]:%s\n", r.id.c_str(),
                static_cast<unsigned long long>(r.seed), r.track_stats.c_str());
  }
  std::printf(
      "RPE columns: RMS translation error [m] of relative motion over that travelled "
      "distance; '-' = path shorter than the segment (skipped)%s.\n",
      any_skipped_rpe ? " — some were skipped" : "");
  std::printf(
      "final_m: end position error with the estimate tied to the truth at its first "
      "output (position+yaw); conv%%: frames with state converged; diverged: a reset, "
      "state failed, no output or an aligned error above 2 m.\n");

  // Per sequence: worst over seeds, checked against the targets.
  std::printf("\n%-7s | %-48s | %9s %9s %9s %9s | %s\n", "seq", "description", "ATE_m max",
              "ATE_% max", "final max", "RTF max", "VIO/IMU mean");
  bool all_ok = true;
  std::ostringstream targets;
  for (const auto& seq : suite) {
    double ate = 0, pct = 0, fin = 0, rtf = 0, ratio = 0;
    int n = 0;
    bool div = false;
    for (const auto& r : g_results) {
      if (r.id != seq.id) continue;
      ++n;
      ate = std::max(ate, std::isfinite(r.ate_m) ? r.ate_m : kInf);
      pct = std::max(pct, std::isfinite(r.ate_percent) ? r.ate_percent : kInf);
      fin = std::max(fin, std::isfinite(r.final_m) ? r.final_m : kInf);
      rtf = std::max(rtf, std::isfinite(r.rtf) ? r.rtf : kInf);
      ratio += r.ate_m / r.imu_only_ate_m;
      div = div || r.diverged();
    }
    if (n == 0) continue;
    std::printf("%-7s | %-48s | %9.3f %9.2f %9.3f %9.3f | %.4f\n", seq.id.c_str(),
                seq.description.c_str(), ate, pct, fin, rtf, ratio / n);
    auto check = [&](const std::string& what, bool ok) {
      all_ok = all_ok && ok;
      targets << "  " << seq.id << ": " << what << (ok ? "  met" : "  NOT met") << "\n";
    };
    if (!seq.hover_test) check("ATE <= 0.5 % of path (" + num(pct, 0, 2) + " %)", pct <= 0.5);
    if (seq.id == "a") check("ATE <= 0.10 m room-scale (" + num(ate, 0, 3) + " m)", ate <= 0.10);
    if (seq.id == "d_fwd") check("final <= 0.3 m (" + num(fin, 0, 3) + " m)", fin <= 0.3);
    if (seq.id == "d_down") check("final <= 0.10 m (" + num(fin, 0, 3) + " m)", fin <= 0.10);
    check("no divergence in any seed", !div);
    check("RTF <= 0.3 (" + num(rtf, 0, 3) + ")", rtf <= 0.3);
  }
  std::printf("\ntargets (issue 11, worst seed):\n%s", targets.str().c_str());
  std::printf("all targets: %s\n", all_ok ? "met" : "NOT met");
}

int run_suite(int argc, char** argv) {
  BenchOptions bo;
  CLI::App app{"VIO accuracy suite on simulated sequences (issue 11)"};
  app.allow_extras();  // --benchmark_* go to Google Benchmark
  app.add_option("--seeds", bo.seeds, "seeds per sequence")->check(CLI::Range(1, 100));
  app.add_option("--sequences", bo.sequences,
                 "comma-separated: a,b,c,d_fwd,d_down (d = both), b_dash, b_range");
  app.add_option("--width", bo.width, "image width [px]")->check(CLI::Range(64, 4096));
  app.add_option("--height", bo.height, "image height [px]")->check(CLI::Range(48, 4096));
  app.add_option("--camera-hz", bo.camera_hz, "camera rate [Hz]")->check(CLI::Range(1.0, 240.0));
  app.add_option("--imu-hz", bo.imu_hz, "IMU rate [Hz]")->check(CLI::Range(200.0, 1000.0));
  app.add_flag("--quick", bo.quick, "1 seed, 40 s per sequence (smoke test)");
  app.add_option("--zupt-release", bo.zupt_release,
                 "drop the clones from before a still spell when it ends: 1|0 (< 0 = default)");
  app.add_option("--zupt", bo.zupt, "engine's zero-velocity updates 1|0 (< 0 = default)");
  app.add_option("--clahe", bo.clahe,
                 "front end's contrast equalisation of low-contrast images 1|0 (< 0 = default)");
  app.add_option("--affine", bo.affine,
                 "front end's affine alignment of each track to its first look 1|0 (< 0 = "
                 "default)");
  app.add_option("--affine-half", bo.affine_half, "its template half-side [px] (< 0 = default)");
  app.add_option("--affine-iterations", bo.affine_iterations,
                 "its Gauss-Newton step cap (< 0 = default)");
  app.add_option("--affine-eps", bo.affine_eps, "its convergence step [px] (< 0 = default)");
  app.add_option(
      "--unresolved-baseline-sigmas", bo.unresolved,
      "engine: tracks on a baseline below this many sigmas claim less (noise grown; 0 off)");
  app.add_option("--unresolved-baseline-cap", bo.unresolved_cap,
                 "engine: that rule's noise cap in pixel sigmas (< 0 = default)");
  app.add_option("--fej", bo.fej, "first-estimate Jacobians 1|0 (default: the engine's)");
  app.add_option("--floor-tracks", bo.floor_tracks,
                 "a forward camera's floor tracks held to the range's floor 1|0 (default: the "
                 "engine's)");
  app.add_option("--update-iterations", bo.update_iterations,
                 "feature-update iterations (iterated EKF; 0 = the engine's default)");
  app.add_option("--dynamic-init-patience", bo.dynamic_init_patience_s,
                 "engine in-motion solves retried this long before the v = 0 fallback [s]");
  app.add_option("--dynamic-init", bo.dynamic_init,
                 "engine's in-motion solve: 1 on, 0 off (v = 0 guess) (< 0 = default)");
  app.add_option("--start-at", bo.start_at_s,
                 "the engine joins each sequence this many seconds in: an in-motion start "
                 "(not the table)")
      ->check(CLI::Range(0.0, 1e4));
  app.add_option("--max-duration", bo.max_duration_s,
                 "cut every sequence to this many seconds (0 = full; not the table)");
  app.add_option("--tracks", bo.tracks,
                 "what the filter sees: klt (the front end) | truth (true projections of each "
                 "track's landmark, diagnosis)")
      ->check(CLI::IsMember({"klt", "truth"}));
  app.add_option("--truth-noise", bo.truth_noise_px,
                 "--tracks truth: white pixel noise per observation [px]")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--imu-noise-scale", bo.imu_noise_scale,
                 "scale the simulated IMU's noise densities and bias walks (diagnosis; the engine "
                 "keeps its own noise model)")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--imu-walk-scale", bo.imu_walk_scale,
                 "scale only the simulated IMU's bias random walks (diagnosis; the engine keeps "
                 "its own noise model)")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--imu-bias-scale", bo.imu_bias_scale,
                 "scale the simulated IMU's initial biases (diagnosis)")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--track-stats-from", bo.track_stats_from_s,
                 "--track-stats counts observations from this many seconds in")
      ->check(CLI::Range(0.0, 1e4));
  app.add_flag("--track-stats", bo.track_stats,
               "print the front end's track error against the truth by track age");
  app.add_option("--trajectories", bo.trajectories, "folder of real flight trajectories");
  app.add_option("--max-clones", bo.max_clones, "override the engine's window (0 = default)");
  app.add_option("--pixel-noise", bo.pixel_noise_px,
                 "override the engine's feature sigma [px] (0 = default)");
  app.add_option("--engine-accel-walk", bo.engine_accel_walk,
                 "engine's accel bias random walk [m/s^3/sqrt(Hz)] (diagnosis; < 0 = default)");
  app.add_option("--engine-ba-sigma", bo.engine_ba_sigma,
                 "engine's initial accel bias std [m/s^2] (diagnosis; < 0 = default)");
  app.add_option("--zupt-sigma", bo.zupt_sigma,
                 "engine's zero-velocity update sigma [m/s] (< 0 = default)");
  app.add_option("--zupt-quantile", bo.zupt_quantile,
                 "override the engine's ZUPT image-test quantile (< 0 = default)");
  app.add_option(
      "--bias-rot", bo.bias_rot,
      "override the ZUPT image test's gyro-bias rotation allowance [sigmas] (< 0 = default)");
  app.add_option("--zupt-max-gyro", bo.zupt_max_gyro,
                 "override the ZUPT's gyro gate [rad/s] (0 = default)");
  app.add_option("--rate-update", bo.rate_update,
                 "engine's still-image gyro-bias update: 1 on, 0 off (< 0 = default)");
  app.add_option("--rate-trans", bo.rate_trans_px,
                 "override the rate update's translation allowance [px] (0 = default)");
  app.add_option("--init-window", bo.init_window_s,
                 "override the engine's init IMU window [s] (0 = default)");
  app.add_option("--still-bg-sigma", bo.still_bg_sigma,
                 "override the engine's gyro-bias std after a still init [rad/s] (0 = default)");
  app.add_option("--zupt-span", bo.zupt_span,
                 "override the engine's ZUPT image-test span [frames] (0 = default)");
  app.add_option("--clone-every", bo.clone_every,
                 "override the engine's clone spacing in frames (0 = default)");
  app.add_option("--trace", bo.trace,
                 "write a per-frame CSV (engine vs truth) to <trace>_<seq>_seed<N>.csv");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  if (bo.quick && app.count("--seeds") == 0) bo.seeds = 1;
  std::vector<std::string> rest{argv[0]};
  const std::vector<std::string> remaining = app.remaining();
  rest.insert(rest.end(), remaining.begin(), remaining.end());
  std::vector<char*> bargv;
  bargv.reserve(rest.size());
  for (auto& x : rest) bargv.push_back(x.data());
  int bargc = static_cast<int>(bargv.size());

  std::vector<std::string> wanted;
  {
    std::stringstream ss(bo.sequences);
    std::string item;
    while (std::getline(ss, item, ',')) {
      if (item == "d") {
        wanted.emplace_back("d_fwd");
        wanted.emplace_back("d_down");
      } else if (!item.empty()) {
        wanted.push_back(item);
      }
    }
  }
  const std::vector<Sequence> all = make_suite(bo);
  std::vector<Sequence> suite;
  for (const auto& w : wanted) {
    auto it = std::find_if(all.begin(), all.end(), [&](const Sequence& s) { return s.id == w; });
    if (it == all.end()) {
      std::fprintf(stderr, "--sequences: unknown '%s' (a,b,c,d,d_fwd,d_down,b_dash,b_range)\n",
                   w.c_str());
      return 2;
    }
    suite.push_back(*it);
  }
  cv::setNumThreads(1);  // the engine's CPU time is one thread's; rendering shares it
  // Keep the wall textures alive across runs (the procedural cache only holds live textures).
  std::vector<std::shared_ptr<const vn::sim::GroundTexture>> held;
  for (uint64_t i = 0; i < 6; ++i) {
    held.push_back(vn::sim::procedural_ground_texture(vn::sim::SceneOptions{}.wall_texture_seed + i,
                                                      vn::sim::SceneOptions{}.wall_detail_weight));
  }
  for (const auto& seq : suite) {
    for (int s = 1; s <= bo.seeds; ++s) {
      const std::string name = seq.id + "/seed" + std::to_string(s);
      benchmark::RegisterBenchmark(name.c_str(),
                                   [&bo, seq, s](benchmark::State& st) {
                                     run_benchmark(st, bo, seq, static_cast<uint64_t>(s));
                                   })
          ->Iterations(1)
          ->Unit(benchmark::kSecond);
    }
  }
  benchmark::Initialize(&bargc, bargv.data());
  if (benchmark::ReportUnrecognizedArguments(bargc, bargv.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  print_tables(bo, suite);
  benchmark::Shutdown();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // A failed allocation or an option type CLI11 cannot convert: a message, not a terminate().
  try {
    return run_suite(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_vio_accuracy: %s\n", e.what());
  } catch (...) {
    std::fprintf(stderr, "bench_vio_accuracy: unknown exception\n");
  }
  return 1;
}
