#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "calibration/detector.hpp"
#include "calibration/intrinsics.hpp"
#include "calibration/testing/board_view.hpp"

namespace vn::calibration {
namespace {

std::vector<FrameDetection> detect_all(const testing::Session& s, const AprilGrid& g) {
  auto det = BoardDetector::create(g, DetectorOptions{});
  EXPECT_TRUE(det);
  std::vector<FrameDetection> out;
  for (const auto& img : s.images) {
    auto d = (*det)->detect(img);
    EXPECT_TRUE(d);
    out.push_back(*d);
  }
  return out;
}

testing::SessionOptions session_options() {
  testing::SessionOptions o;
  o.camera.fx = 455.0;
  o.camera.fy = 452.0;
  o.camera.cx = 318.2;
  o.camera.cy = 243.7;
  o.camera.radtan = {-0.21, 0.045, 0.0007, -0.0004};
  return o;
}

TEST(Intrinsics, RecoversKnownIntrinsicsFromRenderedViews) {
  const auto o = session_options();
  auto s = testing::simulate_session(o, 11);
  ASSERT_TRUE(s) << s.error().message;
  const auto frames = detect_all(*s, o.grid);
  auto r = calibrate_intrinsics(frames, cv::Size(640, 480), IntrinsicsOptions{});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_GE(r->frames_used, 20);
  EXPECT_NEAR(r->camera.fx, o.camera.fx, 0.003 * o.camera.fx);
  EXPECT_NEAR(r->camera.fy, o.camera.fy, 0.003 * o.camera.fy);
  EXPECT_NEAR(r->camera.cx, o.camera.cx, 1.0);
  EXPECT_NEAR(r->camera.cy, o.camera.cy, 1.0);
  EXPECT_NEAR(r->camera.distortion[0], o.camera.radtan[0], 0.01);
  EXPECT_LT(r->rms_px, 0.2);
  EXPECT_EQ(r->camera.model, DistortionModel::kRadtan);
  // Per-frame poses match the truth.
  for (const auto& f : r->frames) {
    if (!f.used) continue;
    EXPECT_GT(f.rms_px, 0.0);
    EXPECT_LT(f.rms_px, 0.4);
    const Iso3& truth = s->T_cam_board[f.index];
    EXPECT_LT((f.T_cam_board.translation() - truth.translation()).norm(), 0.003) << f.index;
    EXPECT_LT(Eigen::AngleAxisd(f.T_cam_board.linear().transpose() * truth.linear()).angle(),
              0.005);
  }
  // This sweep covers the image and tilts the board: no advice.
  EXPECT_TRUE(r->coverage.good) << (r->coverage.messages.empty() ? "" : r->coverage.messages[0]);
}

/// Detections made by projecting the board through a known camera (no rendering): exact
/// corners plus Gaussian noise, so solver behaviour is tested apart from the detector.
FrameDetection projected(const AprilGrid& g, const sim::CameraModel& cam, const Iso3& T_cam_board,
                         double noise_px, sim::Rng& rng) {
  FrameDetection d;
  for (int id = 0; id < g.tag_count(); ++id) {
    const auto c = g.tag_corners(id);
    std::array<cv::Point2f, 4> px;
    bool inside = true;
    for (size_t k = 0; k < 4; ++k) {
      const auto p = cam.project(T_cam_board * c[k]);
      if (!p || !cam.in_image(*p)) {
        inside = false;
        break;
      }
      px[k] = cv::Point2f(static_cast<float>(p->x() + noise_px * rng.normal()),
                          static_cast<float>(p->y() + noise_px * rng.normal()));
    }
    if (!inside) continue;
    d.tags.push_back({id, px});
    for (size_t k = 0; k < 4; ++k) {
      d.image_points.push_back(px[k]);
      d.object_points.emplace_back(static_cast<float>(c[k].x()), static_cast<float>(c[k].y()),
                                   0.0f);
    }
  }
  d.accepted = d.tags.size() >= 8;
  if (!d.accepted) d.reject_reason = "only a few tags";
  return d;
}

/// T_cam_board for a camera at distance z looking at board point (x, y) with tilt about x/y.
Iso3 look(const AprilGrid& g, double dx, double dy, double z, double tilt_x, double tilt_y) {
  Mat3 base;
  base.col(0) = Vec3(1, 0, 0);
  base.col(1) = Vec3(0, -1, 0);
  base.col(2) = Vec3(0, 0, -1);
  Iso3 T = Iso3::Identity();
  T.linear() = exp_so3(Vec3(tilt_x, tilt_y, 0)) * base;
  T.translation() = Vec3(g.width_m() / 2 + dx, g.height_m() / 2 + dy, 0) - z * T.linear().col(2);
  return T.inverse(Eigen::Isometry);
}

TEST(Intrinsics, OutlierFrameDroppedAndSolveRepeated) {
  const AprilGrid g{6, 6, 0.05, 0.3, 1};
  sim::CameraIntrinsics k;
  k.radtan = {-0.1, 0.01, 0.0, 0.0};
  const sim::CameraModel cam(k);
  sim::Rng rng(4);
  std::vector<FrameDetection> frames;
  for (int i = 0; i < 12; ++i) {
    const double a = i * 0.5;
    frames.push_back(projected(g, cam,
                               look(g, 0.08 * std::cos(a), 0.06 * std::sin(a),
                                    0.45 + 0.03 * (i % 3), 0.35 * std::sin(a), 0.35 * std::cos(a)),
                               0.05, rng));
  }
  // Frame 5 is corrupted by 3 px corner noise (a blurred or mis-detected frame).
  for (size_t j = 0; j < frames[5].image_points.size(); ++j) {
    frames[5].image_points[j] +=
        cv::Point2f(static_cast<float>(3.0 * rng.normal()), static_cast<float>(3.0 * rng.normal()));
  }
  auto r = calibrate_intrinsics(frames, cv::Size(640, 480), IntrinsicsOptions{});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->frames[5].used);
  EXPECT_NE(r->frames[5].reason.find("outlier"), std::string::npos);
  EXPECT_EQ(r->frames_used, 11);
  EXPECT_EQ(r->frames_rejected, 1);
  EXPECT_LT(r->rms_px, 0.1);  // noise 0.05 px per axis once the outlier is gone
  EXPECT_NEAR(r->camera.fx, k.fx, 0.002 * k.fx);
}

TEST(Intrinsics, CoverageVerdictTellsTheOperatorWhatIsMissing) {
  const AprilGrid g{4, 4, 0.03, 0.3, 1};  // small board, always in the image centre, no tilt
  const sim::CameraModel cam{sim::CameraIntrinsics{}};
  sim::Rng rng(6);
  std::vector<FrameDetection> frames;
  for (int i = 0; i < 8; ++i) {
    frames.push_back(
        projected(g, cam, look(g, 0.01 * i, 0.0, 0.5 + 0.02 * i, 0.02 * (i % 2), 0.0), 0.05, rng));
  }
  auto r = calibrate_intrinsics(frames, cv::Size(640, 480), IntrinsicsOptions{});
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->coverage.good);
  ASSERT_GE(r->coverage.messages.size(), 2U);
  const auto has = [&](const std::string& s) {
    return std::any_of(r->coverage.messages.begin(), r->coverage.messages.end(),
                       [&](const std::string& m) { return m.find(s) != std::string::npos; });
  };
  EXPECT_TRUE(
      has("corners of the image not covered (top-left, top-right, bottom-left, bottom-right)"));
  EXPECT_TRUE(has("too few frames with tilt"));
  EXPECT_LT(r->coverage.covered_fraction, 0.75);
  EXPECT_EQ(r->coverage.tilted_frames, 0);
}

