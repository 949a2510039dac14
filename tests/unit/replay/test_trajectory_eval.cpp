// ATE/RPE and Umeyama alignment on synthetic trajectories whose errors are known in closed form.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "app/replay.hpp"

namespace vn::app {
namespace {

std::vector<StampedPose> helix(int n) {
  std::vector<StampedPose> out;
  for (int i = 0; i < n; ++i) {
    const double a = 0.05 * i;
    Iso3 t = Iso3::Identity();
    t.translation() = Vec3(3.0 * std::cos(a), 2.0 * std::sin(a), 0.02 * i);
    t.linear() = Eigen::AngleAxisd(a + 0.3, Vec3::UnitZ()).toRotationMatrix() *
                 Eigen::AngleAxisd(0.1 * std::sin(a), Vec3::UnitX()).toRotationMatrix();
    out.push_back(StampedPose{i * 10'000'000LL, t});
  }
  return out;
}

Iso3 some_transform() {
  Iso3 t = Iso3::Identity();
  t.linear() = (Eigen::AngleAxisd(1.1, Vec3(0.2, -0.5, 1.0).normalized())).toRotationMatrix();
  t.translation() = Vec3(10.0, -4.0, 2.5);
  return t;
}

// Straight flight along x, 0.125 m per pose (exact in binary, so path lengths are exact).
std::vector<StampedPose> line(int n, double scale) {
  std::vector<StampedPose> out;
  for (int i = 0; i < n; ++i) {
    Iso3 t = Iso3::Identity();
    t.translation() = Vec3(scale * 0.125 * i, 0.0, 1.0);
    out.push_back(StampedPose{i * 10'000'000LL, t});
  }
  return out;
}

TEST(Umeyama, RecoversAKnownSimilarity) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 2.0);
  std::vector<Vec3> src;
  std::vector<Vec3> dst;
  const Iso3 t = some_transform();
  for (int i = 0; i < 50; ++i) {
    src.emplace_back(g(rng), g(rng), g(rng));
    dst.push_back(0.7 * (t.linear() * src.back()) + t.translation());
  }
  auto sim = umeyama_align(src, dst, true);
  ASSERT_TRUE(sim) << sim.error().describe();
  EXPECT_NEAR(sim->scale, 0.7, 1e-12);
  EXPECT_TRUE(sim->rotation.isApprox(t.linear(), 1e-12));
  EXPECT_TRUE(sim->translation.isApprox(t.translation(), 1e-12));
  auto se3 = umeyama_align(src, dst, false);
  ASSERT_TRUE(se3);
  EXPECT_DOUBLE_EQ(se3->scale, 1.0);
  EXPECT_TRUE(se3->rotation.isApprox(t.linear(), 1e-9));  // rotation unaffected by scale
}

TEST(Umeyama, RejectsDegenerateInput) {
  EXPECT_FALSE(umeyama_align({Vec3::Zero(), Vec3::Ones()}, {Vec3::Zero(), Vec3::Ones()}, false));
  const std::vector<Vec3> same(5, Vec3(1, 2, 3));
  EXPECT_FALSE(umeyama_align(same, same, false));
  EXPECT_FALSE(umeyama_align(same, std::vector<Vec3>(4, Vec3::Zero()), false));
}

TEST(Ate, RigidlyMovedEstimateHasZeroErrorAfterSe3Alignment) {
  const auto gt = helix(200);
  std::vector<StampedPose> est = gt;
  const Iso3 t = some_transform();
  for (auto& p : est) p.T_world_body = t * p.T_world_body;  // another world frame
  auto ate = compute_ate(est, gt, false);
  ASSERT_TRUE(ate);
  EXPECT_LT(ate->rmse_m, 1e-9);
  EXPECT_LT(ate->max_m, 1e-9);
  EXPECT_EQ(ate->pairs, 200u);
  for (double seg : {1.0, 5.0}) {
    const RpeResult r = compute_rpe(est, gt, seg);
    EXPECT_GT(r.segments, 10u);
    EXPECT_LT(r.trans_rmse_m, 1e-9);
    EXPECT_LT(r.rot_rmse_deg, 1e-6);
  }
}

