// Affine patch alignment and the tracker's use of it: a zooming image (flying at a wall) makes
// frame-to-frame KLT slide off the surface spot it started on; aligned to its first look with an
// affine warp the track stays on it.

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>
#include <random>

#include "vio/affine_patch.hpp"
#include "vio/frontend.hpp"

namespace vn::vio {
namespace {

// Smooth random texture with blob-sized structure, like a rendered wall.
cv::Mat texture(int width, int height, uint32_t seed) {
  cv::Mat noise(height, width, CV_32FC1);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0F, 255.0F);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) noise.at<float>(y, x) = u(rng);
  }
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 2.5);
  cv::normalize(smooth, smooth, 0, 255, cv::NORM_MINMAX);
  cv::Mat out;
  smooth.convertTo(out, CV_8UC1);
  return out;
}

// `base` scaled by `zoom` about `center` (y = center + zoom·(x − center)) and shifted.
cv::Mat warp(const cv::Mat& base, double zoom, const Vec2& center, const Vec2& shift) {
  cv::Mat m = (cv::Mat_<double>(2, 3) << zoom, 0, center.x() * (1 - zoom) + shift.x(), 0, zoom,
               center.y() * (1 - zoom) + shift.y());
  cv::Mat out;
  cv::warpAffine(base, out, m, base.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT_101);
  return out;
}

CameraCalibration pinhole(int width, int height) {
  CameraCalibration c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = 400.0;
  c.cx = (width - 1) / 2.0;
  c.cy = (height - 1) / 2.0;
  return c;
}

TEST(AffinePatch, RecoversAKnownZoomRotationAndShift) {
  const cv::Mat base = texture(200, 200, 7);
  const Vec2 c(100.0, 100.0);
  auto tmpl = make_affine_template(base, c, 7, 20.0);
  ASSERT_TRUE(tmpl);
  // The true warp: zoom 1.15, rotated 5°, centre moved by (2.3, -1.7).
  const double zoom = 1.15;
  const double angle = 5.0 * M_PI / 180.0;
  Mat2 A_true;
  A_true << zoom * std::cos(angle), -zoom * std::sin(angle), zoom * std::sin(angle),
      zoom * std::cos(angle);
  const Vec2 p_true = c + Vec2(2.3, -1.7);
  cv::Mat m(2, 3, CV_64FC1);
  const Vec2 t = p_true - A_true * c;
  m.at<double>(0, 0) = A_true(0, 0);
  m.at<double>(0, 1) = A_true(0, 1);
  m.at<double>(1, 0) = A_true(1, 0);
  m.at<double>(1, 1) = A_true(1, 1);
  m.at<double>(0, 2) = t.x();
  m.at<double>(1, 2) = t.y();
  cv::Mat moved;
  cv::warpAffine(base, moved, m, base.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT_101);
  // Start where a translation-only tracker would leave it, 1 px off with no zoom.
  const auto fit =
      align_affine(*tmpl, moved, Mat2::Identity(), p_true + Vec2(1.0, -0.5), 30, 0.005);
  ASSERT_TRUE(fit);
  EXPECT_LT((fit->p - p_true).norm(), 0.05) << fit->p.transpose();
  EXPECT_LT((fit->A - A_true).norm(), 0.02) << fit->A;
  EXPECT_LT(fit->residual_rms, 0.1 * tmpl->stddev);
}

TEST(AffinePatch, RefusesFlatPatchesEdgesAndPatchesOffTheImage) {
  cv::Mat flat(100, 100, CV_8UC1, cv::Scalar(128));
  EXPECT_FALSE(make_affine_template(flat, Vec2(50, 50), 7, 20.0));
  cv::Mat edge(100, 100, CV_8UC1, cv::Scalar(0));
  edge.colRange(50, 100).setTo(255);
  cv::GaussianBlur(edge, edge, cv::Size(0, 0), 1.5);
  EXPECT_FALSE(make_affine_template(edge, Vec2(50, 50), 7, 20.0));  // slides along the edge
  const cv::Mat base = texture(100, 100, 3);
  EXPECT_TRUE(make_affine_template(base, Vec2(50, 50), 7, 20.0));
  EXPECT_FALSE(make_affine_template(base, Vec2(5, 50), 7, 20.0));
  auto tmpl = make_affine_template(base, Vec2(50, 50), 7, 20.0);
  ASSERT_TRUE(tmpl);
  EXPECT_FALSE(align_affine(*tmpl, base, Mat2::Identity(), Vec2(95, 50), 10, 0.01));
}

struct ZoomRun {
  double rms_old_px{0};  // error of tracks at least 25 frames old in the last frame
  int old_tracks{0};
  int refined{0};
  int reanchored{0};
};

// 40 frames zooming 1 % per frame about an off-centre point (the focus of expansion), with a
// small drift; every track's position is compared with where its first pixel went.
ZoomRun run_zoom(bool affine) {
  const int w = 320;
  const int h = 240;
  const cv::Mat base = texture(w, h, 11);
  const Vec2 foe(150.0, 110.0);
  TrackerOptions o;
  o.affine_refine = affine;
  o.max_features = 80;
  o.min_distance_px = 15;
  FeatureTracker tracker(o, pinhole(w, h));
  std::map<uint64_t, Vec2> born;  // base-image point of each track
  ZoomRun r;
  double sq = 0.0;
  for (int k = 0; k < 40; ++k) {
    const double zoom = 1.0 + 0.01 * k;
    const Vec2 shift(0.1 * k, -0.05 * k);
    const cv::Mat img = warp(base, zoom, foe, shift);
    const TrackedFrame f = tracker.track(img, k * 50'000'000LL, Mat3::Identity());
    r.refined += f.affine_refined;
    r.reanchored += f.affine_reanchored;
    for (const auto& ob : f.features) {
      // Invert the warp: the base point under this observation.
      const Vec2 base_pt = foe + (ob.px - shift - foe) / zoom;
      const auto [it, fresh] = born.emplace(ob.id, base_pt);
      if (k == 39 && !fresh && ob.track_length >= 25) {
        const Vec2 truth = foe + zoom * (it->second - foe) + shift;
        sq += (ob.px - truth).squaredNorm();
        ++r.old_tracks;
      }
    }
  }
  r.rms_old_px = r.old_tracks > 0 ? std::sqrt(sq / r.old_tracks) : 0.0;
  return r;
}

TEST(VioFrontendAffine, ZoomingTracksStayOnTheirFirstSpot) {
  const ZoomRun klt = run_zoom(false);
  const ZoomRun aff = run_zoom(true);
  std::printf(
      "zoom 1.0 → 1.39: tracks ≥ 25 frames old: KLT %.3f px (%d), affine %.3f px (%d); "
      "refined %d, re-anchored %d\n",
      klt.rms_old_px, klt.old_tracks, aff.rms_old_px, aff.old_tracks, aff.refined, aff.reanchored);
  ASSERT_GE(klt.old_tracks, 20);
  ASSERT_GE(aff.old_tracks, 20);
  EXPECT_EQ(klt.refined, 0);
  EXPECT_GT(aff.refined, 20 * 30);
  EXPECT_LT(aff.rms_old_px, 0.3);
  EXPECT_LT(aff.rms_old_px, 0.5 * klt.rms_old_px);
}

}  // namespace
}  // namespace vn::vio
