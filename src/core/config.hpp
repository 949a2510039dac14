#pragma once
// The service configuration (DESIGN §4): YAML in, validated struct out. Every error names the
// field and the allowed values; numbers out of range are rejected, never clamped.

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/result.hpp"

namespace vn {

/// What the service estimates and sends.
enum class Mode {
  kOff,                  ///< nothing sent; heartbeat only
  kOpticalFlow,          ///< downward flow scaled by a rangefinder
  kOpticalFlowDegraded,  ///< flow scaled by the MAVLink height ladder (no rangefinder)
  kVioOpenvins,          ///< VIO through an OpenVINS engine binary
  kVioVinsFusion,        ///< VIO through a VINS-Fusion engine binary
  kVio,                  ///< VIO through the built-in engine
  kHybridOfPlusVio,      ///< forward camera VIO + downward camera flow
};
/// Every mode, in declaration order (for tests and listings).
const std::vector<Mode>& all_modes();
/// Config spelling of a mode ("optical_flow", "hybrid_of_plus_vio", ...).
std::string_view to_string(Mode mode);
/// Parses a mode name; the error lists the allowed names.
Result<Mode> parse_mode(std::string_view name);
/// True for the modes that need a VIO engine.
bool is_vio_mode(Mode mode);
/// True for the modes that send optical flow.
bool is_flow_mode(Mode mode);

enum class CameraBus { kUvc, kCsi };
enum class CameraOrientation { kAuto, kDownward, kForward, kSide };
enum class RangefinderTopology { kCompanion, kFc, kBoth, kNone };
enum class RangefinderDriver { kAuto, kNone, kTfluna, kLidarlite, kVl53l1x, kRelay };
/// Which autopilot firmware we talk to (config `firmware.type`); the mavlink module uses this one.
enum class Firmware {
  kArduPilot,
  kPx4,
  kInav,
};
enum class ImuSourceKind { kAuto, kMavlinkRawImu, kMavlinkScaledImu2, kBmi088I2c };

std::string_view to_string(CameraBus v);
std::string_view to_string(CameraOrientation v);
std::string_view to_string(RangefinderTopology v);
std::string_view to_string(RangefinderDriver v);
std::string_view to_string(Firmware v);
std::string_view to_string(ImuSourceKind v);
/// Parses a firmware name ("ardupilot", "px4", "inav"); the error lists the allowed names.
Result<Firmware> parse_firmware(std::string_view name);

/// One camera: where it is, how it is mounted, what to ask it for.
struct CameraConfig {
  std::string device{"auto"};      ///< "auto" or an absolute path under /dev (e.g. /dev/video0)
  CameraBus bus{CameraBus::kUvc};  ///< USB (UVC, V4L2) or CSI (libcamera)
  CameraOrientation orientation{CameraOrientation::kAuto};  ///< where the optical axis points
  int width{640};                                           ///< requested width [px], 64–4096
  int height{480};                                          ///< requested height [px], 48–4096
  double fps{30.0};                                         ///< requested frame rate [Hz], 1–240
  std::array<double, 3> mount_rpy_deg{
      0.0, 0.0, 0.0};  ///< extra mount rotation roll/pitch/yaw [deg], each −180…180
};

/// The rangefinder and who owns it.
struct RangefinderConfig {
  RangefinderTopology topology{RangefinderTopology::kCompanion};  ///< which computer reads it
  RangefinderDriver driver{RangefinderDriver::kAuto};             ///< companion-side driver
  std::string device{"auto"};  ///< "auto", a serial port (/dev/ttyS0) or an I2C bus (/dev/i2c-1)
  int baud{115200};            ///< serial baud for UART sensors
  /// Readings whose robust noise σ exceeds this (or 3 % of the range, if larger) are refused
  /// and the sensor reported noisy [m]; 0 turns the check off.
  double noise_limit_m{0.10};
};

/// Send rate of each outgoing stream [Hz]; unset (YAML `auto`) = the firmware's default, see
/// resolved_rates(). A stream sends a sample once 0.9/rate s have passed since the last one.
struct MavlinkRates {
  std::optional<double> flow_hz;  ///< flow messages; ArduPilot 4–20 (EKF3 drops samples < 50 ms
                                  ///< apart), PX4 4–200, iNav 10–200
  std::optional<double> distance_hz;  ///< companion DISTANCE_SENSOR / MSP rangefinder; ArduPilot
                                      ///< 4–100, iNav 10–200, PX4: not a stream
  std::optional<double> vio_hz;  ///< VIO messages; ArduPilot 4–200 (unhealthy after 300 ms), PX4
                                 ///< 10–200 (no fusion across 200 ms gaps)
};

/// The link to the flight controller.
struct MavlinkConfig {
  std::string url{"serial:/dev/ttyAMA0:921600"};  ///< serial:/dev/X:BAUD, udp://h:p, udpin://h:p,
                                                  ///< tcp://h:p, unix:/path
  int system_id{1};        ///< our MAVLink system id (normally the vehicle's), 1–255
  int fc_system_id{1};     ///< the autopilot's system id; inbound from others is ignored, 1–255
  int fc_component_id{1};  ///< the autopilot's component id, 1–255
  int flow_component_id{198};  ///< component that sends flow (design default; MAVLink registers 198
                               ///< as PAIRING_MANAGER)
  int vio_component_id{197};   ///< component that sends VIO (MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
  MavlinkRates rates;          ///< per-stream send rates (unset = firmware default)
};

/// Where the IMU comes from.
struct ImuConfig {
  ImuSourceKind source{ImuSourceKind::kAuto};  ///< FC telemetry or a companion-side chip
  std::string device{"auto"};  ///< I2C bus for bmi088_i2c ("/dev/i2c-1"), else "auto"
};

/// The operator HTTP API.
struct HttpConfig {
  std::string bind{"127.0.0.1"};  ///< listen address (loopback by default)
  int port{8080};                 ///< TCP port, 1–65535
  std::string token_file{
      "/etc/vision-nav/token"};  ///< bearer token for mutating calls (root-only file)
};

/// The whole configuration.
struct Config {
  Mode mode{Mode::kOpticalFlow};  ///< what to estimate and send
  CameraConfig camera;            ///< the primary camera (downward for flow, forward for VIO)
  std::optional<CameraConfig> secondary_camera;  ///< hybrid only: the second camera
  RangefinderConfig rangefinder;                 ///< height sensor
  Firmware firmware{Firmware::kArduPilot};       ///< which autopilot dialect to speak
  MavlinkConfig mavlink;                         ///< FC link and component ids
  ImuConfig imu;                                 ///< IMU source
  HttpConfig http;                               ///< operator API
  double output_rate_hz{20.0};  ///< rate of flow/VIO messages to the FC [Hz], 1–200
  int flow_quality_min{50};     ///< flow quality gate for pre-arm and degraded state, 0–255
  std::string data_dir{"/var/lib/vision-nav"};  ///< calibration and recordings (absolute path)
};

/// The firmware's default rate of each stream [Hz]; nullopt = every sample the estimator makes
/// (ArduPilot flow 20 Hz; everything else unlimited: PX4 sums flow windows up to the camera rate).
MavlinkRates default_rates(Firmware firmware);
/// The rates in effect: the configured ones, the firmware's defaults where unset.
MavlinkRates resolved_rates(const Config& config);

/// One validation problem: the dotted field path and what is wrong with it.
struct ConfigIssue {
  std::string field;    ///< e.g. "camera.fps"
  std::string message;  ///< e.g. "must be in [1, 240], got 500"
};

/// Checks cross-field and range rules; returns every problem found (empty = valid).
std::vector<ConfigIssue> validate(const Config& config);

/// Parses YAML text into a validated Config. Unknown keys, wrong types and every rule of
/// validate() are errors; the message lists them all, one per line, "field: problem".
Result<Config> parse_config(std::string_view yaml_text);

/// Reads and parses a config file.
Result<Config> load_config_file(const std::filesystem::path& path);

/// The effective config as YAML (every field, defaults filled in); parse_config reads it back.
std::string to_yaml(const Config& config);

/// Holds the live config. A reload that fails keeps the last good one; thread-safe.
class ConfigStore {
 public:
  explicit ConfigStore(Config initial = {});
  /// The current config (a snapshot; never changes under the caller).
  [[nodiscard]] std::shared_ptr<const Config> current() const;
  /// Replaces the config if `candidate` validates; otherwise keeps the old one and says why.
  Status replace(const Config& candidate);
  /// Loads `path` and replaces on success; on any error the last good config stays.
  Status reload(const std::filesystem::path& path);

 private:
  mutable std::mutex mutex_;
  std::shared_ptr<const Config> current_;
};

}  // namespace vn
