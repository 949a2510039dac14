#pragma once
// The health snapshot (DESIGN §4): what the operator and the ground station see, once a second.
// Every field is optional; unknown fields serialise as JSON null, never as a guess.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/records.hpp"
#include "health/prearm.hpp"

namespace vn::health {

/// One health snapshot. Field names mirror the JSON keys (camelCase there).
struct HealthSnapshot {
  std::optional<bool> optical_flow_supported;        ///< a downward camera (and estimator) exist
  std::optional<bool> vio_supported;                 ///< camera + IMU + a VIO engine exist
  std::optional<std::string> rangefinder_topology;   ///< companion | fc | both | none
  std::optional<std::string> recommended_camera_id;  ///< device of the camera to use
  std::optional<int> flow_quality;                   ///< latest flow quality 0–255
  std::optional<double> flow_rate_hz;                ///< flow outputs per second, measured
  std::optional<double> flow_distance_m;             ///< height used by the latest flow output
  std::optional<std::string> vio_state;              ///< VIO estimator state
  std::optional<int> vio_reset_counter;              ///< VIO resets so far
  std::optional<int> vio_quality;                    ///< 0–100 confidence of VIO
  std::optional<std::string> companion_state;        ///< standby | active | critical | terminating
  std::optional<std::string> mode;                   ///< mode running now (after auto-flip)
  std::vector<std::string> available_estimators;     ///< modes that can really run here
  std::optional<std::string> estimator_state;        ///< from the estimator itself
  std::optional<std::string> flow_scale_source;      ///< from the latest flow output
  std::optional<std::string> imu_source;             ///< which IMU source is live
  std::optional<double> imu_rate_hz;                 ///< measured IMU rate
  std::optional<double> camera_imu_sync_offset_ms;   ///< measured sync residual
  std::optional<bool> camera_intrinsics_loaded;      ///< a real calibration is loaded
  std::optional<PreArmReport> pre_arm_report;        ///< the gate's verdict on the same tick
  std::optional<std::string> suggested_mode;         ///< autodetect's suggestion
  std::optional<std::string> suggested_mode_reason;  ///< why
  std::optional<int> detected_camera_count;          ///< cameras found at start-up
  std::optional<std::string> detected_rangefinder_driver;  ///< driver found by probing
  std::optional<int> estimator_feature_count;              ///< features tracked now
  std::optional<double> estimator_drift_estimate_m;        ///< estimator's own drift guess
  // Beyond DESIGN §4 (issue 12): whether the flight controller is still heard.
  std::optional<bool> fc_link_alive;          ///< the pre-arm fc_link check passes
  std::optional<double> fc_heartbeat_age_ms;  ///< since the FC autopilot's last HEARTBEAT [ms]
};

/// vioQuality 0–100 from the estimator's own figures: 0 unless converging/converged; otherwise
/// the position standard deviation (100 at 0, 0 at `sigma_zero_m`) scaled by how many features
/// back it (full at `features_full`); halved while converging. Never a constant guess.
int vio_quality_percent(EstimatorState state, const VioOutput& vio, double sigma_zero_m = 0.5,
                        int features_full = 40);

/// The snapshot as JSON, every key present (null when unknown).
nlohmann::json to_json(const HealthSnapshot& snapshot);
/// A pre-arm report as JSON {mode, armable, checks[{id, severity, detail}]}.
nlohmann::json to_json(const PreArmReport& report);

}  // namespace vn::health
