#include "mavlink/params.hpp"

#include <chrono>
#include <cmath>
#include <cstring>

namespace vn::mavlink {
namespace {

bool is_integer_type(uint8_t t) {
  return t == MAV_PARAM_TYPE_UINT8 || t == MAV_PARAM_TYPE_INT8 || t == MAV_PARAM_TYPE_UINT16 ||
         t == MAV_PARAM_TYPE_INT16 || t == MAV_PARAM_TYPE_UINT32 || t == MAV_PARAM_TYPE_INT32;
}

bool same_value(double a, double b, uint8_t type) {
  if (is_integer_type(type)) return std::llround(a) == std::llround(b);
  return std::abs(a - b) <= 1e-6 * std::max(1.0, std::abs(b));
}

std::array<char, 16> to_param_id(std::string_view name) {
  std::array<char, 16> id{};
  std::memcpy(id.data(), name.data(), std::min<size_t>(name.size(), id.size()));
  return id;
}

}  // namespace

float encode_param_value(double value, uint8_t param_type, Firmware fw) {
  if (fw == Firmware::kPx4 && is_integer_type(param_type)) {
    const auto i = static_cast<int32_t>(std::llround(value));
    float f = 0;
    std::memcpy(&f, &i, sizeof(f));
    return f;
  }
  return static_cast<float>(value);
}

double decode_param_value(float wire, uint8_t param_type, Firmware fw) {
  if (fw == Firmware::kPx4 && is_integer_type(param_type)) {
    int32_t i = 0;
    std::memcpy(&i, &wire, sizeof(i));
    return static_cast<double>(i);
  }
  return static_cast<double>(wire);
}

std::string param_name(const std::array<char, 16>& id) {
  size_t n = 0;
  while (n < id.size() && id[n] != '\0') ++n;
  return std::string(id.data(), n);
}

ParamClient::ParamClient(const ParamClientOptions& options, Send send)
    : options_(options), send_(std::move(send)) {}

void ParamClient::on_param_value(const ParamValue& msg) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    inbox_.push_back(ParamReading{
        param_name(msg.param_id),
        decode_param_value(msg.param_value, msg.param_type, options_.firmware), msg.param_type});
    if (inbox_.size() > 256)
      inbox_.erase(inbox_.begin());  // a full param stream we did not ask for
  }
  cv_.notify_all();
}

Result<ParamReading> ParamClient::wait_for(const std::string& name, int64_t timeout_ns) {
  std::unique_lock<std::mutex> lock(mutex_);
  std::optional<ParamReading> found;
  cv_.wait_for(lock, std::chrono::nanoseconds(timeout_ns), [&] {
    for (auto it = inbox_.begin(); it != inbox_.end(); ++it) {
      if (it->name == name) {
        found = *it;
        inbox_.erase(it);
        return true;
      }
    }
    return false;
  });
  if (!found) return fail(ErrorCode::kTimeout, "param {}: no PARAM_VALUE from the FC", name);
  return *found;
}

Result<ParamReading> ParamClient::read(std::string_view name) {
  if (name.empty() || name.size() > 16) {
    return fail(ErrorCode::kInvalidArgument, "param '{}': id must be 1–16 characters", name);
  }
  const std::string key(name);
  for (int attempt = 0; attempt < options_.retries; ++attempt) {
    ParamRequestRead req;
    req.target_system = options_.target_system;
    req.target_component = options_.target_component;
    req.param_id = to_param_id(name);
    req.param_index = -1;  // by name
    send_(Message{req});
    auto r = wait_for(key, options_.timeout_ns);
    if (r) return r;
  }
  return fail(ErrorCode::kNotFound, "param {}: the FC did not answer {} requests (unknown name?)",
              name, options_.retries);
}

Result<ParamReading> ParamClient::write(std::string_view name, double value, uint8_t type) {
  if (name.empty() || name.size() > 16) {
    return fail(ErrorCode::kInvalidArgument, "param '{}': id must be 1–16 characters", name);
  }
  const std::string key(name);
  for (int attempt = 0; attempt < options_.retries; ++attempt) {
    ParamSet set;
    set.target_system = options_.target_system;
    set.target_component = options_.target_component;
    set.param_id = to_param_id(name);
    set.param_type = type;
    set.param_value = encode_param_value(value, type, options_.firmware);
    send_(Message{set});
    auto echo = wait_for(key, options_.timeout_ns);
    if (!echo) continue;
    // The FC answers with its value: read it again to be sure it stuck (not just echoed).
    auto back = read(name);
    if (!back) return tl::unexpected(back.error());
    if (!same_value(back->value, value, type)) {
      return fail(ErrorCode::kIo, "param {}: wrote {} but the FC reads back {}", name, value,
                  back->value);
    }
    return back;
  }
  return fail(ErrorCode::kTimeout, "param {}: PARAM_SET not acknowledged after {} attempts", name,
              options_.retries);
}