TEST(Ate, ScaledEstimateNeedsSim3) {
  const auto gt = helix(200);
  std::vector<StampedPose> est = gt;
  const Iso3 t = some_transform();
  for (auto& p : est) {
    p.T_world_body = t * p.T_world_body;
    p.T_world_body.translation() *= 2.0;  // monocular: metric scale unknown
  }
  auto se3 = compute_ate(est, gt, false);
  auto sim3 = compute_ate(est, gt, true);
  ASSERT_TRUE(se3 && sim3);
  EXPECT_GT(se3->rmse_m, 1.0);
  EXPECT_LT(sim3->rmse_m, 1e-9);
  EXPECT_NEAR(sim3->alignment.scale, 0.5, 1e-12);
  // RPE with the alignment's scale is exact again.
  EXPECT_LT(compute_rpe(est, gt, 2.0, sim3->alignment.scale).trans_rmse_m, 1e-9);
}

TEST(Ate, ScaleDriftOnALineHasTheClosedFormError) {
  // Estimate x = 1.1·x_true. Best rigid fit leaves e_i = 0.1·(x_i − mean x): RMSE = 0.1·std(x).
  const int n = 81;  // 0 … 10 m
  const auto gt = line(n, 1.0);
  const auto est = line(n, 1.1);
  double mean = 0.0;
  for (const auto& p : gt) mean += p.T_world_body.translation().x() / n;
  double var = 0.0;
  for (const auto& p : gt) var += std::pow(p.T_world_body.translation().x() - mean, 2) / n;
  auto ate = compute_ate(est, gt, false);
  ASSERT_TRUE(ate);
  EXPECT_NEAR(ate->rmse_m, 0.1 * std::sqrt(var), 1e-9);
  EXPECT_NEAR(ate->max_m, 0.1 * 5.0, 1e-9);  // the ends are 5 m from the middle
  EXPECT_NEAR(ate->median_m, 0.1 * 2.5, 1e-9);
  auto sim3 = compute_ate(est, gt, true);
  ASSERT_TRUE(sim3);
  EXPECT_NEAR(sim3->alignment.scale, 1.0 / 1.1, 1e-12);
  EXPECT_LT(sim3->rmse_m, 1e-9);
}

TEST(Rpe, ScaleDriftGivesTenPercentOfEverySegment) {
  const auto gt = line(81, 1.0);
  const auto est = line(81, 1.1);
  const RpeResult r1 = compute_rpe(est, gt, 1.0);
  EXPECT_EQ(r1.segments, 73u);  // starts at 0 … 9 m
  EXPECT_NEAR(r1.trans_rmse_m, 0.1, 1e-12);
  EXPECT_NEAR(r1.trans_mean_m, 0.1, 1e-12);
  EXPECT_NEAR(r1.trans_mean_percent, 10.0, 1e-9);
  EXPECT_NEAR(r1.rot_rmse_deg, 0.0, 1e-12);
  const RpeResult r5 = compute_rpe(est, gt, 5.0);
  EXPECT_EQ(r5.segments, 41u);
  EXPECT_NEAR(r5.trans_rmse_m, 0.5, 1e-12);
  EXPECT_EQ(compute_rpe(est, gt, 20.0).segments, 0u);  // longer than the flight
  EXPECT_NEAR(compute_rpe(est, gt, 1.0, 1.0 / 1.1).trans_rmse_m, 0.0, 1e-12);
}

TEST(Rpe, HeadingDriftShowsAsRotationErrorPerSegment) {
  const auto gt = line(81, 1.0);
  auto est = gt;
  for (size_t i = 0; i < est.size(); ++i) {
    est[i].T_world_body.linear() =
        Eigen::AngleAxisd(0.01 * static_cast<double>(i), Vec3::UnitZ()).toRotationMatrix();
  }
  // A 1 m segment spans 8 poses: 0.08 rad of relative heading error.
  const RpeResult r = compute_rpe(est, gt, 1.0);
  EXPECT_NEAR(r.rot_rmse_deg, 0.08 * 180.0 / M_PI, 1e-9);
}

}  // namespace
}  // namespace vn::app
