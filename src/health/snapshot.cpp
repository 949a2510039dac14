#include "health/snapshot.hpp"

#include <algorithm>
#include <cmath>

namespace vn::health {
namespace {

template <class T>
nlohmann::json or_null(const std::optional<T>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

nlohmann::json to_json(const PreArmReport& r) {
  nlohmann::json checks = nlohmann::json::array();
  for (const auto& c : r.checks) {
    checks.push_back(
        {{"id", c.id}, {"severity", std::string(to_string(c.severity))}, {"detail", c.detail}});
  }
  return {{"mode", r.mode}, {"armable", r.armable}, {"checks", checks}};
}

nlohmann::json to_json(const HealthSnapshot& s) {
  nlohmann::json j;
  j["opticalFlowSupported"] = or_null(s.optical_flow_supported);
  j["vioSupported"] = or_null(s.vio_supported);
  j["rangefinderTopology"] = or_null(s.rangefinder_topology);
  j["recommendedCameraId"] = or_null(s.recommended_camera_id);
  j["flowQuality"] = or_null(s.flow_quality);
  j["flowRateHz"] = or_null(s.flow_rate_hz);
  j["flowDistanceM"] = or_null(s.flow_distance_m);
  j["vioState"] = or_null(s.vio_state);
  j["vioResetCounter"] = or_null(s.vio_reset_counter);
  j["vioQuality"] = or_null(s.vio_quality);
  j["companionState"] = or_null(s.companion_state);
  j["mode"] = or_null(s.mode);
  j["availableEstimators"] = s.available_estimators;
  j["estimatorState"] = or_null(s.estimator_state);
  j["flowScaleSource"] = or_null(s.flow_scale_source);
  j["imuSource"] = or_null(s.imu_source);
  j["imuRateHz"] = or_null(s.imu_rate_hz);
  j["cameraImuSyncOffsetMs"] = or_null(s.camera_imu_sync_offset_ms);
  j["cameraIntrinsicsLoaded"] = or_null(s.camera_intrinsics_loaded);
  j["preArmReport"] = s.pre_arm_report ? to_json(*s.pre_arm_report) : nlohmann::json(nullptr);
  j["suggestedMode"] = or_null(s.suggested_mode);
  j["suggestedModeReason"] = or_null(s.suggested_mode_reason);
  j["detectedCameraCount"] = or_null(s.detected_camera_count);
  j["detectedRangefinderDriver"] = or_null(s.detected_rangefinder_driver);
  j["estimatorFeatureCount"] = or_null(s.estimator_feature_count);
  j["estimatorDriftEstimateM"] = or_null(s.estimator_drift_estimate_m);
  j["fcLinkAlive"] = or_null(s.fc_link_alive);
  j["fcHeartbeatAgeMs"] = or_null(s.fc_heartbeat_age_ms);
  return j;
}

int vio_quality_percent(EstimatorState state, const VioOutput& vio, double sigma_zero_m,
                        int features_full) {
  if (state != EstimatorState::kConverged && state != EstimatorState::kConverging) return 0;
  const double var = vio.pose_covariance.topLeftCorner<3, 3>().trace() / 3.0;
  if (!std::isfinite(var) || var < 0.0 || sigma_zero_m <= 0.0 || features_full <= 0) return 0;
  const double from_sigma = std::clamp(1.0 - std::sqrt(var) / sigma_zero_m, 0.0, 1.0);
  const double from_features =
      std::clamp(static_cast<double>(vio.feature_count) / features_full, 0.0, 1.0);
  const double q =
      100.0 * from_sigma * from_features * (state == EstimatorState::kConverging ? 0.5 : 1.0);
  return static_cast<int>(std::lround(q));
}

}  // namespace vn::health
