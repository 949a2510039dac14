#pragma once
// `vision-nav replay DIR`: runs the estimator of a mode on a recorded EuRoC/ASL dataset as fast
// as possible and, when the dataset has ground truth, scores it (flow: horizontal velocity RMS
// and valid fraction; VIO: ATE after SE(3)/Sim(3) Umeyama alignment and RPE over fixed segment
// lengths, as rpg_trajectory_evaluation and evo compute them). Also renders an SVG plot.

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/config.hpp"
#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::app {

// ---- trajectory evaluation (pure) ----------------------------------------------------------

/// A similarity transform p' = s·R·p + t.
struct Sim3 {
  double scale{1.0};                ///< s (1 for SE(3))
  Mat3 rotation{Mat3::Identity()};  ///< R
  Vec3 translation{Vec3::Zero()};   ///< t
  [[nodiscard]] Vec3 apply(const Vec3& p) const { return scale * (rotation * p) + translation; }
};

/// Umeyama's least-squares transform taking `source` points onto `target` (same length >= 3);
/// with_scale = false gives SE(3). Errors on degenerate input (too few or coincident points).
Result<Sim3> umeyama_align(const std::vector<Vec3>& source, const std::vector<Vec3>& target,
                           bool with_scale);

/// One timed pose.
struct StampedPose {
  int64_t t_ns{0};                      ///< time [ns]
  Iso3 T_world_body{Iso3::Identity()};  ///< pose
};

/// Absolute trajectory error of estimate vs truth (paired by index) after alignment.
struct AteResult {
  Sim3 alignment;                ///< estimate → truth transform that was applied
  size_t pairs{0};               ///< poses compared
  double rmse_m{0.0};            ///< RMS position error [m]
  double mean_m{0.0};            ///< mean position error [m]
  double median_m{0.0};          ///< median position error [m]
  double max_m{0.0};             ///< worst position error [m]
  std::vector<double> errors_m;  ///< per-pair error [m], in input order
};

/// ATE over paired poses (estimate[i] ↔ truth[i]).
Result<AteResult> compute_ate(const std::vector<StampedPose>& estimate,
                              const std::vector<StampedPose>& truth, bool with_scale);

/// Least-squares rotation about world z plus translation (4-DOF, scale 1) taking `source` onto
/// `target`: the alignment for visual-inertial odometry, whose roll, pitch and scale are
/// observable (gravity, IMU) and only position and yaw are not (rpg_trajectory_evaluation's
/// "posyaw"). Errors on mismatched sizes, < 2 pairs, or no horizontal extent.
Result<Sim3> align_position_yaw(const std::vector<Vec3>& source, const std::vector<Vec3>& target);

/// ATE over paired poses after position+yaw (4-DOF) alignment.
Result<AteResult> compute_ate_yaw(const std::vector<StampedPose>& estimate,
                                  const std::vector<StampedPose>& truth);

/// Relative pose error over one segment length.
struct RpeResult {
  double segment_m{0.0};           ///< travelled ground-truth distance per segment [m]
  size_t segments{0};              ///< segments evaluated (0: trajectory shorter than this)
  double trans_rmse_m{0.0};        ///< RMS translation error of the relative motion [m]
  double trans_mean_m{0.0};        ///< mean translation error [m]
  double trans_mean_percent{0.0};  ///< mean translation error / segment length [%]
  double rot_rmse_deg{0.0};        ///< RMS rotation error of the relative motion [deg]
};

/// RPE: for each start pose i, the first pose j whose ground-truth path length from i reaches
/// segment_m; error E = (T_gt_i⁻¹ T_gt_j)⁻¹ (T_est_i⁻¹ T_est_j) with estimate translations scaled
/// by `scale` (the Sim(3) scale, 1 for SE(3)).
RpeResult compute_rpe(const std::vector<StampedPose>& estimate,
                      const std::vector<StampedPose>& truth, double segment_m, double scale = 1.0);

// ---- replay ---------------------------------------------------------------------------------