Result<std::vector<ParamTarget>> fc_param_targets(const FcSetupOptions& o) {
  const bool flow = o.mode == "optical_flow" || o.mode == "optical_flow_degraded" ||
                    o.mode == "hybrid_of_plus_vio";
  const bool vio = o.mode.rfind("vio", 0) == 0 || o.mode == "hybrid_of_plus_vio";
  if (o.mode == "off") return std::vector<ParamTarget>{};
  if (!flow && !vio) {
    return fail(ErrorCode::kInvalidArgument, "fc-setup: unknown mode '{}'", o.mode);
  }
  std::vector<ParamTarget> t;
  constexpr uint8_t i8 = MAV_PARAM_TYPE_INT8, i16 = MAV_PARAM_TYPE_INT16,
                    i32 = MAV_PARAM_TYPE_INT32, f32 = MAV_PARAM_TYPE_REAL32;
  switch (o.firmware) {
    case Firmware::kInav:
      if (vio) {
        return fail(ErrorCode::kUnavailable, "fc-setup: iNav has no VIO input; use optical_flow");
      }
      return fail(ErrorCode::kUnavailable,
                  "fc-setup: iNav is configured in its CLI, not over MAVLink: set opflow_hardware "
                  "= MSP and rangefinder_hardware = MSP on the UART's MSP port");
    case Firmware::kArduPilot:
      if (flow) {
        t.push_back({"FLOW_TYPE", 5, i8, "optical flow from MAVLink OPTICAL_FLOW"});
        t.push_back({"EK3_SRC1_VELXY", vio ? 6.0 : 5.0, i8,
                     vio ? "horizontal velocity from vision (flow as fallback source)"
                         : "horizontal velocity from optical flow"});
        if (!vio) t.push_back({"EK3_SRC1_POSXY", 0, i8, "no absolute horizontal position"});
        if (!vio) {
          t.push_back(
              {"EK3_SRC1_POSZ", o.rangefinder_height ? 2.0 : 1.0, i8,
               o.rangefinder_height ? "height from the rangefinder" : "height from the barometer"});
        }
        if (o.companion_rangefinder) {
          t.push_back({"RNGFND1_TYPE", 10, i8, "rangefinder from MAVLink DISTANCE_SENSOR"});
          t.push_back(
              {"RNGFND1_ORIENT", 25, i8, "rangefinder faces down (matches our orientation 25)"});
        }
        if (o.flow_delay_ms) {
          t.push_back(
              {"EK3_FLOW_DELAY", std::round(*o.flow_delay_ms), i8, "measured flow latency [ms]"});
        }
      }
      if (vio) {
        t.push_back({"VISO_TYPE", 3, i8, "visual odometry over MAVLink"});
        t.push_back({"EK3_SRC1_POSXY", 6, i8, "horizontal position from vision"});
        if (!flow) t.push_back({"EK3_SRC1_VELXY", 6, i8, "horizontal velocity from vision"});
        t.push_back({"EK3_SRC1_POSZ", o.vision_height ? 6.0 : 1.0, i8,
                     o.vision_height ? "height from vision" : "height from the barometer"});
        t.push_back({"EK3_SRC1_YAW", o.vision_yaw ? 6.0 : 1.0, i8,
                     o.vision_yaw ? "yaw from vision" : "yaw from the compass"});
        if (o.vio_delay_ms) {
          t.push_back(
              {"VISO_DELAY_MS", std::round(*o.vio_delay_ms), i16, "measured VIO latency [ms]"});
        }
      }
      break;
    case Firmware::kPx4:
      if (flow) {
        t.push_back({"EKF2_OF_CTRL", 1, i32, "fuse optical flow"});
        t.push_back({"SENS_FLOW_ROT", static_cast<double>(o.px4_flow_rotation), i32,
                     "flow sensor rotation of the camera mount"});
        t.push_back(
            {"EKF2_OF_DELAY", o.flow_delay_ms.value_or(20.0), f32,
             o.flow_delay_ms ? "measured flow latency [ms]" : "PX4 default flow latency [ms]"});
        t.push_back({"EKF2_OF_QMIN", static_cast<double>(o.flow_quality_min), i32,
                     "minimum flow quality fused"});
      }
      if (vio) {
        t.push_back(
            {"EKF2_EV_CTRL", 15, i32, "vision: horizontal + vertical position, velocity, yaw"});
        if (o.vio_delay_ms) {
          t.push_back({"EKF2_EV_DELAY", *o.vio_delay_ms, f32, "measured VIO latency [ms]"});
        }
      }
      break;
  }
  return t;
}

Result<FcSetupPlan> plan_fc_setup(ParamClient& client, const FcSetupOptions& options) {
  auto targets = fc_param_targets(options);
  if (!targets) return tl::unexpected(targets.error());
  FcSetupPlan plan;
  plan.firmware = options.firmware;
  plan.mode = options.mode;
  for (const ParamTarget& t : *targets) {
    ParamChange c;
    c.target = t;
    c.fc_type = t.type;
    auto r = client.read(t.name);
    if (!r) {
      if (r.error().code != ErrorCode::kNotFound) return tl::unexpected(r.error());
      plan.missing.push_back(t.name);
    } else {
      c.current = r->value;
      c.fc_type = r->type;
      c.needs_change = !same_value(r->value, t.value, r->type);
    }
    plan.changes.push_back(c);
  }
  return plan;
}

Result<std::vector<ParamApplied>> apply_fc_setup(ParamClient& client, const FcSetupPlan& plan) {
  if (!plan.missing.empty()) {
    return fail(ErrorCode::kNotFound, "fc-setup: the FC lacks {} (first: {}); nothing written",
                plan.missing.size(), plan.missing.front());
  }
  std::vector<ParamApplied> done;
  for (const ParamChange& c : plan.changes) {
    if (!c.needs_change) continue;
    auto r = client.write(c.target.name, c.target.value, c.fc_type);
    if (!r) {
      return fail(r.error().code, "fc-setup: {} ({} written before it)", r.error().message,
                  done.size());
    }
    done.push_back(ParamApplied{c.target.name, c.current.value_or(0.0), r->value});
  }
  return done;
}

}  // namespace vn::mavlink
