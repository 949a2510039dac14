#pragma once
// The long-running service (issue 7, DESIGN §3, §4, §11): starts the sensors, the MAVLink link
// and router, the estimator pipeline, the health publisher and the HTTP API in a fixed order,
// stops them in reverse, and swaps the estimator live on set_mode or a new config.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "app/event_bus.hpp"
#include "app/http_api.hpp"
#include "capture/base.hpp"
#include "core/camera.hpp"
#include "core/config.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "estimators/base.hpp"
#include "hal/i2c_bus.hpp"
#include "health/snapshot.hpp"
#include "imu/imu_source.hpp"
#include "rangefinder/base.hpp"
#include "shim/vio_estimator.hpp"

namespace vn::mavlink {
class Link;
class Router;
}  // namespace vn::mavlink
namespace vn::imu {
class MavlinkRawImuSource;
class MavlinkScaledImu2Source;
}  // namespace vn::imu
namespace vn::rangefinder {
class DistanceSensorRelay;
}
namespace vn::hal {
class FixedFcClockMap;
}

namespace vn::app {

/// The sensors a service runs on; real hardware or the simulator's twins.
struct ServiceSources {
  /// Buses the drivers below talk through; declared first so they outlive the drivers.
  std::vector<std::shared_ptr<hal::I2cBus>> i2c_buses;
  std::unique_ptr<capture::CameraSource> camera;  ///< primary camera (required)
  /// Second camera (hybrid: the other of forward/downward), or null; its frames get camera_id 1.
  std::unique_ptr<capture::CameraSource> secondary_camera;
  /// Pulls IMU samples with t <= t_ns (the simulator); empty = IMU from the FC's RAW_IMU.
  std::function<std::vector<ImuSample>(int64_t t_ns)> imu_pull;
  /// A companion-side IMU with its own thread (BMI088); null = the FC streams it (or imu_pull).
  std::unique_ptr<imu::ImuSource> imu;
  /// Which FC message carries the IMU when neither `imu` nor `imu_pull` is set.
  ImuSourceKind fc_imu_message{ImuSourceKind::kMavlinkRawImu};
  std::string imu_source_name;  ///< what the snapshot reports as imuSource
  double imu_margin_s{0.01};    ///< imu_pull: pull this far past the frame (aligner brackets)
  std::unique_ptr<rangefinder::RangeSensor> rangefinder;  ///< companion rangefinder, or null
  /// Calibration used when the data dir holds no camchain (placeholder flag kept as given).
  std::optional<CameraCalibration> fallback_calibration;
  /// The same for the secondary camera (camchain cam1).
  std::optional<CameraCalibration> secondary_fallback_calibration;
  int detected_camera_count{1};        ///< what autodetect (or the simulator) found
  std::string detected_rangefinder;    ///< driver found ("sim", "tfluna", "" none)
  std::optional<Mode> suggested_mode;  ///< autodetect's suggestion
  std::string suggested_mode_reason;   ///< why
  std::vector<std::string> problems;   ///< devices configured or found but not usable (logged)
  /// Frames the calibration wizard captures instead of the primary camera's (the simulator
  /// renders its calibration board here); empty = the primary camera's next frame.
  std::function<Result<Frame>()> calibration_frame;
  /// Called once with the router before the link starts: sources that follow FC telemetry
  /// subscribe here (the autopilot-in-the-loop simulator).
  std::function<void(mavlink::Router&)> attach_router;
};

/// Builds the sources for a config (called once at start).
using SourcesFactory = std::function<Result<ServiceSources>(const Config&)>;

/// The dashboard's live camera view (GET /api/v1/frame, /features).
struct LiveViewOptions {
  int max_width_px{320};                 ///< frames are downscaled to at most this width
  int jpeg_quality{70};                  ///< JPEG quality 1–100
  int64_t period_ns{200 * kNsPerMs};     ///< at most one encode per period (≤ 5 Hz)
  int64_t idle_after_ns{3 * kNsPerSec};  ///< no request for this long: stop encoding
  std::size_t kept{8};                   ///< recent frames kept for ?t_ns= lookups
};

/// Service settings.
struct ServiceOptions {
  std::filesystem::path config_path;  ///< YAML config; empty = `config` below
  std::optional<Config> config;       ///< used when config_path is empty (tests, serve-sim)
  std::optional<std::filesystem::path> data_dir;  ///< overrides config.data_dir
  SourcesFactory sources;                         ///< empty = real hardware (autodetect + drivers)
  bool http{true};                                ///< start the HTTP API
  std::optional<int> http_port;   ///< overrides config.http.port (0 = pick a free one)
  std::string http_token;         ///< bearer token; empty = read config.http.token_file
  std::string web_root;           ///< dashboard files; empty = none
  bool skip_profile_gate{false};  ///< tests/simulator: do not read /etc/ados/profile.conf
  /// Degraded or silent this long → heartbeat CRITICAL (router default 2 s); short enough that,
  /// with the router's on-change heartbeat, the FC hears of a fault within 1 s.
  int64_t critical_after_ns{500 * kNsPerMs};
  int64_t camera_retry_ns{500 * kNsPerMs};  ///< pause between reopen attempts of a failed camera
  int64_t health_period_ns{kNsPerSec};      ///< snapshot period (1 Hz per DESIGN §4)
  bool sd_notify{true};                     ///< send READY=1 / WATCHDOG=1 when NOTIFY_SOCKET is set
  std::string state_file{"health.json"};    ///< snapshot file inside the data dir
  std::string mirror_url;  ///< second link getting a copy of every frame sent to the FC ("" = none)
  std::filesystem::path
      health_socket;  ///< Unix socket streaming the snapshot as JSON lines ("" = off)
  /// Observer of every estimator output (the simulator's scoring, tests); runs on the estimator
  /// thread after the output was handed to the link, so it must not block.
  std::function<void(const EstimatorOutput&)> on_output;
  /// VIO modes: engine install layout (vendor/ and libexec/ under install_dir), ring size,
  /// supervision times and the engine's pose conventions.
  shim::VioEstimatorOptions vio;
  /// A frame waits at most this long for the IMU to cover its exposure before the estimator gets
  /// it: an FC-streamed IMU arrives after the frame, and a frame processed before its gyro would
  /// wait a whole frame period inside the estimator and reach the FC older than its flow window.
  int64_t imu_wait_ns{40 * kNsPerMs};
  LiveViewOptions live_view;  ///< dashboard live view (costs nothing while nobody watches)
};

/// Per-stage latency of the pipeline [ms], over the last window of frames.
struct LatencyStats {
  double exposure_to_estimate_ms{0.0};  ///< frame exposure → estimator done (mean)
  double estimate_to_link_ms{0.0};      ///< estimator done → bytes handed to the link (mean)
  double exposure_to_link_ms_max{0.0};  ///< worst exposure → link
  uint64_t samples{0};                  ///< outputs measured
};

/// Counters of the pipeline (a snapshot).
struct PipelineStats {
  uint64_t frames_captured{0};   ///< frames from the camera
  uint64_t frames_estimated{0};  ///< frames the estimator consumed
  uint64_t frames_dropped{0};    ///< frames replaced in the queue before the estimator took them
  uint64_t imu_late{0};          ///< frames handed on after imu_wait_ns without IMU covering them
  uint64_t outputs{0};           ///< estimator outputs
  uint64_t published{0};         ///< outputs the encoder sent (not refused)
  uint64_t refused_stale{0};     ///< outputs refused as too old (or future) to describe the present
  uint64_t imu_samples{0};       ///< IMU samples fed to the estimator
  uint64_t range_readings{0};    ///< range readings fed
  uint64_t estimator_swaps{0};   ///< live estimator replacements
  LatencyStats latency;          ///< stage latencies
};

/// The service. start() runs everything on its own threads; stop() (or the destructor) ends it.
class Service : public ApiBackend {
 public:
  explicit Service(ServiceOptions options, const Clock& clock = MonotonicClock::instance());
  ~Service() override;
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  /// Starts in the documented order; on error everything started so far is stopped again.
  Status start();
  /// Stops in reverse order (FLIGHT_TERMINATION heartbeat, links closed); idempotent.
  void stop();
  /// Reloads the config file (SIGHUP); an invalid file is refused and the old config kept.
  Status reload();
  /// Applies a new config live (estimator swapped); refused with the reason if invalid.
  Status apply_config(const Config& config);
  /// Runs until SIGTERM/SIGINT (SIGHUP reloads) or until `until` returns true.
  int run_until_signal(const std::function<bool()>& until = {});

