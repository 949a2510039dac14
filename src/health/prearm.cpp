#include "health/prearm.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "core/config.hpp"

namespace vn::health {
namespace {

double age_s(int64_t now_ns, int64_t t_ns) {
  return static_cast<double>(now_ns - t_ns) * 1e-9;
}

PreArmCheck companion_active(const PreArmInputs& in, const PreArmOptions& o) {
  // Name the part that stopped: the camera's own error (at once: frames will not come), or how
  // long frames have been missing.
  if (!in.camera_problem.empty()) {
    return {"companion_active", CheckSeverity::kBlocking,
            fmt::format("camera: {}", in.camera_problem)};
  }
  if (!in.pipeline_running) {
    if (in.last_frame_ns) {
      return {"companion_active", CheckSeverity::kBlocking,
              fmt::format("no camera frame for {:.2f} s", age_s(in.now_ns, *in.last_frame_ns))};
    }
    return {"companion_active", CheckSeverity::kBlocking, "pipeline not running"};
  }
  if (!in.last_output_ns)
    return {"companion_active", CheckSeverity::kPending, "no estimator output yet"};
  const int64_t age = in.now_ns - *in.last_output_ns;
  if (age > o.output_stale_ns) {
    return {"companion_active", CheckSeverity::kBlocking,
            fmt::format("no estimator output for {:.2f} s", age_s(in.now_ns, *in.last_output_ns))};
  }
  return {"companion_active", CheckSeverity::kOk, "estimator producing output"};
}

PreArmCheck flow_quality(const PreArmInputs& in, const PreArmOptions& o) {
  if (!in.flow_quality) return {"flow_quality", CheckSeverity::kPending, "no flow output yet"};
  if (*in.flow_quality < o.flow_quality_min) {
    return {"flow_quality", CheckSeverity::kBlocking,
            fmt::format("flow quality {} below the gate {}", *in.flow_quality, o.flow_quality_min)};
  }
  return {"flow_quality", CheckSeverity::kOk,
          fmt::format("flow quality {} ≥ {}", *in.flow_quality, o.flow_quality_min)};
}

PreArmCheck rangefinder(const PreArmInputs& in, const PreArmOptions& o) {
  const std::string why = in.rangefinder_problem.empty() ? "" : ": " + in.rangefinder_problem;
  if (!in.rangefinder_healthy)
    return {"rangefinder", CheckSeverity::kBlocking, "rangefinder not healthy" + why};
  if (!in.last_range_ns)
    return {"rangefinder", CheckSeverity::kBlocking, "no valid range reading yet" + why};
  if (in.now_ns - *in.last_range_ns > o.rangefinder_stale_ns) {
    return {"rangefinder", CheckSeverity::kBlocking,
            fmt::format("no valid range for {:.2f} s{}", age_s(in.now_ns, *in.last_range_ns), why)};
  }
  return {"rangefinder", CheckSeverity::kOk, "rangefinder healthy and fresh"};
}

PreArmCheck scale_source(const PreArmInputs& in, const PreArmOptions& o) {
  if (!in.scale_pick || !in.scale_pick_ns)
    return {"scale_source", CheckSeverity::kBlocking, "no height source"};
  if (in.now_ns - *in.scale_pick_ns > o.scale_stale_ns) {
    return {"scale_source", CheckSeverity::kBlocking,
            fmt::format("height source stale for {:.2f} s", age_s(in.now_ns, *in.scale_pick_ns))};
  }
  if (in.scale_pick->source == ScaleSourceKind::kStatic) {
    return {"scale_source", CheckSeverity::kBlocking,
            "only the static 1.5 m fallback height is available"};
  }
  return {"scale_source", CheckSeverity::kOk,
          fmt::format("height from {} ({:.2f} m)", to_string(in.scale_pick->source),
                      in.scale_pick->distance_m)};
}

PreArmCheck estimator_converged(const PreArmInputs& in, const PreArmOptions& /*o*/) {
  switch (in.estimator_state) {
    case EstimatorState::kConverged:
      return {"estimator_converged", CheckSeverity::kOk, "converged"};
    case EstimatorState::kInit:
    case EstimatorState::kConverging:
      // A restarted engine initialises as a new one does, but the operator must see the
      // failure, not a first start's "waiting" (a respawn can leave "failed" up for one frame).
      if (in.estimator_recovering) {
        return {"estimator_converged", CheckSeverity::kBlocking,
                fmt::format("estimator {} after a failure", to_string(in.estimator_state))};
      }
      return {"estimator_converged", CheckSeverity::kPending,
              fmt::format("estimator {}", to_string(in.estimator_state))};
    case EstimatorState::kOff:
    case EstimatorState::kDegraded:
    case EstimatorState::kFailed:
      break;
  }
  return {"estimator_converged", CheckSeverity::kBlocking,
          fmt::format("estimator {}", to_string(in.estimator_state))};
}

PreArmCheck intrinsics_loaded(const PreArmInputs& in, const PreArmOptions& /*o*/) {
  if (!in.intrinsics_loaded)
    return {"intrinsics_loaded", CheckSeverity::kBlocking, "no camera calibration loaded"};
  return {"intrinsics_loaded", CheckSeverity::kOk, "camera intrinsics loaded"};
}

PreArmCheck extrinsics_loaded(const PreArmInputs& in, const PreArmOptions& /*o*/) {
  if (!in.extrinsics_loaded)
    return {"extrinsics_loaded", CheckSeverity::kBlocking, "no camera-IMU extrinsics loaded"};
  return {"extrinsics_loaded", CheckSeverity::kOk, "camera-IMU extrinsics loaded"};
}

PreArmCheck sync_offset(const PreArmInputs& in, const PreArmOptions& o) {
  if (!in.sync_offset_ms)
    return {"sync_offset", CheckSeverity::kPending, "camera-IMU sync not measured yet"};
  if (!(std::abs(*in.sync_offset_ms) <= o.sync_offset_red_ms)) {
    return {"sync_offset", CheckSeverity::kBlocking,
            fmt::format("camera-IMU sync {:.1f} ms worse than {:.0f} ms", *in.sync_offset_ms,
                        o.sync_offset_red_ms)};
  }
  return {"sync_offset", CheckSeverity::kOk,
          fmt::format("camera-IMU sync {:.1f} ms", *in.sync_offset_ms)};
}

PreArmCheck feature_count(const PreArmInputs& in, const PreArmOptions& o) {
  if (!in.feature_count)
    return {"feature_count", CheckSeverity::kPending, "no features reported yet"};
  if (*in.feature_count < o.vio_feature_floor) {
    return {"feature_count", CheckSeverity::kBlocking,
            fmt::format("{} features tracked, need {}", *in.feature_count, o.vio_feature_floor)};
  }
  return {"feature_count", CheckSeverity::kOk,
          fmt::format("{} features tracked", *in.feature_count)};
}

PreArmCheck imu(const PreArmInputs& in, const PreArmOptions& o) {
  if (!in.last_imu_ns) {
    // Flow needs no IMU of ours (the autopilot compensates rotation with its own gyro); VIO does.
    const auto m = parse_mode(in.mode);
    if (m && !is_vio_mode(*m))
      return {"imu", CheckSeverity::kOk, "no IMU here: the autopilot's gyro compensates the flow"};
    return {"imu", CheckSeverity::kBlocking, "no IMU sample yet"};
  }
  if (in.now_ns - *in.last_imu_ns > o.imu_stale_ns) {
    return {"imu", CheckSeverity::kBlocking,
            fmt::format("no IMU sample for {:.2f} s", age_s(in.now_ns, *in.last_imu_ns))};
  }
  return {"imu", CheckSeverity::kOk, "IMU samples arriving"};
}

PreArmCheck fc_link(const PreArmInputs& in, const PreArmOptions& o) {
  if (!in.fc_link_observable) {
    return {"fc_link", CheckSeverity::kOk, "not judged: the MSP link to iNav carries no heartbeat"};
  }
  if (!in.last_fc_heartbeat_ns)
    return {"fc_link", CheckSeverity::kBlocking, "no heartbeat from the flight controller yet"};
  if (in.now_ns - *in.last_fc_heartbeat_ns > o.fc_heartbeat_stale_ns) {
    return {"fc_link", CheckSeverity::kBlocking,
            fmt::format("no heartbeat from the flight controller for {:.2f} s",
                        age_s(in.now_ns, *in.last_fc_heartbeat_ns))};
  }
  // A link streaming telemetry that went quiet is lost before the next heartbeat is due.
  if (in.last_fc_frame_ns && in.fc_frame_gap_ns && *in.fc_frame_gap_ns > 0) {
    const auto quiet = std::max(
        o.fc_quiet_min_ns,
        static_cast<int64_t>(o.fc_quiet_gap_factor * static_cast<double>(*in.fc_frame_gap_ns)));
    if (quiet < o.fc_heartbeat_stale_ns && in.now_ns - *in.last_fc_frame_ns > quiet) {
      return {"fc_link", CheckSeverity::kBlocking,
              fmt::format("nothing from the flight controller for {:.2f} s",
                          age_s(in.now_ns, *in.last_fc_frame_ns))};
    }
  }
  return {"fc_link", CheckSeverity::kOk, "flight controller heartbeat fresh"};
}

using CheckFn = PreArmCheck (*)(const PreArmInputs&, const PreArmOptions&);

constexpr CheckFn kFlowChecks[] = {companion_active, flow_quality, rangefinder, imu, fc_link};
constexpr CheckFn kFlowDegradedChecks[] = {companion_active, flow_quality, scale_source, imu,
                                           fc_link};
constexpr CheckFn kVioChecks[] = {companion_active,
                                  estimator_converged,
                                  intrinsics_loaded,
                                  extrinsics_loaded,
                                  sync_offset,
                                  feature_count,
                                  imu,
                                  fc_link};

// Hybrid is the union of the flow and VIO checks; companion_active is in both and counts once.
void append_unique(std::vector<PreArmCheck>& out, PreArmCheck c) {
  const bool seen =
      std::any_of(out.begin(), out.end(), [&](const PreArmCheck& e) { return e.id == c.id; });
  if (!seen) out.push_back(std::move(c));
}

}  // namespace

PreArmCheck check_fc_link(const PreArmInputs& inputs, const PreArmOptions& options) {
  return fc_link(inputs, options);
}

std::string_view to_string(CheckSeverity severity) {
  switch (severity) {
    case CheckSeverity::kOk:
      return "ok";
    case CheckSeverity::kPending:
      return "pending";
    case CheckSeverity::kBlocking:
      return "blocking";
  }
  return "blocking";
}

PreArmReport evaluate_prearm(const PreArmInputs& in, const PreArmOptions& o) {
  PreArmReport report;
  report.mode = in.mode;
  const auto mode = parse_mode(in.mode);
  if (!mode) {
    report.checks.push_back(
        {"mode_unknown", CheckSeverity::kBlocking, fmt::format("unknown mode '{}'", in.mode)});
    report.armable = false;
    return report;
  }
  switch (*mode) {
    case Mode::kOff:
      break;
    case Mode::kOpticalFlow:
      for (const CheckFn fn : kFlowChecks) report.checks.push_back(fn(in, o));
      break;
    case Mode::kOpticalFlowDegraded:
      for (const CheckFn fn : kFlowDegradedChecks) report.checks.push_back(fn(in, o));
      break;
    case Mode::kVio:
    case Mode::kVioOpenvins:
    case Mode::kVioVinsFusion:
      for (const CheckFn fn : kVioChecks) report.checks.push_back(fn(in, o));
      break;
    case Mode::kHybridOfPlusVio:
      for (const CheckFn fn : kFlowChecks) append_unique(report.checks, fn(in, o));
      for (const CheckFn fn : kVioChecks) append_unique(report.checks, fn(in, o));
      break;
  }
  report.armable =
      std::all_of(report.checks.begin(), report.checks.end(),
                  [](const PreArmCheck& c) { return c.severity == CheckSeverity::kOk; });
  return report;
}

}  // namespace vn::health
