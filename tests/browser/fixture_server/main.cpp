// dashboard_fixture_server: the real vn::app::HttpApi and EventBus in front of a scripted
// ApiBackend, for the dashboard's browser tests (tests/browser). Health snapshots are built with
// the real HealthSnapshot + evaluate_prearm from a scripted sensor state; camchain uploads go
// through the real parse_camchain.
//
//   dashboard_fixture_server --port 0 --token T --web-root DIR [--tick-ms 250]
//
// It prints "ready <port>" once listening, then reads one command per line on stdin and answers
// each with "ok ..." or "error <message>":
//   stop | start                  stop the HTTP API (clients see the service go away) / restart it
//                                 on the same port
//   set <key> <value>             scripted state: flow_quality <int|null>, range on|off,
//                                 scale rangefinder|baro|gps|static|none, sync_ms <double|null>,
//                                 features <int|null>, drift <double|null>, estimator <state>,
//                                 intrinsics 0|1, resets <int>
//   event <topic> <json>          publish an event on the bus (mirrored on /api/v1/events)
//   quit
#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <iostream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "app/event_bus.hpp"
#include "app/http_api.hpp"
#include "calibration/camchain.hpp"
#include "core/config.hpp"
#include "core/records.hpp"
#include "core/time.hpp"
#include "health/prearm.hpp"
#include "health/snapshot.hpp"

namespace {

using vn::ErrorCode;
using vn::fail;

/// What the scripted drone looks like right now.
struct ScriptState {
  std::string mode{"optical_flow"};
  std::optional<int> flow_quality{180};
  bool range_on{true};
  std::optional<vn::ScaleSourceKind> scale{vn::ScaleSourceKind::kRangefinder};
  std::optional<double> sync_ms{4.0};
  std::optional<int> features{120};
  std::optional<double> drift_m{0.12};
  vn::EstimatorState estimator{vn::EstimatorState::kConverged};
  bool intrinsics{false};
  int resets{0};
  int64_t tick{0};
};

const std::vector<std::string> kAvailable{"off", "optical_flow", "optical_flow_degraded", "vio"};

class ScriptedBackend final : public vn::app::ApiBackend {
 public:
  explicit ScriptedBackend(vn::app::EventBus& bus) : bus_(bus) {}

  nlohmann::json health() override {
    std::lock_guard lock(mutex_);
    return build_locked();
  }

  std::string config_yaml() override {
    std::lock_guard lock(mutex_);
    return fmt::format("mode: {}\nfirmware: ardupilot\nflow_quality_min: 50\n", state_.mode);
  }

  vn::Status set_mode(const std::string& mode) override {
    auto parsed = vn::parse_mode(mode);
    if (!parsed) return tl::unexpected(parsed.error());
    std::unique_lock lock(mutex_);
    if (std::find(kAvailable.begin(), kAvailable.end(), mode) == kAvailable.end()) {
      return fail(ErrorCode::kUnavailable, "mode '{}' cannot run here: no VIO engine installed",
                  mode);
    }
    if (mode == "vio" && !state_.intrinsics) {
      return fail(ErrorCode::kUnavailable,
                  "mode 'vio' needs a camera calibration: upload a camchain first");
    }
    state_.mode = mode;
    lock.unlock();
    publish(vn::app::Topic::kSetMode, {{"mode", mode}});
    publish(vn::app::Topic::kLog, {{"level", "info"}, {"msg", "mode switched to " + mode}});
    return vn::ok();
  }

  vn::Status upload_camchain(const std::string& yaml) override {
    vn::calibration::CamchainWarnings warnings;
    auto chain = vn::calibration::parse_camchain(yaml, &warnings);
    if (!chain) return tl::unexpected(chain.error());
    std::lock_guard lock(mutex_);
    state_.intrinsics = true;
    return vn::ok();
  }

  vn::Result<nlohmann::json> start_calibration(const std::string& /*bundle_json*/) override {
    return fail(ErrorCode::kUnavailable, "the dashboard fixture does not run calibrations");
  }

  void publish(vn::app::Topic topic, nlohmann::json payload) {
    bus_.publish({topic, std::move(payload), vn::MonotonicClock::instance().now_ns()});
  }

