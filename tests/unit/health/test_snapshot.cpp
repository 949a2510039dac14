#include <gtest/gtest.h>

#include <limits>

#include "health/snapshot.hpp"

namespace vn::health {
namespace {

const char* const kKeys[] = {"opticalFlowSupported",
                             "vioSupported",
                             "rangefinderTopology",
                             "recommendedCameraId",
                             "flowQuality",
                             "flowRateHz",
                             "flowDistanceM",
                             "vioState",
                             "vioResetCounter",
                             "vioQuality",
                             "companionState",
                             "mode",
                             "availableEstimators",
                             "estimatorState",
                             "flowScaleSource",
                             "imuSource",
                             "imuRateHz",
                             "cameraImuSyncOffsetMs",
                             "cameraIntrinsicsLoaded",
                             "preArmReport",
                             "suggestedMode",
                             "suggestedModeReason",
                             "detectedCameraCount",
                             "detectedRangefinderDriver",
                             "estimatorFeatureCount",
                             "estimatorDriftEstimateM",
                             "fcLinkAlive",
                             "fcHeartbeatAgeMs"};

TEST(HealthSnapshot, EveryDesignFieldPresentAndNullWhenUnknown) {
  const auto j = to_json(HealthSnapshot{});
  EXPECT_EQ(j.size(), std::size(kKeys));
  for (const char* k : kKeys) {
    ASSERT_TRUE(j.contains(k)) << k;
    if (std::string(k) == "availableEstimators") {
      EXPECT_TRUE(j[k].is_array());
      EXPECT_TRUE(j[k].empty());
    } else {
      EXPECT_TRUE(j[k].is_null()) << k;
    }
  }
}

TEST(HealthSnapshot, ValuesAndPreArmReportSerialise) {
  HealthSnapshot s;
  s.flow_quality = 180;
  s.flow_scale_source = "rangefinder";
  s.camera_intrinsics_loaded = false;
  s.available_estimators = {"off", "optical_flow"};
  PreArmReport r;
  r.mode = "optical_flow";
  r.armable = false;
  r.checks.push_back({"rangefinder", CheckSeverity::kBlocking, "no valid range for 0.80 s"});
  s.pre_arm_report = r;
  const auto j = to_json(s);
  EXPECT_EQ(j["flowQuality"], 180);
  EXPECT_EQ(j["flowScaleSource"], "rangefinder");
  EXPECT_EQ(j["cameraIntrinsicsLoaded"], false);  // known false is not null
  EXPECT_EQ(j["availableEstimators"], nlohmann::json::array({"off", "optical_flow"}));
  EXPECT_EQ(j["preArmReport"]["mode"], "optical_flow");
  EXPECT_EQ(j["preArmReport"]["armable"], false);
  ASSERT_EQ(j["preArmReport"]["checks"].size(), 1u);
  EXPECT_EQ(j["preArmReport"]["checks"][0]["id"], "rangefinder");
  EXPECT_EQ(j["preArmReport"]["checks"][0]["severity"], "blocking");
  EXPECT_EQ(j["preArmReport"]["checks"][0]["detail"], "no valid range for 0.80 s");
}

TEST(VioQuality, FollowsTheEstimatorsOwnCovarianceFeaturesAndState) {
  VioOutput v;
  v.pose_covariance = Mat6::Identity() * 0.01;  // σ = 0.1 m
  v.feature_count = 80;
  EXPECT_EQ(vio_quality_percent(EstimatorState::kConverged, v), 80);
  EXPECT_EQ(vio_quality_percent(EstimatorState::kConverging, v), 40);
  EXPECT_EQ(vio_quality_percent(EstimatorState::kInit, v), 0);
  EXPECT_EQ(vio_quality_percent(EstimatorState::kFailed, v), 0);
  v.feature_count = 10;  // a quarter of the features that make it full
  EXPECT_EQ(vio_quality_percent(EstimatorState::kConverged, v), 20);
  v.feature_count = 80;
  v.pose_covariance = Mat6::Identity() * 0.36;  // σ = 0.6 m: beyond the zero point
  EXPECT_EQ(vio_quality_percent(EstimatorState::kConverged, v), 0);
  v.pose_covariance = Mat6::Identity() * 0.01;
  v.pose_covariance(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(vio_quality_percent(EstimatorState::kConverged, v), 0);
}

}  // namespace
}  // namespace vn::health