TEST(Intrinsics, TooFewFramesIsAnError) {
  const AprilGrid g{6, 6, 0.05, 0.3, 1};
  const sim::CameraModel cam{sim::CameraIntrinsics{}};
  sim::Rng rng(1);
  std::vector<FrameDetection> frames;
  for (int i = 0; i < 4; ++i)
    frames.push_back(projected(g, cam, look(g, 0, 0, 0.5, 0.3 * i, 0), 0.05, rng));
  FrameDetection few;
  few.reject_reason = "only 3 board tags found, need 8";
  frames.push_back(few);
  auto r = calibrate_intrinsics(frames, cv::Size(640, 480), IntrinsicsOptions{});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("4 of 5 usable, need 5"), std::string::npos)
      << r.error().message;
}

TEST(Intrinsics, EquidistantModelFitsAnUndistortedPinhole) {
  // r = f·tanθ ≈ f·θ(1 + θ²/3 + 2θ⁴/15): equidistant k1 ≈ 1/3, k2 ≈ 2/15 on the same fx.
  const AprilGrid g{6, 6, 0.05, 0.3, 1};
  sim::CameraIntrinsics k;
  k.radtan = {0.0, 0.0, 0.0, 0.0};
  const sim::CameraModel cam(k);
  sim::Rng rng(8);
  std::vector<FrameDetection> frames;
  for (int i = 0; i < 12; ++i) {
    const double a = i * 0.5;
    frames.push_back(projected(
        g, cam,
        look(g, 0.1 * std::cos(a), 0.08 * std::sin(a), 0.42, 0.4 * std::sin(a), 0.4 * std::cos(a)),
        0.03, rng));
  }
  IntrinsicsOptions o;
  o.model = DistortionModel::kEquidistant;
  auto r = calibrate_intrinsics(frames, cv::Size(640, 480), o);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->camera.model, DistortionModel::kEquidistant);
  EXPECT_NEAR(r->camera.fx, k.fx, 0.005 * k.fx);
  EXPECT_NEAR(r->camera.cx, k.cx, 1.0);
  EXPECT_NEAR(r->camera.distortion[0], 1.0 / 3.0, 0.03);
  EXPECT_LT(r->rms_px, 0.1);
}

}  // namespace
}  // namespace vn::calibration
