#pragma once
// `vision-nav sim`: runs the estimator of the chosen mode on the built-in simulator and scores
// it against ground truth.

#include <functional>
#include <optional>
#include <string>

#include "core/config.hpp"
#include "core/records.hpp"
#include "core/time.hpp"
#include "sim/simulator.hpp"

namespace vn::app {

/// Options of a simulator run.
struct SimRunOptions {
  sim::SimOptions sim;            ///< world, trajectory, sensors, duration, seed
  Config config;                  ///< mode and estimator settings (mode decides the estimator)
  bool realtime{true};            ///< pace frames at their timestamps (false = as fast as possible)
  double status_interval_s{1.0};  ///< how often on_status is called, in simulated seconds
};

/// One live status sample, emitted every status_interval_s of simulated time.
struct SimStatus {
  double t_s{0.0};                             ///< simulated time since start [s]
  std::string estimator_id;                    ///< registry id of the running estimator
  EstimatorState state{EstimatorState::kOff};  ///< estimator state at the last output
  int flow_quality{0};                         ///< last flow quality (0 if no flow output)
  int feature_count{0};                        ///< last feature count
  double output_rate_hz{0.0};  ///< outputs per simulated second over the last interval
  std::optional<double> velocity_error_m_s;  ///< |v_est − v_true| horizontal, last output
};

/// Result of a whole run.
struct SimSummary {
  std::string estimator_id;       ///< registry id of the estimator that ran
  std::string mode;               ///< config mode
  double duration_s{0.0};         ///< simulated time covered [s]
  int64_t frames{0};              ///< frames rendered and fed
  int64_t imu_samples{0};         ///< IMU samples fed
  int64_t range_readings{0};      ///< rangefinder readings fed
  int64_t outputs{0};             ///< outputs produced
  int64_t flow_outputs{0};        ///< outputs with the flow half
  int64_t valid_flow_outputs{0};  ///< flow outputs with quality > 0
  double mean_flow_quality{0.0};  ///< over flow outputs
  std::optional<double>
      velocity_rms_m_s;  ///< RMS horizontal velocity error over valid flow outputs
  std::optional<double> velocity_max_m_s;  ///< worst horizontal velocity error
  double mean_render_ms{0.0};              ///< simulator cost per frame [ms]
  double mean_estimator_ms{0.0};           ///< estimator cost per frame [ms]
  double max_estimator_ms{0.0};            ///< worst estimator frame [ms]
  /// Service runs: mean exposure → estimate and worst exposure → link [ms] (real pipeline).
  std::optional<double> latency_exposure_to_estimate_ms;
  std::optional<double> latency_exposure_to_link_max_ms;
  std::optional<int64_t> frames_dropped;  ///< service runs: frames replaced before estimation
  std::optional<int64_t> published;       ///< service runs: outputs the encoder sent to the FC
};

/// Horizontal body-FRD velocity [m/s] implied by a flow output (DESIGN §6):
/// vx = h·(int_y − int_ygyro)/dt, vy = −h·(int_x − int_xgyro)/dt. Nullopt without height or time.
std::optional<Vec2> flow_velocity_frd_m_s(const FlowOutput& flow);

/// Runs the simulation. `on_status` is called every status_interval_s of simulated time;
/// realtime runs sleep until each frame's time on the steady clock.
Result<SimSummary> run_sim(const SimRunOptions& options,
                           const std::function<void(const SimStatus&)>& on_status);

/// One-line human status ("t=3.0s est=optical_flow state=converged q=180 ...").
std::string format_status(const SimStatus& status);
/// Multi-line human summary.
std::string format_summary(const SimSummary& summary);
/// Summary as a JSON object (for scripts and tests).
std::string summary_json(const SimSummary& summary);

}  // namespace vn::app