  // ApiBackend
  nlohmann::json health() override;
  std::string config_yaml() override;
  Status set_mode(const std::string& mode) override;
  Status upload_camchain(const std::string& yaml) override;
  Result<nlohmann::json> start_calibration(const std::string& bundle_json) override;
  Result<LiveFrame> live_frame(std::optional<int64_t> t_ns) override;
  Result<nlohmann::json> calibration_session_start(const std::string& body) override;
  Result<nlohmann::json> calibration_session_capture() override;
  Result<nlohmann::json> calibration_session_state() override;
  Result<nlohmann::json> calibration_session_solve() override;
  Result<nlohmann::json> calibration_session_apply() override;
  Status calibration_session_cancel() override;

  /// The event bus (subscribe for health ticks and calibration progress).
  EventBus& bus() { return bus_; }
  /// Bound HTTP port (after start()).
  [[nodiscard]] int http_port() const;
  /// The latest snapshot (built on the health tick).
  [[nodiscard]] health::HealthSnapshot snapshot() const;
  /// Builds a snapshot from the live state now (what the health tick publishes).
  [[nodiscard]] health::HealthSnapshot build_snapshot(int64_t now_ns) const;
  /// Pipeline counters.
  [[nodiscard]] PipelineStats pipeline_stats() const;
  /// The mode running now (after auto-flip).
  [[nodiscard]] Mode running_mode() const;
  /// The calibration in use.
  [[nodiscard]] CameraCalibration calibration() const;
  /// Where the camchain lives.
  [[nodiscard]] std::filesystem::path camchain_path() const;
  /// Where the snapshot is written.
  [[nodiscard]] std::filesystem::path state_file_path() const;
  /// Modes whose estimator is available here and whose inputs exist.
  [[nodiscard]] std::vector<std::string> available_modes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  EventBus bus_;
};

}  // namespace vn::app
