#include "app/sim_run.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <thread>

#include "estimators/registry.hpp"
#include "sim/calibration.hpp"

namespace vn::app {
namespace {

estimators::EstimatorParams params_from(const SimRunOptions& o, const sim::Simulator& simulator) {
  estimators::EstimatorParams p;
  p.config = o.config;
  // The simulator knows its true mount and offset: an estimator run here gets a perfect
  // calibration.
  p.camera = sim::calibration_of(simulator.options());
  return p;
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// Horizontal velocity of the truth in body FRD axes.
Vec2 truth_velocity_frd(const sim::GroundTruth& truth) {
  const Vec3 v_body_flu = truth.T_world_body.linear().transpose() * truth.v_world_m_s;
  return {v_body_flu.x(), -v_body_flu.y()};
}

}  // namespace

std::optional<Vec2> flow_velocity_frd_m_s(const FlowOutput& f) {
  if (f.flow_distance_m <= 0.0 || f.integration_time_us <= 0) return std::nullopt;
  const double dt_s = static_cast<double>(f.integration_time_us) * 1e-6;
  const double h = f.flow_distance_m;
  return Vec2(h * (f.integrated_y - f.integrated_ygyro) / dt_s,
              -h * (f.integrated_x - f.integrated_xgyro) / dt_s);
}

Result<SimSummary> run_sim(const SimRunOptions& o,
                           const std::function<void(const SimStatus&)>& on_status) {
  auto created = sim::Simulator::create(o.sim);
  if (!created) return tl::unexpected(created.error());
  sim::Simulator& simulator = *created;

  auto est_made = estimators::create_for_mode(params_from(o, simulator));
  if (!est_made) return tl::unexpected(est_made.error());
  auto& est = *est_made;

  SimSummary s;
  s.estimator_id = std::string(est->id());
  s.mode = std::string(to_string(o.config.mode));

  double sq_err_sum = 0.0;
  int64_t err_count = 0;
  double max_err = 0.0;
  double quality_sum = 0.0;
  double render_ms_sum = 0.0;
  double est_ms_sum = 0.0;

  SimStatus status;
  status.estimator_id = s.estimator_id;
  const int64_t start_ns = simulator.start_ns();
  const int64_t shift_ns = s_to_ns(o.sim.timeshift_cam_imu_s);
  const int64_t status_every_ns = s_to_ns(o.status_interval_s);
  int64_t next_status_ns = start_ns + status_every_ns;
  int64_t outputs_at_last_status = 0;
  const auto wall_start = std::chrono::steady_clock::now();

  while (true) {
    const auto t_render = std::chrono::steady_clock::now();
    auto sf = simulator.next_frame();
    if (!sf) break;
    render_ms_sum += ms_since(t_render);
    const int64_t t_frame_ns = sf->frame.t_exposure_ns;

    if (o.realtime) {
      const auto due = wall_start + std::chrono::nanoseconds(t_frame_ns - start_ns);
      std::this_thread::sleep_until(due);
    }

    // Sensor samples covering the frame go in first, as the pipeline delivers them: the frame
    // shows IMU time t_cam + shift, and the aligner interpolates, so include two IMU periods past.
    const int64_t imu_margin_ns = 2 * s_to_ns(1.0 / o.sim.imu_rate_hz);
    for (const auto& imu :
         simulator.imu_until(t_frame_ns + std::max<int64_t>(0, shift_ns) + imu_margin_ns)) {
      est->add_imu(imu);
      ++s.imu_samples;
    }
    for (const auto& range : simulator.range_until(t_frame_ns)) {
      est->add_range(range);
      ++s.range_readings;
    }

    const auto t_est = std::chrono::steady_clock::now();
    auto out = est->add_frame(sf->frame);
    const double est_ms = ms_since(t_est);
    est_ms_sum += est_ms;
    s.max_estimator_ms = std::max(s.max_estimator_ms, est_ms);
    ++s.frames;

    if (out) {
      ++s.outputs;
      status.state = out->state;
      status.feature_count = out->feature_count;
      if (out->flow) {
        ++s.flow_outputs;
        status.flow_quality = out->flow->flow_quality;
        quality_sum += out->flow->flow_quality;
        if (out->flow->flow_quality > 0) {
          ++s.valid_flow_outputs;
          if (auto v = flow_velocity_frd_m_s(*out->flow)) {
            // Score against the truth at the output's sample time on the IMU (truth) clock.
            const Vec2 err = *v - truth_velocity_frd(simulator.truth_at(out->t_ns + shift_ns));
            sq_err_sum += err.squaredNorm();
            ++err_count;
            max_err = std::max(max_err, err.norm());
            status.velocity_error_m_s = err.norm();
          }
        }
      } else {
        status.flow_quality = 0;
      }
    }

    s.duration_s = ns_to_s(t_frame_ns - start_ns);
    if (t_frame_ns >= next_status_ns) {
      status.t_s = s.duration_s;
      status.output_rate_hz =
          static_cast<double>(s.outputs - outputs_at_last_status) / o.status_interval_s;
      outputs_at_last_status = s.outputs;
      if (on_status) on_status(status);
      next_status_ns += status_every_ns;
    }
  }

  if (s.frames > 0) {
    s.mean_render_ms = render_ms_sum / static_cast<double>(s.frames);
    s.mean_estimator_ms = est_ms_sum / static_cast<double>(s.frames);
  }
  if (s.flow_outputs > 0) s.mean_flow_quality = quality_sum / static_cast<double>(s.flow_outputs);
  if (err_count > 0) {
    s.velocity_rms_m_s = std::sqrt(sq_err_sum / static_cast<double>(err_count));
    s.velocity_max_m_s = max_err;
  }
  return s;
}

std::string format_status(const SimStatus& st) {
  const std::string err =
      st.velocity_error_m_s ? fmt::format("{:.3f} m/s", *st.velocity_error_m_s) : "n/a";
  return fmt::format(
      "t={:6.1f}s  est={}  state={:<10} quality={:3d}  features={:3d}  rate={:5.1f} Hz  vel_err={}",
      st.t_s, st.estimator_id, to_string(st.state), st.flow_quality, st.feature_count,
      st.output_rate_hz, err);
}

std::string format_summary(const SimSummary& s) {
  const auto opt = [](const std::optional<double>& v) {
    return v ? fmt::format("{:.4f} m/s", *v) : "n/a";
  };
  const double valid_pct = s.flow_outputs > 0 ? 100.0 * static_cast<double>(s.valid_flow_outputs) /
                                                    static_cast<double>(s.flow_outputs)
                                              : 0.0;
  if (s.latency_exposure_to_estimate_ms) {
    // A service run: the pipeline's own latency replaces the in-process cost figures.
    return fmt::format(
        "summary: mode={} running={}\n"
        "  simulated:   {:.1f} s, {} frames estimated ({} dropped), {} IMU samples, {} range "
        "readings\n"
        "  outputs:     {} ({} flow, {} valid = {:.1f}%), {} sent to the autopilot, mean flow "
        "quality {:.1f}\n"
        "  velocity:    RMS error {}, max error {}\n"
        "  latency:     exposure -> estimate {:.2f} ms mean, exposure -> link {:.2f} ms worst",
        s.mode, s.estimator_id, s.duration_s, s.frames, s.frames_dropped.value_or(0), s.imu_samples,
        s.range_readings, s.outputs, s.flow_outputs, s.valid_flow_outputs, valid_pct,
        s.published.value_or(0), s.mean_flow_quality, opt(s.velocity_rms_m_s),
        opt(s.velocity_max_m_s), *s.latency_exposure_to_estimate_ms,
        s.latency_exposure_to_link_max_ms.value_or(0.0));
  }
  return fmt::format(
      "summary: mode={} estimator={}\n"
      "  simulated:   {:.1f} s, {} frames, {} IMU samples, {} range readings\n"
      "  outputs:     {} ({} flow, {} valid = {:.1f}%), mean flow quality {:.1f}\n"
      "  velocity:    RMS error {}, max error {}\n"
      "  cost/frame:  render {:.2f} ms, estimator {:.2f} ms (max {:.2f} ms)",
      s.mode, s.estimator_id, s.duration_s, s.frames, s.imu_samples, s.range_readings, s.outputs,
      s.flow_outputs, s.valid_flow_outputs, valid_pct, s.mean_flow_quality, opt(s.velocity_rms_m_s),
      opt(s.velocity_max_m_s), s.mean_render_ms, s.mean_estimator_ms, s.max_estimator_ms);
}

std::string summary_json(const SimSummary& s) {
  nlohmann::json j;
  j["mode"] = s.mode;
  j["estimator"] = s.estimator_id;
  j["durationS"] = s.duration_s;
  j["frames"] = s.frames;
  j["imuSamples"] = s.imu_samples;
  j["rangeReadings"] = s.range_readings;
  j["outputs"] = s.outputs;
  j["flowOutputs"] = s.flow_outputs;
  j["validFlowOutputs"] = s.valid_flow_outputs;
  j["meanFlowQuality"] = s.mean_flow_quality;
  j["velocityRmsMS"] =
      s.velocity_rms_m_s ? nlohmann::json(*s.velocity_rms_m_s) : nlohmann::json(nullptr);
  j["velocityMaxMS"] =
      s.velocity_max_m_s ? nlohmann::json(*s.velocity_max_m_s) : nlohmann::json(nullptr);
  j["meanRenderMs"] = s.mean_render_ms;
  j["meanEstimatorMs"] = s.mean_estimator_ms;
  j["maxEstimatorMs"] = s.max_estimator_ms;
  const auto or_null = [](const auto& v) {
    return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
  };
  j["latencyExposureToEstimateMs"] = or_null(s.latency_exposure_to_estimate_ms);
  j["latencyExposureToLinkMaxMs"] = or_null(s.latency_exposure_to_link_max_ms);
  j["framesDropped"] = or_null(s.frames_dropped);
  j["published"] = or_null(s.published);
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);  // paths may not be UTF-8
}

}  // namespace vn::app