  /// Applies one `set <key> <value>` command.
  vn::Status set(const std::string& key, const std::string& value) {
    std::lock_guard lock(mutex_);
    const bool null = value == "null";
    try {
      if (key == "flow_quality") {
        state_.flow_quality = null ? std::nullopt : std::optional<int>(std::stoi(value));
      } else if (key == "range") {
        state_.range_on = value == "on";
      } else if (key == "scale") {
        if (value == "none") {
          state_.scale.reset();
        } else if (value == "rangefinder") {
          state_.scale = vn::ScaleSourceKind::kRangefinder;
        } else if (value == "baro") {
          state_.scale = vn::ScaleSourceKind::kBaro;
        } else if (value == "gps") {
          state_.scale = vn::ScaleSourceKind::kGps;
        } else if (value == "static") {
          state_.scale = vn::ScaleSourceKind::kStatic;
        } else {
          return fail(ErrorCode::kInvalidArgument, "unknown scale source '{}'", value);
        }
      } else if (key == "sync_ms") {
        state_.sync_ms = null ? std::nullopt : std::optional<double>(std::stod(value));
      } else if (key == "features") {
        state_.features = null ? std::nullopt : std::optional<int>(std::stoi(value));
      } else if (key == "drift") {
        state_.drift_m = null ? std::nullopt : std::optional<double>(std::stod(value));
      } else if (key == "intrinsics") {
        state_.intrinsics = value == "1";
      } else if (key == "resets") {
        state_.resets = std::stoi(value);
      } else if (key == "estimator") {
        bool found = false;
        for (auto s : {vn::EstimatorState::kOff, vn::EstimatorState::kInit,
                       vn::EstimatorState::kConverging, vn::EstimatorState::kConverged,
                       vn::EstimatorState::kDegraded, vn::EstimatorState::kFailed}) {
          if (vn::to_string(s) == value) {
            state_.estimator = s;
            found = true;
          }
        }
        if (!found) return fail(ErrorCode::kInvalidArgument, "unknown estimator state '{}'", value);
      } else {
        return fail(ErrorCode::kInvalidArgument, "unknown key '{}'", key);
      }
    } catch (const std::exception& e) {
      return fail(ErrorCode::kParse, "bad value '{}' for {}: {}", value, key, e.what());
    }
    return vn::ok();
  }

  /// Advances the scripted signals a little (so the charts move) and returns the snapshot.
  nlohmann::json tick() {
    std::lock_guard lock(mutex_);
    ++state_.tick;
    if (state_.drift_m) *state_.drift_m += 0.001;
    return build_locked();
  }

 private:
  nlohmann::json build_locked() const {
    const int64_t now_ns = vn::MonotonicClock::instance().now_ns();
    const auto& s = state_;
    // A little deterministic wiggle so a chart of a constant signal still draws a visible line.
    const int wiggle = static_cast<int>(s.tick % 5) - 2;
    vn::health::PreArmInputs in;
    in.mode = s.mode;
    in.now_ns = now_ns;
    in.pipeline_running = s.mode != "off";
    in.last_output_ns = now_ns - 50'000'000;
    in.estimator_state = s.estimator;
    if (s.flow_quality) in.flow_quality = std::clamp(*s.flow_quality + wiggle, 0, 255);
    in.rangefinder_healthy = s.range_on;
    if (s.range_on) in.last_range_ns = now_ns - 20'000'000;
    if (s.scale) {
      const double d = *s.scale == vn::ScaleSourceKind::kStatic ? 1.5 : 2.4;
      in.scale_pick = vn::ScalePick{d, 1.0, *s.scale};
      in.scale_pick_ns = now_ns - 100'000'000;
    }
    in.intrinsics_loaded = s.intrinsics;
    in.extrinsics_loaded = s.intrinsics;
    in.sync_offset_ms = s.sync_ms;
    in.feature_count = s.features;
    // The fixture's FC link and IMU are always alive (the real service's are tested elsewhere).
    in.last_imu_ns = now_ns - 5'000'000;
    in.last_fc_heartbeat_ns = now_ns - 200'000'000;
    in.last_fc_frame_ns = now_ns - 10'000'000;
    in.fc_frame_gap_ns = 10'000'000;

    vn::health::HealthSnapshot h;
    h.optical_flow_supported = true;
    h.vio_supported = true;
    h.rangefinder_topology = "companion";
    h.recommended_camera_id = "/dev/video0";
    h.flow_quality = in.flow_quality;
    h.flow_rate_hz = 20.0;
    if (in.scale_pick) h.flow_distance_m = in.scale_pick->distance_m;
    h.vio_state = s.mode == "vio"
                      ? std::optional<std::string>(std::string(vn::to_string(s.estimator)))
                      : std::nullopt;
    h.vio_reset_counter = s.resets;
    h.vio_quality = s.mode == "vio" ? std::optional<int>(80) : std::nullopt;
    const bool bad =
        s.estimator == vn::EstimatorState::kDegraded || s.estimator == vn::EstimatorState::kFailed;
    h.companion_state = s.mode == "off" ? "standby" : (bad ? "critical" : "active");
    h.mode = s.mode;
    h.available_estimators = kAvailable;
    h.estimator_state = std::string(vn::to_string(s.estimator));
    if (s.scale) h.flow_scale_source = std::string(vn::to_string(*s.scale));
    h.imu_source = "mavlink_raw_imu";
    h.imu_rate_hz = 200.0;
    h.camera_imu_sync_offset_ms = s.sync_ms;
    h.camera_intrinsics_loaded = s.intrinsics;
    h.pre_arm_report = vn::health::evaluate_prearm(in);
    h.suggested_mode = "optical_flow";
    h.suggested_mode_reason = "downward camera and a companion rangefinder found";
    h.detected_camera_count = 1;
    h.detected_rangefinder_driver = "tfluna";
    if (s.features) h.estimator_feature_count = *s.features + wiggle;
    h.estimator_drift_estimate_m = s.drift_m;
    return vn::health::to_json(h);
  }

