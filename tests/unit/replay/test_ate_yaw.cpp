// Position+yaw (4-DOF) alignment for VIO: recovers a known yaw and offset exactly, leaves
// roll/pitch and scale errors in the ATE (they are observable for VIO and must count).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "app/replay.hpp"

namespace vn::app {
namespace {

std::vector<StampedPose> wavy_path(int n) {
  std::vector<StampedPose> out;
  for (int i = 0; i < n; ++i) {
    const double a = 0.04 * i;
    Iso3 t = Iso3::Identity();
    t.translation() = Vec3(4.0 * std::cos(a), 2.5 * std::sin(1.3 * a), 1.5 + 0.3 * std::sin(a));
    t.linear() = Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix();
    out.push_back(StampedPose{i * 50'000'000LL, t});
  }
  return out;
}

std::vector<StampedPose> transformed(const std::vector<StampedPose>& in, const Iso3& t) {
  std::vector<StampedPose> out = in;
  for (auto& p : out) p.T_world_body = t * p.T_world_body;
  return out;
}

Iso3 yaw_offset(double yaw_rad, const Vec3& offset) {
  Iso3 t = Iso3::Identity();
  t.linear() = Eigen::AngleAxisd(yaw_rad, Vec3::UnitZ()).toRotationMatrix();
  t.translation() = offset;
  return t;
}

TEST(AteYaw, RecoversYawAndOffsetExactly) {
  const auto truth = wavy_path(200);
  // The estimate lives in a world rotated by 2.5 rad about z and shifted.
  const auto estimate = transformed(truth, yaw_offset(2.5, Vec3(3.0, -7.0, 0.4)));
  const auto ate = compute_ate_yaw(estimate, truth);
  ASSERT_TRUE(ate) << ate.error().describe();
  EXPECT_LT(ate->rmse_m, 1e-9);
  EXPECT_EQ(ate->pairs, 200U);
  EXPECT_DOUBLE_EQ(ate->alignment.scale, 1.0);
  const double yaw = std::atan2(ate->alignment.rotation(1, 0), ate->alignment.rotation(0, 0));
  EXPECT_NEAR(yaw, -2.5, 1e-9);
  EXPECT_NEAR(ate->alignment.rotation(2, 2), 1.0, 1e-12);
}

TEST(AteYaw, KeepsTiltAndScaleErrorsThatSe3AndSim3AlignAway) {
  const auto truth = wavy_path(200);
  // A 3° tilt of the estimated world (a wrong gravity direction) is an error for VIO.
  Iso3 tilt = Iso3::Identity();
  tilt.linear() = Eigen::AngleAxisd(3.0 * std::numbers::pi / 180.0, Vec3::UnitX()).toRotationMatrix();
  const auto tilted = transformed(truth, tilt);
  const auto se3 = compute_ate(tilted, truth, false);
  const auto yaw = compute_ate_yaw(tilted, truth);
  ASSERT_TRUE(se3 && yaw);
  EXPECT_LT(se3->rmse_m, 1e-9);
  // Lateral extent ~±2.5 m tilted by 3°: the z error reaches ~0.13 m; RMS over the path.
  EXPECT_GT(yaw->rmse_m, 0.05);
  // The 4-DOF optimum is no worse than any other yaw/offset, e.g. the identity.
  double identity_sq = 0.0;
  for (size_t i = 0; i < truth.size(); ++i) {
    identity_sq +=
        (tilted[i].T_world_body.translation() - truth[i].T_world_body.translation()).squaredNorm();
  }
  EXPECT_LE(yaw->rmse_m, std::sqrt(identity_sq / static_cast<double>(truth.size())) + 1e-12);
  // A 2 % scale error stays too (Sim(3) would remove it).
  auto scaled = truth;
  for (auto& p : scaled) p.T_world_body.translation() *= 1.02;
  const auto sim3 = compute_ate(scaled, truth, true);
  const auto yaw_scaled = compute_ate_yaw(scaled, truth);
  ASSERT_TRUE(sim3 && yaw_scaled);
  EXPECT_LT(sim3->rmse_m, 1e-9);
  EXPECT_GT(yaw_scaled->rmse_m, 0.02);
}

TEST(AteYaw, ErrorsNameTheProblem) {
  const auto truth = wavy_path(10);
  auto shorter = truth;
  shorter.pop_back();
  const auto mismatch = compute_ate_yaw(shorter, truth);
  ASSERT_FALSE(mismatch);
  EXPECT_NE(mismatch.error().message.find("9 estimate vs 10 truth"), std::string::npos);
  std::vector<StampedPose> vertical;
  for (int i = 0; i < 10; ++i) {
    Iso3 t = Iso3::Identity();
    t.translation() = Vec3(1.0, 2.0, 0.1 * i);
    vertical.push_back(StampedPose{i, t});
  }
  const auto flat = compute_ate_yaw(vertical, vertical);
  ASSERT_FALSE(flat);
  EXPECT_NE(flat.error().message.find("horizontal extent"), std::string::npos);
}

}  // namespace
}  // namespace vn::app