/// Options of a replay run.
struct ReplayOptions {
  std::filesystem::path dir;                ///< dataset folder (holds mav0/)
  Config config;                            ///< mode and estimator settings
  std::optional<CameraCalibration> camera;  ///< overrides mav0/cam0/sensor.yaml
  bool align_sim3{false};                   ///< VIO: Sim(3) alignment (monocular, no metric scale)
  bool vio_align_position_yaw{true};        ///< VIO: 4-DOF position+yaw alignment; false = SE(3)
  std::vector<double> rpe_segments_m{1.0, 2.0, 5.0, 10.0};  ///< RPE segment lengths [m]
  double progress_interval_s{1.0};        ///< dataset seconds between progress callbacks
  int64_t max_truth_gap_ns{100'000'000};  ///< truth samples further apart are not interpolated
};

/// Progress of a replay, reported every progress_interval_s of dataset time and at the end.
struct ReplayProgress {
  double t_s{0.0};          ///< dataset time since its first event [s]
  double duration_s{0.0};   ///< dataset length [s]
  int64_t frames{0};        ///< frames fed so far
  int64_t total_frames{0};  ///< frames in the dataset
  int64_t outputs{0};       ///< estimator outputs so far
};

/// One point of the flow plot (velocities in body FRD, horizontal).
struct FlowPlotSample {
  double t_s{0.0};               ///< dataset time [s]
  std::optional<Vec2> estimate;  ///< flow-derived velocity [m/s] when valid
  std::optional<Vec2> truth;     ///< ground-truth velocity [m/s] when available
};

/// One point of the VIO plot.
struct VioPlotSample {
  double t_s{0.0};      ///< dataset time [s]
  Vec3 estimate_m;      ///< aligned estimated position [m]
  Vec3 truth_m;         ///< ground-truth position [m]
  double error_m{0.0};  ///< |estimate − truth| [m]
};

/// What a replay found.
struct ReplayReport {
  std::string dataset;                     ///< folder replayed
  std::string mode;                        ///< config mode
  std::string estimator_id;                ///< registry id of the estimator
  bool has_ground_truth{false};            ///< dataset carries ground truth
  bool calibration_from_dataset{false};    ///< intrinsics came from sensor.yaml
  double duration_s{0.0};                  ///< dataset time covered [s]
  double wall_s{0.0};                      ///< processing time [s]
  int64_t frames{0};                       ///< frames fed
  int64_t imu_samples{0};                  ///< IMU samples fed
  int64_t range_readings{0};               ///< range readings fed
  int64_t frames_skipped{0};               ///< unreadable images + non-increasing rows
  int64_t outputs{0};                      ///< outputs produced
  int64_t flow_outputs{0};                 ///< outputs with the flow half
  int64_t valid_flow_outputs{0};           ///< flow outputs with quality > 0
  std::optional<double> valid_fraction;    ///< valid / flow outputs
  int64_t velocity_pairs{0};               ///< valid flow outputs that had truth to compare
  std::optional<double> velocity_rms_m_s;  ///< RMS horizontal velocity error [m/s]
  std::optional<double> velocity_max_m_s;  ///< worst horizontal velocity error [m/s]
  int64_t vio_outputs{0};                  ///< outputs with the VIO half
  std::optional<AteResult> ate;            ///< VIO absolute trajectory error
  std::string alignment;                   ///< VIO: "position+yaw", "SE(3)" or "Sim(3)"
  std::vector<RpeResult> rpe;              ///< VIO relative pose error per segment length
  std::vector<std::string> warnings;      ///< things the user must know (placeholder intrinsics…)
  std::vector<FlowPlotSample> flow_plot;  ///< per flow output, for --plot
  std::vector<VioPlotSample> vio_plot;    ///< per matched VIO output, for --plot
};

/// Runs the replay; `on_progress` may be empty.
Result<ReplayReport> run_replay(const ReplayOptions& options,
                                const std::function<void(const ReplayProgress&)>& on_progress);

/// Human summary (multi-line).
std::string format_replay(const ReplayReport& report);
/// One-line progress text ("replay  42% 12.6/30.0 s  378 frames  120 outputs").
std::string format_progress(const ReplayProgress& progress);
/// Report as JSON (camelCase; unknown values null; plot series left out).
std::string replay_json(const ReplayReport& report);
/// SVG plot: flow → velocity over time (estimate vs truth, both axes); VIO → trajectory from
/// above plus position error over time. Hand-written SVG, no dependencies.
std::string replay_svg(const ReplayReport& report);

}  // namespace vn::app
