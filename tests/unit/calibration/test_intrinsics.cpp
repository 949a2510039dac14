#include <gtest/gtest.h>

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
  std::printf("fx %.3f fy %.3f cx %.3f cy %.3f rms %.3f used %d coverage %.2f tilted %d\n",
              r->camera.fx, r->camera.fy, r->camera.cx, r->camera.cy, r->rms_px, r->frames_used,
              r->coverage.covered_fraction, r->coverage.tilted_frames);
  for (const auto& m : r->coverage.messages) std::printf("  %s\n", m.c_str());
}

}  // namespace
}  // namespace vn::calibration
