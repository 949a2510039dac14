#pragma once
// PreArmGate: may the vehicle arm on this mode right now, and if not, why (DESIGN §4).
// A pure function of a snapshot of the live state: no I/O, never blocks.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/records.hpp"

namespace vn::health {

/// How a check stands: passed, waiting for data or convergence, or failed.
enum class CheckSeverity { kOk, kPending, kBlocking };
/// Wire name ("ok", "pending", "blocking").
std::string_view to_string(CheckSeverity severity);

/// One pre-arm check.
struct PreArmCheck {
  std::string id;                                   ///< stable id, e.g. "flow_quality"
  CheckSeverity severity{CheckSeverity::kPending};  ///< outcome
  std::string detail;                               ///< operator-readable reason, with the numbers
};

/// The gate's verdict for one mode.
struct PreArmReport {
  std::string mode;                 ///< the mode evaluated (as given)
  bool armable{false};              ///< true only when every check is ok
  std::vector<PreArmCheck> checks;  ///< in a fixed order, each id once
};

/// Thresholds of the gate (defaults from DESIGN §4).
struct PreArmOptions {
  int flow_quality_min{50};                   ///< flow gate (config flow_quality_min), 0–255
  int vio_feature_floor{20};                  ///< fewest tracked features for VIO
  double sync_offset_red_ms{30.0};            ///< camera-IMU sync worse than this blocks
  int64_t rangefinder_stale_ns{500'000'000};  ///< a rangefinder silent this long blocks
  int64_t output_stale_ns{500'000'000};   ///< no estimator output this long: companion not active
  int64_t scale_stale_ns{2'000'000'000};  ///< a scale pick older than this is no scale source
  int64_t imu_stale_ns{250'000'000};      ///< no IMU sample this long (≥ 25 at 100 Hz): no gyro
  /// FC heartbeats come at 1 Hz: one missed plus jitter means the link (or the FC) is gone.
  int64_t fc_heartbeat_stale_ns{1'500'000'000};
  /// A link that streams telemetry is judged faster: silent for this many typical gaps…
  double fc_quiet_gap_factor{20.0};
  int64_t fc_quiet_min_ns{500'000'000};  ///< …but never less than this
};

/// What the gate looks at; every time is monotonic ns, and `now_ns` is the evaluation time.
struct PreArmInputs {
  std::string mode;                                      ///< config mode name (unknown names block)
  int64_t now_ns{0};                                     ///< evaluation time
  bool pipeline_running{false};                          ///< capture + estimator threads alive
  std::optional<int64_t> last_output_ns;                 ///< time of the latest estimator output
  EstimatorState estimator_state{EstimatorState::kOff};  ///< latest estimator state
  bool estimator_recovering{false};      ///< it failed since it last converged: init is a restart
  std::optional<int> flow_quality;       ///< latest flow quality (0–255)
  bool rangefinder_healthy{false};       ///< driver reports healthy (not just configured)
  std::optional<int64_t> last_range_ns;  ///< time of the latest VALID range reading
  std::string rangefinder_problem;       ///< why no valid reading now (noisy, out of range…)
  std::optional<ScalePick> scale_pick;   ///< latest scale ladder pick
  std::optional<int64_t> scale_pick_ns;  ///< time of that pick
  bool intrinsics_loaded{false};         ///< a real (non-placeholder) calibration is loaded
  bool extrinsics_loaded{false};         ///< T_cam_imu is from a calibration
  std::optional<double> sync_offset_ms;  ///< measured camera-IMU sync residual
  std::optional<int> feature_count;      ///< latest tracked feature count
  std::optional<int64_t> last_frame_ns;  ///< when the estimator last got a camera frame
  std::string camera_problem;            ///< the camera's last error while it is down ("" = none)
  std::optional<int64_t> last_imu_ns;    ///< arrival of the newest IMU sample
  std::optional<int64_t> last_fc_heartbeat_ns;  ///< arrival of the FC autopilot's last HEARTBEAT
  std::optional<int64_t> last_fc_frame_ns;      ///< arrival of the FC's last frame of any kind
  std::optional<int64_t> fc_frame_gap_ns;       ///< typical gap between the FC's frames
  bool fc_link_observable{true};  ///< false: the link carries no heartbeat (iNav's MSP)
};

/// The fc_link check alone (the snapshot's fcLinkAlive, whatever the mode).
PreArmCheck check_fc_link(const PreArmInputs& inputs, const PreArmOptions& options = {});

/// Evaluates the gate for inputs.mode.
PreArmReport evaluate_prearm(const PreArmInputs& inputs, const PreArmOptions& options = {});

}  // namespace vn::health
