#include <gtest/gtest.h>

#include "sim/camera_model.hpp"

namespace vn::sim {
namespace {

TEST(CameraModel, ProjectsWithoutDistortionLikeAPinhole) {
  CameraIntrinsics k;
  k.radtan = {0, 0, 0, 0};
  const CameraModel cam(k);
  const auto px = cam.project(Vec3(0.2, -0.1, 2.0));
  ASSERT_TRUE(px);
  EXPECT_NEAR(px->x(), k.cx + k.fx * 0.1, 1e-12);
  EXPECT_NEAR(px->y(), k.cy - k.fy * 0.05, 1e-12);
  EXPECT_FALSE(cam.project(Vec3(0.1, 0.1, -1.0)));
}

TEST(CameraModel, DistortionFollowsOpenCvRadtan) {
  CameraIntrinsics k;
  k.radtan = {-0.2, 0.05, 0.001, -0.002};
  const CameraModel cam(k);
  const double x = 0.3;
  const double y = -0.2;
  const double r2 = x * x + y * y;
  const double radial = 1 - 0.2 * r2 + 0.05 * r2 * r2;
  const Vec2 d = cam.distort(Vec2(x, y));
  EXPECT_NEAR(d.x(), x * radial + 2 * 0.001 * x * y + -0.002 * (r2 + 2 * x * x), 1e-15);
  EXPECT_NEAR(d.y(), y * radial + 0.001 * (r2 + 2 * y * y) + 2 * -0.002 * x * y, 1e-15);
}

TEST(CameraModel, UnprojectProjectRoundTripsOverTheImage) {
  CameraIntrinsics k;
  k.radtan = {-0.12, 0.02, 0.001, -0.0008};
  const CameraModel cam(k);
  double worst = 0.0;
  for (int v = 0; v < k.height; v += 17) {
    for (int u = 0; u < k.width; u += 13) {
      const auto ray = cam.unproject(Vec2(u, v));
      ASSERT_TRUE(ray) << u << "," << v;
      const auto px = cam.project(*ray * 3.7);
      ASSERT_TRUE(px);
      worst = std::max(worst, (*px - Vec2(u, v)).norm());
    }
  }
  EXPECT_LT(worst, 1e-8);
  // And the other way: a point in front projects and unprojects to its own ray.
  const Vec3 p(0.4, -0.3, 1.2);
  const auto ray = cam.unproject(*cam.project(p));
  ASSERT_TRUE(ray);
  EXPECT_LT((*ray - p / p.z()).norm(), 1e-10);
}

TEST(CameraModel, DefaultMountLooksDownWithImageTopTowardTheNose) {
  const Iso3 T = default_T_body_cam();
  const Mat3 r_cam_body = T.linear().transpose();
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
  // Optical axis (cam +z) is body −z: down when level.
  EXPECT_LT((T.linear().col(2) - Vec3(0, 0, -1)).norm(), 1e-12);
  // Body forward (+x) is image up (−v); body left (+y) is image left (−u).
  EXPECT_LT((r_cam_body * Vec3(1, 0, 0) - Vec3(0, -1, 0)).norm(), 1e-12);
  EXPECT_LT((r_cam_body * Vec3(0, 1, 0) - Vec3(-1, 0, 0)).norm(), 1e-12);
}

TEST(CameraModel, ValidateNamesTheField) {
  CameraIntrinsics k;
  k.fx = -1;
  auto s = validate(k, "camera");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("camera.fx"), std::string::npos);
  k = CameraIntrinsics{};
  k.width = 5;
  s = validate(k, "camera");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("camera.width"), std::string::npos);
  EXPECT_TRUE(validate(CameraIntrinsics{}, "camera"));
}

}  // namespace
}  // namespace vn::sim
