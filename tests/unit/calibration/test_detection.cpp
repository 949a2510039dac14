#include <gtest/gtest.h>

#include <cmath>

#include "calibration/detector.hpp"
#include "calibration/testing/board_view.hpp"

namespace vn::calibration {
namespace {

using testing::BoardViewOptions;
using testing::BoardViewRenderer;

/// A camera 0.5 m in front of the board centre, tilted by `tilt_deg` about the board's x axis.
Iso3 view_pose(const AprilGrid& g, double tilt_deg, double roll_deg) {
  Mat3 look;
  look.col(0) = Vec3(1, 0, 0);
  look.col(1) = Vec3(0, -1, 0);
  look.col(2) = Vec3(0, 0, -1);
  const double t = tilt_deg * M_PI / 180.0;
  const Vec3 centre(g.width_m() / 2, g.height_m() / 2, 0);
  Iso3 T = Iso3::Identity();
  T.linear() = exp_so3(Vec3(t, 0, 0)) * look * exp_so3(Vec3(0, 0, roll_deg * M_PI / 180.0));
  T.translation() = centre - 0.5 * T.linear().col(2);
  return T;  // T_board_cam
}

struct Errors {
  double rms{0};
  double max{0};
  size_t n{0};
};

Errors corner_errors(const FrameDetection& d, const sim::CameraModel& cam,
                     const Iso3& T_board_cam) {
  const Iso3 T_cam_board = T_board_cam.inverse(Eigen::Isometry);
  Errors e;
  double sum = 0;
  for (size_t i = 0; i < d.image_points.size(); ++i) {
    const auto& o = d.object_points[i];
    const auto px =
        cam.project(T_cam_board * Vec3(static_cast<double>(o.x), static_cast<double>(o.y),
                                       static_cast<double>(o.z)));
    if (!px) continue;
    const double err =
        (Vec2(static_cast<double>(d.image_points[i].x), static_cast<double>(d.image_points[i].y)) -
         *px)
            .norm();
    sum += err * err;
    e.max = std::max(e.max, err);
    ++e.n;
  }
  e.rms = std::sqrt(sum / static_cast<double>(e.n));
  return e;
}

TEST(Detection, LibapriltagCornersMatchTheRenderedPose) {
  const AprilGrid g{6, 6, 0.05, 0.3, 1};
  sim::CameraIntrinsics k;
  k.fx = 460;
  k.fy = 458;
  k.cx = 322.4;
  k.cy = 236.8;
  const sim::CameraModel cam(k);
  auto raster = rasterize_board(g, 12, 4);
  ASSERT_TRUE(raster);
  BoardViewOptions vo;
  vo.motion_blur_samples = 1;
  const BoardViewRenderer renderer(cam, *raster, vo);
  auto det = BoardDetector::create(g, DetectorOptions{});
  ASSERT_TRUE(det);
  sim::Rng rng(5);
  for (double tilt : {0.0, 25.0, -35.0}) {
    const Iso3 T = view_pose(g, tilt, 10.0);
    const cv::Mat img = renderer.render({T}, rng);
    auto d = (*det)->detect(img);
    ASSERT_TRUE(d) << d.error().message;
    EXPECT_TRUE(d->accepted) << d->reject_reason;
    EXPECT_EQ(d->tags.size(), 36U) << "tilt " << tilt;
    const Errors e = corner_errors(*d, cam, T);
    EXPECT_EQ(e.n, d->image_points.size());
    EXPECT_LT(e.rms, 0.3) << "tilt " << tilt;
    EXPECT_LT(e.max, 0.8) << "tilt " << tilt;
    // Without the −0.5 px correction the corners would be biased by ~0.7 px.
    double mean_dx = 0;
    const Iso3 Tcb = T.inverse(Eigen::Isometry);
    for (size_t i = 0; i < d->image_points.size(); ++i) {
      const auto& o = d->object_points[i];
      mean_dx += static_cast<double>(d->image_points[i].x) -
                 cam.project(Tcb * Vec3(static_cast<double>(o.x), static_cast<double>(o.y),
                                        static_cast<double>(o.z)))
                     ->x();
    }
    EXPECT_LT(std::abs(mean_dx / static_cast<double>(d->image_points.size())), 0.1);
  }
}

TEST(Detection, RejectsFramesWithFewTags) {
  const AprilGrid g{6, 6, 0.05, 0.3, 1};
  const sim::CameraModel cam{sim::CameraIntrinsics{}};
  auto raster = rasterize_board(g, 12, 4);
  ASSERT_TRUE(raster);
  BoardViewOptions vo;
  vo.motion_blur_samples = 1;
  const BoardViewRenderer renderer(cam, *raster, vo);
  // Camera close to one corner of the board: only a few tags in view.
  Iso3 T = view_pose(g, 0.0, 0.0);
  T.translation() = Vec3(0.02, 0.02, 0.12);
  sim::Rng rng(2);
  const cv::Mat img = renderer.render({T}, rng);
  auto det = BoardDetector::create(g, DetectorOptions{});
  ASSERT_TRUE(det);
  auto d = (*det)->detect(img);
  ASSERT_TRUE(d);
  EXPECT_GT(d->tags.size(), 0U);
  EXPECT_LT(d->tags.size(), 8U);
  EXPECT_FALSE(d->accepted);
  EXPECT_NE(d->reject_reason.find("need 8"), std::string::npos);
  // Wrong image type is an error, not a crash.
  cv::Mat color(10, 10, CV_8UC3);
  EXPECT_FALSE((*det)->detect(color));
  EXPECT_FALSE((*det)->detect(cv::Mat()));
}

TEST(Detection, KalibrBoardWithTwoBitBorderReadByAruco) {
  const AprilGrid g{6, 6, 0.05, 0.3, 2};
  sim::CameraIntrinsics k;
  k.fx = 470;
  k.fy = 470;
  const sim::CameraModel cam(k);
  auto raster = rasterize_board(g, 10, 6);
  ASSERT_TRUE(raster);
  BoardViewOptions vo;
  vo.motion_blur_samples = 1;
  const BoardViewRenderer renderer(cam, *raster, vo);
  auto det = BoardDetector::create(g, DetectorOptions{});
  ASSERT_TRUE(det);
  sim::Rng rng(9);
  const Iso3 T = view_pose(g, 20.0, -15.0);
  const cv::Mat img = renderer.render({T}, rng);
  auto d = (*det)->detect(img);
  ASSERT_TRUE(d) << d.error().message;
  EXPECT_GE(d->tags.size(), 30U);
  const Errors e = corner_errors(*d, cam, T);
  EXPECT_LT(e.rms, 0.5);
  // The same image through libapriltag (a 1-bit-border reader) finds nothing usable.
  AprilGrid one = g;
  one.border_bits = 1;
  auto det1 = BoardDetector::create(one, DetectorOptions{});
  ASSERT_TRUE(det1);
  auto d1 = (*det1)->detect(img);
  ASSERT_TRUE(d1);
  EXPECT_FALSE(d1->accepted);
}

}  // namespace
}  // namespace vn::calibration