  vn::app::EventBus& bus_;
  mutable std::mutex mutex_;
  ScriptState state_;
};

struct Args {
  int port{0};
  std::string token;
  std::string web_root;
  int tick_ms{250};
};

}  // namespace

namespace {

int run(int argc, char** argv) {
  Args args;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    const std::string v = argv[i + 1];
    if (k == "--port") {
      args.port = std::stoi(v);
    } else if (k == "--token") {
      args.token = v;
    } else if (k == "--web-root") {
      args.web_root = v;
    } else if (k == "--tick-ms") {
      args.tick_ms = std::stoi(v);
    } else {
      std::fprintf(stderr, "unknown option %s\n", k.c_str());
      return 2;
    }
  }

  vn::app::EventBus bus;
  ScriptedBackend backend(bus);
  vn::app::HttpApiOptions options;
  options.port = args.port;
  options.token = args.token;
  options.web_root = args.web_root;

  std::unique_ptr<vn::app::HttpApi> api;
  const auto start = [&]() -> vn::Status {
    api = std::make_unique<vn::app::HttpApi>(options, backend, bus);
    if (auto st = api->start(); !st) {
      api.reset();
      return st;
    }
    options.port = api->port();  // a restart comes back on the same port
    return vn::ok();
  };
  if (auto st = start(); !st) {
    std::printf("error %s\n", st.error().message.c_str());
    return 1;
  }
  std::printf("ready %d\n", api->port());
  std::fflush(stdout);

  std::atomic<bool> running{true};
  std::mutex tick_mutex;
  std::condition_variable tick_cv;
  std::thread ticker([&] {
    std::unique_lock lock(tick_mutex);
    while (running.load()) {
      tick_cv.wait_for(lock, std::chrono::milliseconds(args.tick_ms),
                       [&] { return !running.load(); });
      if (!running.load()) break;
      backend.publish(vn::app::Topic::kHealth, backend.tick());
    }
  });

  std::string line;
  while (std::getline(std::cin, line)) {
    std::istringstream in(line);
    std::string cmd;
    in >> cmd;
    std::string reply = "ok";
    if (cmd == "quit") {
      break;
    } else if (cmd == "stop") {
      // EventBus::unsubscribe does not wait for a handler already running in another thread;
      // holding the ticker's lock keeps its publish from running into a destroyed HttpApi.
      std::lock_guard lock(tick_mutex);
      if (api) api->stop();
      api.reset();
      reply = "ok stopped";
    } else if (cmd == "start") {
      if (!api) {
        if (auto st = start(); !st) reply = "error " + st.error().message;
      }
      if (api) reply = fmt::format("ok listening {}", api->port());
    } else if (cmd == "set") {
      std::string key;
      std::string value;
      in >> key >> value;
      if (auto st = backend.set(key, value); !st) reply = "error " + st.error().message;
    } else if (cmd == "event") {
      std::string topic;
      in >> topic;
      std::string json;
      std::getline(in, json);
      auto t = vn::app::parse_topic(topic);
      auto payload = nlohmann::json::parse(json, nullptr, false);
      if (!t) {
        reply = "error " + t.error().message;
      } else if (payload.is_discarded()) {
        reply = "error payload is not JSON";
      } else {
        backend.publish(*t, payload);
      }
    } else if (!cmd.empty()) {
      reply = "error unknown command '" + cmd + "'";
    }
    std::printf("%s\n", reply.c_str());
    std::fflush(stdout);
  }

  {
    std::lock_guard lock(tick_mutex);
    running.store(false);
  }
  tick_cv.notify_all();
  ticker.join();
  if (api) api->stop();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {  // a bad --port or similar: a test tool, not a service
    std::fprintf(stderr, "dashboard_fixture_server: %s\n", e.what());
    return 2;
  }
}
