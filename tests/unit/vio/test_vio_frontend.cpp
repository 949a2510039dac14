// VIO front end on simulator frames: accuracy against the simulator's true flow, stable ids,
// outlier rejection, undistortion, gyro prediction, coverage and bad input.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <string>

#include "sim/calibration.hpp"
#include "sim/camera_model.hpp"
#include "sim/simulator.hpp"
#include "vio/frontend.hpp"

namespace vn::vio {
namespace {

using sim::SimOptions;
using sim::Simulator;

/// Default simulator options for `duration_s` of `trajectory`.
SimOptions short_run(const std::string& trajectory, double duration_s) {
  SimOptions o;
  o.trajectory = trajectory;
  o.duration_s = duration_s;
  return o;
}

Simulator make_sim(const SimOptions& o) {
  auto sim = Simulator::create(o);
  EXPECT_TRUE(sim) << (sim ? "" : sim.error().describe());
  return std::move(*sim);
}

/// Camera rotation between two frame stamps from the simulator's truth (what a perfect gyro
/// integration would give): d_cur = R_cur_prev · d_prev.
Mat3 true_R_cur_prev(const Simulator& sim, int64_t t_prev, int64_t t_cur) {
  return sim.T_world_cam_at(t_cur).linear().transpose() * sim.T_world_cam_at(t_prev).linear();
}

std::map<uint64_t, Vec2> by_id(const TrackedFrame& f) {
  std::map<uint64_t, Vec2> m;
  for (const auto& o : f.features) m[o.id] = o.px;
  return m;
}

struct FlowErrors {
  std::vector<double> err_px;  // |tracked displacement − true flow| per carried-over feature
  int frames{0};
  int min_features{1 << 30};
  double mean_features{0};
  int lost{0};               // tracks dropped over the run
  int ransac_outliers{0};    // of which by the epipolar check
  double mean_klt_error{0};  // mean of the frames' mean KLT residual
};

/// Runs `frames` simulator frames through a tracker and compares every carried-over feature's
/// displacement with the true flow of the ground point under its previous position.
FlowErrors measure(Simulator& sim, FeatureTracker& tracker, int frames, bool gyro) {
  FlowErrors r;
  std::map<uint64_t, Vec2> prev;
  int64_t t_prev = 0;
  double sum_features = 0;
  for (int k = 0; k < frames; ++k) {
    auto f = sim.next_frame();
    if (!f) break;
    const int64_t t = f->frame.t_exposure_ns;
    std::optional<Mat3> R;
    if (gyro && k > 0) R = true_R_cur_prev(sim, t_prev, t);
    const TrackedFrame out = tracker.track(f->frame.gray, t, R);
    for (const auto& o : out.features) {
      const auto it = prev.find(o.id);
      if (it == prev.end()) continue;
      const auto truth = sim.true_flow_at(it->second, t_prev, t);
      if (!truth) continue;
      r.err_px.push_back((o.px - it->second - *truth).norm());
    }
    if (k > 0) {
      r.min_features = std::min(r.min_features, static_cast<int>(out.features.size()));
      sum_features += static_cast<double>(out.features.size());
      r.lost += out.lost_features;
      r.ransac_outliers += out.ransac_outliers;
      r.mean_klt_error += out.mean_klt_error;
    }
    prev = by_id(out);
    t_prev = t;
    ++r.frames;
  }
  r.mean_features = r.frames > 1 ? sum_features / (r.frames - 1) : 0.0;
  r.mean_klt_error = r.frames > 1 ? r.mean_klt_error / (r.frames - 1) : 0.0;
  return r;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return v.empty() ? 0.0 : std::sqrt(s / static_cast<double>(v.size()));
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

TEST(VioFrontend, TracksMatchTheSimulatorsTrueFlow) {
  SimOptions o;
  o.trajectory = "figure8";
  o.height_m = 1.5;
  o.speed_m_s = 1.0;
  o.duration_s = 3.0;
  auto sim = make_sim(o);
  FeatureTracker tracker(TrackerOptions{}, sim::calibration_of(o));
  const FlowErrors r = measure(sim, tracker, 60, true);
  std::printf(
      "figure8 1.5 m, gyro: %zu track steps, rms %.3f px, median %.3f px, min features %d\n",
      r.err_px.size(), rms(r.err_px), median(r.err_px), r.min_features);
  ASSERT_EQ(r.frames, 60);
  ASSERT_GE(r.err_px.size(), 3000U);
  EXPECT_LT(rms(r.err_px), 0.3);
  EXPECT_LT(median(r.err_px), 0.15);
  EXPECT_GE(r.min_features, 100);
}

TEST(VioFrontend, TracksMatchTrueFlowWithoutGyroToo) {
  const SimOptions o = short_run("straight", 2.0);
  auto sim = make_sim(o);
  FeatureTracker tracker(TrackerOptions{}, sim::calibration_of(o));
  const FlowErrors r = measure(sim, tracker, 40, false);
  std::printf("straight, no gyro: %zu track steps, rms %.3f px, RANSAC outliers %d\n",
              r.err_px.size(), rms(r.err_px), r.ransac_outliers);
  ASSERT_GE(r.err_px.size(), 2000U);
  EXPECT_LT(rms(r.err_px), 0.3);
}

TEST(VioFrontend, IdsPersistAreUniqueAndNeverReused) {
  const SimOptions o = short_run("hover", 2.0);
  auto sim = make_sim(o);
  FeatureTracker tracker(TrackerOptions{}, sim::calibration_of(o));
  std::map<uint64_t, int> last_seen;  // id → frame index
  std::map<uint64_t, int> length;
  std::set<uint64_t> first_frame_ids;
  std::set<uint64_t> lost;
  uint64_t max_id = 0;
  int frame = 0;
  int64_t t_prev = 0;
  std::size_t last_count = 0;
  for (; frame < 30; ++frame) {
    auto f = sim.next_frame();
    ASSERT_TRUE(f);
    std::optional<Mat3> R;
    if (frame > 0) R = true_R_cur_prev(sim, t_prev, f->frame.t_exposure_ns);
    const TrackedFrame out = tracker.track(f->frame.gray, f->frame.t_exposure_ns, R);
    EXPECT_EQ(out.t_cam_ns, f->frame.t_exposure_ns);
    t_prev = f->frame.t_exposure_ns;
    std::set<uint64_t> ids;
    int fresh = 0;
    for (const auto& obs : out.features) {
      EXPECT_TRUE(ids.insert(obs.id).second) << "duplicate id " << obs.id;
      EXPECT_EQ(lost.count(obs.id), 0U) << "id " << obs.id << " came back after being lost";
      if (last_seen.count(obs.id) != 0) {
        EXPECT_EQ(last_seen[obs.id], frame - 1);
        EXPECT_EQ(obs.track_length, length[obs.id] + 1);
      } else {
        EXPECT_GT(obs.id, max_id) << "new feature reuses an old id";
        EXPECT_EQ(obs.track_length, 1);
        ++fresh;
      }
      length[obs.id] = obs.track_length;
    }
    EXPECT_EQ(out.new_features, fresh);
    for (const auto& [id, seen] : last_seen) {
      if (seen == frame - 1 && ids.count(id) == 0) lost.insert(id);
    }
    for (const auto id : ids) {
      last_seen[id] = frame;
      max_id = std::max(max_id, id);
    }
    if (frame == 0) first_frame_ids = ids;
    last_count = ids.size();
  }
  ASSERT_GE(first_frame_ids.size(), 100U);
  // A slow hover keeps most features for the whole second.
  int survived = 0;
  for (const auto id : first_frame_ids) survived += last_seen[id] == frame - 1 ? 1 : 0;
  EXPECT_GE(survived, static_cast<int>(0.7 * static_cast<double>(first_frame_ids.size())));
  EXPECT_GT(last_count, 0U);

  // After a reset every feature is new and ids keep increasing.
  tracker.reset();
  auto f = sim.next_frame();
  ASSERT_TRUE(f);
  const TrackedFrame out = tracker.track(f->frame.gray, f->frame.t_exposure_ns, std::nullopt);
  ASSERT_FALSE(out.features.empty());
  EXPECT_EQ(out.new_features, static_cast<int>(out.features.size()));
  for (const auto& obs : out.features) {
    EXPECT_GT(obs.id, max_id);
    EXPECT_EQ(obs.track_length, 1);
  }
}

/// A high-contrast random patch (stands in for a moving object, e.g. a person or a shadow).
cv::Mat outlier_patch(int size) {
  cv::Mat patch(size, size, CV_8UC1);
  std::mt19937 rng(42);
  std::uniform_int_distribution<int> level(0, 1);
  const int block = 6;
  for (int y = 0; y < size; y += block) {
    for (int x = 0; x < size; x += block) {
      patch(cv::Rect(x, y, std::min(block, size - x), std::min(block, size - y)))
          .setTo(level(rng) != 0 ? 230 : 25);
    }
  }
  cv::GaussianBlur(patch, patch, cv::Size(3, 3), 0.8);
  return patch;
}

struct PatchRun {
  int patch_tracks{0};  // carried-over features (length ≥ 2) inside the patch, summed over frames
  int max_patch_length{0};  // longest track seen inside the patch
  int ransac_outliers{0};
  int total_tracks{0};
};

/// Flies the scene one way and slides a pasted patch across the image the other way; counts the
/// patch's features the tracker keeps from frame to frame.
PatchRun run_patch(const std::string& trajectory, const TrackerOptions& options, bool gyro) {
  SimOptions o;
  o.trajectory = trajectory;
  o.speed_m_s = 1.0;
  o.duration_s = 2.0;
  auto sim = make_sim(o);
  FeatureTracker tracker(options, sim::calibration_of(o));
  const cv::Mat patch = outlier_patch(60);
  PatchRun r;
  int64_t t_prev = 0;
  for (int k = 0; k < 25; ++k) {
    auto f = sim.next_frame();
    EXPECT_TRUE(f);
    if (!f) break;
    // The scene flows along +v (forward flight); the patch moves along +u by 4 px a frame.
    const cv::Rect where(200 + 4 * k, 200, patch.cols, patch.rows);
    cv::Mat gray = f->frame.gray.clone();
    patch.copyTo(gray(where));
    std::optional<Mat3> R;
    if (gyro && k > 0) R = true_R_cur_prev(sim, t_prev, f->frame.t_exposure_ns);
    t_prev = f->frame.t_exposure_ns;
    const TrackedFrame out = tracker.track(gray, f->frame.t_exposure_ns, R);
    r.ransac_outliers += out.ransac_outliers;
    const cv::Rect interior(where.x + 6, where.y + 6, where.width - 12, where.height - 12);
    for (const auto& obs : out.features) {
      if (obs.track_length < 2) continue;
      ++r.total_tracks;
      if (interior.contains(cv::Point2d(obs.px.x(), obs.px.y()))) {
        ++r.patch_tracks;
        r.max_patch_length = std::max(r.max_patch_length, obs.track_length);
      }
    }
  }
  return r;
}

TEST(VioFrontend, RejectsAPatchMovingAgainstTheScene) {
  const PatchRun r = run_patch("straight", TrackerOptions{}, true);
  EXPECT_GT(r.total_tracks, 1000);
  EXPECT_GT(r.ransac_outliers, 0);
  EXPECT_EQ(r.patch_tracks, 0);
  // Without the gyro the five-point essential matrix has a planar scene's two-fold ambiguity:
  // in a few frames its second solution explains the patch too, but never two frames running.
  const PatchRun no_gyro = run_patch("straight", TrackerOptions{}, false);
  EXPECT_GT(no_gyro.ransac_outliers, 0);
  EXPECT_LE(no_gyro.patch_tracks, 6);
  EXPECT_LE(no_gyro.max_patch_length, 2);
  // Control: with the epipolar check effectively off the patch's corners are tracked, so the
  // zero above is the rejection's doing and not KLT losing the patch.
  TrackerOptions lax;
  lax.ransac_threshold_px = 1e4;
  lax.rotation_gate_px = 1e4;
  const PatchRun control = run_patch("straight", lax, true);
  EXPECT_GT(control.patch_tracks, 20);
  EXPECT_GT(control.max_patch_length, 10);
}

TEST(VioFrontend, RejectsAMovingPatchInAHoverThroughTheGyroGate) {
  // Hover: no parallax, so the essential matrix is undetermined; the gyro prediction gate
  // catches the patch instead.
  const PatchRun r = run_patch("hover", TrackerOptions{}, true);
  EXPECT_GT(r.total_tracks, 1000);
  EXPECT_GT(r.ransac_outliers, 0);
  EXPECT_EQ(r.patch_tracks, 0);
}

TEST(VioFrontend, UndistortionInvertsTheProjectionModel) {
  struct Case {
    DistortionModel model;
    std::array<double, 4> k;
  };
  for (const Case& c : {Case{DistortionModel::kRadtan, {-0.06, 0.008, 0.0004, -0.0003}},
                        Case{DistortionModel::kRadtan, {-0.28, 0.07, 0.001, -0.0005}},
                        Case{DistortionModel::kEquidistant, {-0.01, 0.02, -0.004, 0.001}},
                        Case{DistortionModel::kNone, {0, 0, 0, 0}}}) {
    CameraCalibration cam;
    cam.fx = 410.0;
    cam.fy = 405.0;
    cam.cx = 322.0;
    cam.cy = 238.0;
    cam.model = c.model;
    cam.distortion = c.k;
    const CameraModel model(cam);
    const cv::Mat K = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    const cv::Mat D = (cv::Mat_<double>(1, 4) << c.k[0], c.k[1], c.k[2], c.k[3]);
    std::vector<Vec3> points;
    for (double x = -0.7; x <= 0.71; x += 0.1) {
      for (double y = -0.5; y <= 0.51; y += 0.1) points.emplace_back(x * 2.0, y * 2.0, 2.0);
    }
    std::vector<cv::Point2f> px;
    std::vector<cv::Point3d> cv_points;
    for (const auto& p : points) {
      px.push_back(model.project(p));
      cv_points.emplace_back(p.x(), p.y(), p.z());
    }
    // Projection agrees with OpenCV's for the same model.
    std::vector<cv::Point2d> reference;
    const cv::Mat rvec = cv::Mat::zeros(3, 1, CV_64F);
    const cv::Mat tvec = cv::Mat::zeros(3, 1, CV_64F);
    if (c.model == DistortionModel::kEquidistant) {
      std::vector<cv::Point3d> in = cv_points;
      cv::fisheye::projectPoints(in, reference, rvec, tvec, K, D);
    } else {
      cv::projectPoints(cv_points, rvec, tvec, K, c.model == DistortionModel::kNone ? cv::Mat() : D,
                        reference);
    }
    const auto xy = model.undistort(px);
    ASSERT_EQ(xy.size(), points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      EXPECT_NEAR(px[i].x, reference[i].x, 1e-3);
      EXPECT_NEAR(px[i].y, reference[i].y, 1e-3);
      // float pixels: 1e-4 px / 400 px focal ≈ 3e-7, plus the iterative undistortion.
      EXPECT_NEAR(xy[i].x(), points[i].x() / points[i].z(), 2e-6) << i;
      EXPECT_NEAR(xy[i].y(), points[i].y() / points[i].z(), 2e-6) << i;
    }
  }
  // And the simulator's own radtan camera projects to the same pixels.
  SimOptions o;
  const CameraModel model(sim::calibration_of(o));
  const sim::CameraModel sim_model(o.camera);
  for (const Vec3& p : {Vec3(0.3, -0.2, 1.0), Vec3(-0.6, 0.45, 1.0), Vec3(0.7, 0.5, 1.2)}) {
    const auto expected = sim_model.project(p);
    ASSERT_TRUE(expected);
    const cv::Point2f got = model.project(p);
    EXPECT_NEAR(got.x, expected->x(), 1e-3);
    EXPECT_NEAR(got.y, expected->y(), 1e-3);
  }
}

TEST(VioFrontend, ObservationsAreUndistortedNormalizedRays) {
  const SimOptions o = short_run("hover", 1.0);
  auto sim = make_sim(o);
  FeatureTracker tracker(TrackerOptions{}, sim::calibration_of(o));
  auto f = sim.next_frame();
  ASSERT_TRUE(f);
  const TrackedFrame out = tracker.track(f->frame.gray, f->frame.t_exposure_ns, std::nullopt);
  ASSERT_GE(out.features.size(), 100U);
  const sim::CameraModel sim_model(o.camera);
  for (const auto& obs : out.features) {
    const auto projected = sim_model.project(Vec3(obs.xy_norm.x(), obs.xy_norm.y(), 1.0));
    ASSERT_TRUE(projected);
    EXPECT_LT((*projected - obs.px).norm(), 1e-3);
  }
}

TEST(VioFrontend, GyroPredictionHelpsKltOnAFastYaw) {
  SimOptions o;
  o.trajectory = "yaw_spin";
  o.yaw_rate_rad_s = 4.0;  // 0.13 rad per frame: 25 px of rotation flow at 190 px from the centre
  o.duration_s = 1.5;
  TrackerOptions options;
  // A small iteration budget shows the better starting point: it converges from the
  // prediction, not from the old position.
  options.klt_max_iterations = 4;
  options.pyramid_levels = 2;
  auto sim_gyro = make_sim(o);
  auto sim_plain = make_sim(o);
  FeatureTracker with_gyro(options, sim::calibration_of(o));
  FeatureTracker without(options, sim::calibration_of(o));
  const FlowErrors g = measure(sim_gyro, with_gyro, 30, true);
  const FlowErrors p = measure(sim_plain, without, 30, false);
  std::printf(
      "fast yaw, 4 KLT iterations: with gyro rms %.3f px, lost %d, KLT residual %.2f; "
      "without rms %.3f px, lost %d, KLT residual %.2f\n",
      rms(g.err_px), g.lost, g.mean_klt_error, rms(p.err_px), p.lost, p.mean_klt_error);
  ASSERT_GE(g.err_px.size(), 3000U);
  // 0.13 rad of in-plane rotation per frame bends the (translation-only) KLT patches, so this is
  // looser than the 0.15 px of ordinary motion.
  EXPECT_LT(median(g.err_px), 0.5);
  // Without the prediction KLT ends further from the match (higher residual) and more tracks
  // fail the forward-backward check.
  EXPECT_LT(g.mean_klt_error, 0.5 * p.mean_klt_error);
  EXPECT_LT(2 * g.lost, p.lost);
  EXPECT_LT(rms(g.err_px), 0.6 * rms(p.err_px));
}

TEST(VioFrontend, FeaturesCoverTheImageGrid) {
  const SimOptions o = short_run("hover", 1.0);
  auto sim = make_sim(o);
  TrackerOptions options;
  FeatureTracker tracker(options, sim::calibration_of(o));
  auto f = sim.next_frame();
  ASSERT_TRUE(f);
  const TrackedFrame out = tracker.track(f->frame.gray, f->frame.t_exposure_ns, std::nullopt);
  EXPECT_LE(static_cast<int>(out.features.size()), options.max_features);
  EXPECT_GE(static_cast<int>(out.features.size()), options.max_features - 10);
  std::set<int> cells;
  for (const auto& obs : out.features) {
    const int cx = static_cast<int>(obs.px.x() * options.grid_cols / o.camera.width);
    const int cy = static_cast<int>(obs.px.y() * options.grid_rows / o.camera.height);
    cells.insert(cy * options.grid_cols + cx);
  }
  EXPECT_GE(static_cast<int>(cells.size()), options.grid_cols * options.grid_rows - 2);
  // Features respect the minimum spacing.
  for (std::size_t i = 0; i < out.features.size(); ++i) {
    for (std::size_t j = i + 1; j < out.features.size(); ++j) {
      EXPECT_GE((out.features[i].px - out.features[j].px).norm(), options.min_distance_px - 1.0);
    }
  }
}

TEST(VioFrontend, LowContrastImagesStillGiveFeatures) {
  const SimOptions o = short_run("straight", 1.0);
  auto sim = make_sim(o);
  auto f0 = sim.next_frame();
  auto f1 = sim.next_frame();
  ASSERT_TRUE(f0 && f1);
  // Squeeze the image to ~1/8 of its contrast (a dim scene or a washed-out exposure).
  const auto dim = [](const cv::Mat& g) {
    cv::Mat out;
    g.convertTo(out, CV_8U, 0.12, 100.0);
    return out;
  };
  TrackerOptions with;
  TrackerOptions without;
  without.use_clahe = false;
  FeatureTracker a(with, sim::calibration_of(o));
  FeatureTracker b(without, sim::calibration_of(o));
  a.track(dim(f0->frame.gray), f0->frame.t_exposure_ns, std::nullopt);
  b.track(dim(f0->frame.gray), f0->frame.t_exposure_ns, std::nullopt);
  const auto ta = a.track(dim(f1->frame.gray), f1->frame.t_exposure_ns, std::nullopt);
  const auto tb = b.track(dim(f1->frame.gray), f1->frame.t_exposure_ns, std::nullopt);
  int carried_a = 0;
  for (const auto& obs : ta.features) carried_a += obs.track_length >= 2 ? 1 : 0;
  EXPECT_GE(carried_a, 100);
  EXPECT_GE(ta.features.size(), tb.features.size());
}

TEST(VioFrontend, BadImagesGiveEmptyFramesAndReset) {
  const SimOptions o = short_run("hover", 1.0);
  auto sim = make_sim(o);
  FeatureTracker tracker(TrackerOptions{}, sim::calibration_of(o));
  auto f = sim.next_frame();
  ASSERT_TRUE(f);
  const auto first = tracker.track(f->frame.gray, f->frame.t_exposure_ns, std::nullopt);
  ASSERT_FALSE(first.features.empty());
  const auto empty = tracker.track(cv::Mat(), f->frame.t_exposure_ns + 1, std::nullopt);
  EXPECT_TRUE(empty.features.empty());
  EXPECT_EQ(empty.lost_features, static_cast<int>(first.features.size()));
  const auto color =
      tracker.track(cv::Mat(480, 640, CV_8UC3, cv::Scalar(1, 2, 3)), 0, std::nullopt);
  EXPECT_TRUE(color.features.empty());
  // A different image size restarts the tracks instead of tracking across sizes.
  auto g = sim.next_frame();
  ASSERT_TRUE(g);
  tracker.track(g->frame.gray, g->frame.t_exposure_ns, std::nullopt);
  cv::Mat small;
  cv::resize(g->frame.gray, small, cv::Size(320, 240));
  const auto resized = tracker.track(small, g->frame.t_exposure_ns + 1, std::nullopt);
  for (const auto& obs : resized.features) EXPECT_EQ(obs.track_length, 1);
  EXPECT_GT(resized.lost_features, 0);
}

}  // namespace
}  // namespace vn::vio
