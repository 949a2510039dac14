#include "core/config.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <fstream>
#include <set>
#include <sstream>
#include <utility>

#include "core/link_url.hpp"

namespace vn {
namespace {

// Name tables: the single place each enum's spelling lives, used by parse and print alike.
template <class E>
struct Named {
  E value;
  std::string_view name;
};

constexpr std::array<Named<Mode>, 7> kModeNames{{
    {Mode::kOff, "off"},
    {Mode::kOpticalFlow, "optical_flow"},
    {Mode::kOpticalFlowDegraded, "optical_flow_degraded"},
    {Mode::kVioOpenvins, "vio_openvins"},
    {Mode::kVioVinsFusion, "vio_vins_fusion"},
    {Mode::kVio, "vio"},
    {Mode::kHybridOfPlusVio, "hybrid_of_plus_vio"},
}};
constexpr std::array<Named<CameraBus>, 2> kBusNames{
    {{CameraBus::kUvc, "uvc"}, {CameraBus::kCsi, "csi"}}};
constexpr std::array<Named<CameraOrientation>, 4> kOrientationNames{{
    {CameraOrientation::kAuto, "auto"},
    {CameraOrientation::kDownward, "downward"},
    {CameraOrientation::kForward, "forward"},
    {CameraOrientation::kSide, "side"},
}};
constexpr std::array<Named<RangefinderTopology>, 4> kTopologyNames{{
    {RangefinderTopology::kCompanion, "companion"},
    {RangefinderTopology::kFc, "fc"},
    {RangefinderTopology::kBoth, "both"},
    {RangefinderTopology::kNone, "none"},
}};
constexpr std::array<Named<RangefinderDriver>, 6> kDriverNames{{
    {RangefinderDriver::kAuto, "auto"},
    {RangefinderDriver::kNone, "none"},
    {RangefinderDriver::kTfluna, "tfluna"},
    {RangefinderDriver::kLidarlite, "lidarlite"},
    {RangefinderDriver::kVl53l1x, "vl53l1x"},
    {RangefinderDriver::kRelay, "relay"},
}};
constexpr std::array<Named<Firmware>, 3> kFirmwareNames{
    {{Firmware::kArduPilot, "ardupilot"}, {Firmware::kPx4, "px4"}, {Firmware::kInav, "inav"}}};
constexpr std::array<Named<ImuSourceKind>, 4> kImuNames{{
    {ImuSourceKind::kAuto, "auto"},
    {ImuSourceKind::kMavlinkRawImu, "mavlink_raw_imu"},
    {ImuSourceKind::kMavlinkScaledImu2, "mavlink_scaled_imu2"},
    {ImuSourceKind::kBmi088I2c, "bmi088_i2c"},
}};

template <class E, std::size_t N>
std::string_view name_of(const std::array<Named<E>, N>& table, E value) {
  for (const auto& n : table) {
    if (n.value == value) return n.name;
  }
  return "?";
}

template <class E, std::size_t N>
std::string allowed_names(const std::array<Named<E>, N>& table) {
  std::string out;
  for (const auto& n : table) {
    if (!out.empty()) out += ", ";
    out += n.name;
  }
  return out;
}

template <class E, std::size_t N>
std::optional<E> value_of(const std::array<Named<E>, N>& table, std::string_view name) {
  for (const auto& n : table) {
    if (n.name == name) return n.value;
  }
  return std::nullopt;
}

bool is_standard_baud(int baud) {
  return baud > 0 && is_supported_baud(static_cast<uint32_t>(baud));
}

// A device path the service may open: absolute, under /dev, no traversal, printable.
std::optional<std::string> device_path_problem(const std::string& path, bool allow_auto) {
  if (allow_auto && path == "auto") return std::nullopt;
  if (path.empty()) return std::string("must not be empty");
  if (path.rfind("/dev/", 0) != 0 || path.size() <= 5) {
    return fmt::format("must be {}an absolute path under /dev/, got '{}'",
                       allow_auto ? "'auto' or " : "", path);
  }
  const bool ends_with_dotdot = path.size() >= 3 && path.compare(path.size() - 3, 3, "/..") == 0;
  if (path.find("/../") != std::string::npos || ends_with_dotdot) {
    return fmt::format("must not contain '..', got '{}'", path);
  }
  for (const char c : path) {
    const auto u = static_cast<unsigned char>(c);
    if (u <= 0x20 || u >= 0x7f)
      return fmt::format("contains a space or control character: '{}'", path);
  }
  return std::nullopt;
}

// A MAVLink link URL: the one parser (core/link_url) decides the syntax; config adds that a
// serial device must be a safe path under /dev, so a typo is caught at load time, not at connect.
std::optional<std::string> link_url_problem(const std::string& url) {
  auto parsed = parse_link_url(url);
  if (!parsed) return parsed.error().message;
  if (parsed->kind == LinkKind::kSerial) {
    if (auto p = device_path_problem(parsed->path, false)) return "serial device " + *p;
  }
  return std::nullopt;
}

// Walks a YAML tree, converting values and recording every problem with its dotted path.
class Reader {
 public:
  std::vector<ConfigIssue> issues;

  // Checks that `node` is a map whose keys are all in `known`.
  bool expect_map(const YAML::Node& node, const std::string& path,
                  std::initializer_list<std::string_view> known) {
    if (!node.IsMap()) {
      issues.push_back({path.empty() ? "<root>" : path, "must be a mapping"});
      return false;
    }
    for (const auto& kv : node) {
      const auto key = kv.first.as<std::string>("");
      if (std::find(known.begin(), known.end(), key) == known.end()) {
        std::string allowed;
        for (auto k : known) allowed += (allowed.empty() ? "" : ", ") + std::string(k);
        issues.push_back(
            {join(path, key), fmt::format("unknown field; allowed here: {}", allowed)});
      }
    }
    return true;
  }

  void read_string(const YAML::Node& parent, const std::string& path, const char* key,
                   std::string& out) {
    const auto node = parent[key];
    if (!node) return;
    if (!node.IsScalar()) {
      issues.push_back({join(path, key), "must be a string"});
      return;
    }
    out = node.Scalar();
  }

  template <class T>
  void read_number(const YAML::Node& parent, const std::string& path, const char* key, T& out) {
    const auto node = parent[key];
    if (!node) return;
    if (!node.IsScalar()) {
      issues.push_back({join(path, key), "must be a number"});
      return;
    }
    try {
      out = node.as<T>();
    } catch (const YAML::Exception&) {
      issues.push_back(
          {join(path, key),
           fmt::format("must be {}, got '{}'", std::is_integral_v<T> ? "an integer" : "a number",
                       node.Scalar())});
    }
  }

  template <class E, std::size_t N>
  void read_enum(const YAML::Node& parent, const std::string& path, const char* key,
                 const std::array<Named<E>, N>& table, E& out) {
    const auto node = parent[key];
    if (!node) return;
    const auto value = node.IsScalar() ? value_of(table, node.Scalar()) : std::nullopt;
    if (!value) {
      issues.push_back(
          {join(path, key), fmt::format("must be one of {}, got '{}'", allowed_names(table),
                                        node.IsScalar() ? node.Scalar() : "<non-scalar>")});
      return;
    }
    out = *value;
  }

  // A rate that may be `auto` (unset: the firmware's default) or a number.
  void read_rate(const YAML::Node& parent, const std::string& path, const char* key,
                 std::optional<double>& out) {
    const auto node = parent[key];
    if (!node) return;
    if (node.IsScalar() && node.Scalar() == "auto") {
      out.reset();
      return;
    }
    double v = 0;
    const auto before = issues.size();
    read_number(parent, path, key, v);
    if (issues.size() == before) {
      out = v;
    } else {
      issues.back().message += " or 'auto'";
    }
  }

  void read_camera(const YAML::Node& node, const std::string& path, CameraConfig& cam) {
    if (!expect_map(node, path,
                    {"device", "bus", "orientation", "width", "height", "fps", "mount_rotation"}))
      return;
    read_string(node, path, "device", cam.device);
    read_enum(node, path, "bus", kBusNames, cam.bus);
    read_enum(node, path, "orientation", kOrientationNames, cam.orientation);
    read_number(node, path, "width", cam.width);
    read_number(node, path, "height", cam.height);
    read_number(node, path, "fps", cam.fps);
    if (const auto mount = node["mount_rotation"]) {
      const auto mpath = join(path, "mount_rotation");
      if (expect_map(mount, mpath, {"roll_deg", "pitch_deg", "yaw_deg"})) {
        read_number(mount, mpath, "roll_deg", cam.mount_rpy_deg[0]);
        read_number(mount, mpath, "pitch_deg", cam.mount_rpy_deg[1]);
        read_number(mount, mpath, "yaw_deg", cam.mount_rpy_deg[2]);
      }
    }
  }

  static std::string join(const std::string& path, std::string_view key) {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
  }
};

void check_range(std::vector<ConfigIssue>& issues, const std::string& field, double value,
                 double lo, double hi) {
  if (!(value >= lo && value <= hi)) {  // also catches NaN
    issues.push_back({field, fmt::format("must be in [{}, {}], got {}", lo, hi, value)});
  }
}

// Per-firmware bounds of each stream (DESIGN §6): the upper ones are what the autopilot can use,
// the lower ones keep the stream inside its timeout with margin.
struct RateRule {
  double lo;
  double hi;
  const char* why;  // shown when the value is out of range; nullptr: the stream does not exist
};

RateRule flow_rule(Firmware fw) {
  switch (fw) {
    case Firmware::kArduPilot:
      return {4, 20, "EKF3 drops flow samples closer than 50 ms"};
    case Firmware::kPx4:
      return {4, 200, "PX4 sums windows; above the camera rate nothing changes"};
    case Firmware::kInav:
      return {10, 200, "iNav times optic flow out after 200 ms"};
  }
  return {4, 200, ""};
}

RateRule distance_rule(Firmware fw) {
  switch (fw) {
    case Firmware::kArduPilot:
      return {4, 100, "ArduPilot's MAVLink rangefinder times out after 500 ms"};
    case Firmware::kPx4:
      return {0, 0, nullptr};  // the distance rides inside OPTICAL_FLOW_RAD
    case Firmware::kInav:
      return {10, 200, "iNav times the rangefinder out after 200 ms"};
  }
  return {4, 100, ""};
}

RateRule vio_rule(Firmware fw) {
  switch (fw) {
    case Firmware::kArduPilot:
      return {4, 200, "ArduPilot marks the source unhealthy after 300 ms without data"};
    case Firmware::kPx4:
      return {10, 200, "PX4 will not start vision fusion across gaps over 200 ms"};
    case Firmware::kInav:
      return {0, 0, nullptr};  // iNav has no vision input
  }
  return {4, 200, ""};
}

void check_rate(std::vector<ConfigIssue>& issues, const char* field,
                const std::optional<double>& hz, Firmware fw, RateRule rule,
                const char* absent_reason) {
  if (!hz) return;
  if (rule.why == nullptr) {
    issues.push_back({field, fmt::format("firmware.type {} has no such stream ({}); leave it unset "
                                         "or 'auto', got {}",
                                         to_string(fw), absent_reason, *hz)});
    return;
  }
  if (!(*hz >= rule.lo && *hz <= rule.hi)) {  // also catches NaN
    issues.push_back({field, fmt::format("must be in [{}, {}] for firmware.type {} ({}), got {}",
                                         rule.lo, rule.hi, to_string(fw), rule.why, *hz)});
  }
}

void validate_rates(std::vector<ConfigIssue>& issues, const Config& c) {
  const auto& r = c.mavlink.rates;
  check_rate(issues, "mavlink.rates.flow_hz", r.flow_hz, c.firmware, flow_rule(c.firmware), "");
  check_rate(issues, "mavlink.rates.distance_hz", r.distance_hz, c.firmware,
             distance_rule(c.firmware), "PX4 takes the distance inside OPTICAL_FLOW_RAD");
  check_rate(issues, "mavlink.rates.vio_hz", r.vio_hz, c.firmware, vio_rule(c.firmware),
             "iNav has no vision position input");
}

void validate_camera(std::vector<ConfigIssue>& issues, const std::string& path,
                     const CameraConfig& cam) {
  if (cam.bus == CameraBus::kUvc) {
    if (auto p = device_path_problem(cam.device, true)) issues.push_back({path + ".device", *p});
  } else if (cam.device != "auto" && cam.device.empty()) {
    issues.push_back({path + ".device", "must be 'auto' or a libcamera camera id"});
  }
  check_range(issues, path + ".width", cam.width, 64, 4096);
  check_range(issues, path + ".height", cam.height, 48, 4096);
  check_range(issues, path + ".fps", cam.fps, 1, 240);
  static constexpr std::array<const char*, 3> kAxes{"roll_deg", "pitch_deg", "yaw_deg"};
  for (std::size_t i = 0; i < 3; ++i) {
    check_range(issues, path + ".mount_rotation." + kAxes[i], cam.mount_rpy_deg[i], -180, 180);
  }
}

}  // namespace

const std::vector<Mode>& all_modes() {
  static const std::vector<Mode> modes = [] {
    std::vector<Mode> m;
    m.reserve(kModeNames.size());
    for (const auto& n : kModeNames) m.push_back(n.value);
    return m;
  }();
  return modes;
}

std::string_view to_string(Mode mode) {
  return name_of(kModeNames, mode);
}
std::string_view to_string(CameraBus v) {
  return name_of(kBusNames, v);
}
std::string_view to_string(CameraOrientation v) {
  return name_of(kOrientationNames, v);
}
std::string_view to_string(RangefinderTopology v) {
  return name_of(kTopologyNames, v);
}
std::string_view to_string(RangefinderDriver v) {
  return name_of(kDriverNames, v);
}
std::string_view to_string(Firmware v) {
  return name_of(kFirmwareNames, v);
}
std::string_view to_string(ImuSourceKind v) {
  return name_of(kImuNames, v);
}

Result<Mode> parse_mode(std::string_view name) {
  if (auto m = value_of(kModeNames, name)) return *m;
  return fail(ErrorCode::kInvalidArgument, "mode: must be one of {}, got '{}'",
              allowed_names(kModeNames), name);
}

Result<Firmware> parse_firmware(std::string_view name) {
  if (auto f = value_of(kFirmwareNames, name)) return *f;
  return fail(ErrorCode::kInvalidArgument, "firmware.type: must be one of {}, got '{}'",
              allowed_names(kFirmwareNames), name);
}

MavlinkRates default_rates(Firmware firmware) {
  MavlinkRates r;
  if (firmware == Firmware::kArduPilot)
    r.flow_hz = 20.0;  // EKF3: samples < 50 ms apart are dropped
  return r;
}

MavlinkRates resolved_rates(const Config& config) {
  MavlinkRates r = default_rates(config.firmware);
  const auto& set = config.mavlink.rates;
  if (set.flow_hz) r.flow_hz = set.flow_hz;
  if (set.distance_hz) r.distance_hz = set.distance_hz;
  if (set.vio_hz) r.vio_hz = set.vio_hz;
  return r;
}

bool is_vio_mode(Mode mode) {
  return mode == Mode::kVioOpenvins || mode == Mode::kVioVinsFusion || mode == Mode::kVio ||
         mode == Mode::kHybridOfPlusVio;
}

bool is_flow_mode(Mode mode) {
  return mode == Mode::kOpticalFlow || mode == Mode::kOpticalFlowDegraded ||
         mode == Mode::kHybridOfPlusVio;
}

std::vector<ConfigIssue> validate(const Config& c) {
  std::vector<ConfigIssue> issues;
  validate_camera(issues, "camera", c.camera);
  if (c.secondary_camera) validate_camera(issues, "secondary_camera", *c.secondary_camera);

  // Rangefinder.
  if (c.rangefinder.device != "auto") {
    if (auto p = device_path_problem(c.rangefinder.device, true))
      issues.push_back({"rangefinder.device", *p});
  }
  if (!is_standard_baud(c.rangefinder.baud)) {
    issues.push_back(
        {"rangefinder.baud",
         fmt::format("must be a standard rate (9600…4000000), got {}", c.rangefinder.baud)});
  }
  if (!(c.rangefinder.noise_limit_m >= 0.0 && c.rangefinder.noise_limit_m <= 1.0)) {
    issues.push_back({"rangefinder.noise_limit_m",
                      fmt::format("must be in [0, 1] m (0 = no noise check), got {}",
                                  c.rangefinder.noise_limit_m)});
  }
  const bool companion_owned = c.rangefinder.topology == RangefinderTopology::kCompanion ||
                               c.rangefinder.topology == RangefinderTopology::kBoth;
  if (companion_owned && (c.rangefinder.driver == RangefinderDriver::kNone ||
                          c.rangefinder.driver == RangefinderDriver::kRelay)) {
    issues.push_back(
        {"rangefinder.driver",
         fmt::format("topology '{}' needs a companion-side driver (auto, tfluna, lidarlite, "
                     "vl53l1x), got '{}'",
                     to_string(c.rangefinder.topology), to_string(c.rangefinder.driver))});
  }

  // MAVLink.
  if (auto p = link_url_problem(c.mavlink.url)) issues.push_back({"mavlink.url", *p});
  check_range(issues, "mavlink.system_id", c.mavlink.system_id, 1, 255);
  check_range(issues, "mavlink.fc_system_id", c.mavlink.fc_system_id, 1, 255);
  check_range(issues, "mavlink.fc_component_id", c.mavlink.fc_component_id, 1, 255);
  check_range(issues, "mavlink.flow_component_id", c.mavlink.flow_component_id, 1, 255);
  check_range(issues, "mavlink.vio_component_id", c.mavlink.vio_component_id, 1, 255);
  if (c.mavlink.flow_component_id == c.mavlink.vio_component_id) {
    issues.push_back(
        {"mavlink.vio_component_id", fmt::format("must differ from mavlink.flow_component_id ({})",
                                                 c.mavlink.flow_component_id)});
  }
  if (c.mavlink.flow_component_id == c.mavlink.fc_component_id) {
    issues.push_back({"mavlink.flow_component_id", "must differ from mavlink.fc_component_id"});
  }

  validate_rates(issues, c);

  // IMU.
  if (c.imu.device != "auto") {
    if (auto p = device_path_problem(c.imu.device, true)) issues.push_back({"imu.device", *p});
  }

  // HTTP and paths.
  check_range(issues, "http.port", c.http.port, 1, 65535);
  if (c.http.bind.empty()) issues.push_back({"http.bind", "must be an address such as 127.0.0.1"});
  if (c.http.token_file.empty() || c.http.token_file.front() != '/') {
    issues.push_back(
        {"http.token_file", fmt::format("must be an absolute path, got '{}'", c.http.token_file)});
  }
  if (c.data_dir.empty() || c.data_dir.front() != '/') {
    issues.push_back({"data_dir", fmt::format("must be an absolute path, got '{}'", c.data_dir)});
  }
  check_range(issues, "output_rate_hz", c.output_rate_hz, 1, 200);
  check_range(issues, "flow_quality_min", c.flow_quality_min, 0, 255);

  // Cross-field rules (DESIGN §4).
  if (c.firmware == Firmware::kInav && is_vio_mode(c.mode)) {
    issues.push_back(
        {"mode", fmt::format("'{}' is not possible with firmware.type inav (iNav has no vision "
                             "position input); allowed with inav: off, optical_flow, "
                             "optical_flow_degraded",
                             to_string(c.mode))});
  }
  if ((c.mode == Mode::kOpticalFlow || c.mode == Mode::kOpticalFlowDegraded) &&
      (c.camera.orientation == CameraOrientation::kForward ||
       c.camera.orientation == CameraOrientation::kSide)) {
    issues.push_back({"camera.orientation",
                      fmt::format("mode '{}' needs a downward camera (auto or downward), got '{}'",
                                  to_string(c.mode), to_string(c.camera.orientation))});
  }
  if (c.mode == Mode::kOpticalFlow && c.rangefinder.topology == RangefinderTopology::kNone) {
    issues.push_back({"rangefinder.topology",
                      "mode 'optical_flow' needs a rangefinder (companion, fc or both); use mode "
                      "'optical_flow_degraded' to fly without one"});
  }
  if (c.mode == Mode::kHybridOfPlusVio) {
    if (!c.secondary_camera) {
      issues.push_back({"secondary_camera", "mode 'hybrid_of_plus_vio' needs a second camera"});
    } else {
      const auto& a = c.camera;
      const auto& b = *c.secondary_camera;
      if (a.device == b.device) {
        issues.push_back(
            {"secondary_camera.device",
             fmt::format("must be a different camera from camera.device ('{}')", a.device)});
      }
      const bool opposite = (a.orientation == CameraOrientation::kForward &&
                             b.orientation == CameraOrientation::kDownward) ||
                            (a.orientation == CameraOrientation::kDownward &&
                             b.orientation == CameraOrientation::kForward);
      if (!opposite) {
        issues.push_back(
            {"secondary_camera.orientation",
             fmt::format("hybrid needs one forward and one downward camera, got camera '{}' "
                         "and secondary_camera '{}'",
                         to_string(a.orientation), to_string(b.orientation))});
      }
    }
  }
  return issues;
}

Result<Config> parse_config(std::string_view yaml_text) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kParse, "config is not valid YAML: line {}, column {}: {}",
                e.mark.line + 1, e.mark.column + 1, e.msg);
  }
  Config c;
  Reader r;
  if (root.IsNull()) return fail(ErrorCode::kParse, "config is empty");
  try {
    if (r.expect_map(root, "",
                     {"mode", "camera", "secondary_camera", "rangefinder", "firmware", "mavlink",
                      "imu", "http", "output_rate_hz", "flow_quality_min", "data_dir"})) {
      r.read_enum(root, "", "mode", kModeNames, c.mode);
      if (const auto cam = root["camera"]) r.read_camera(cam, "camera", c.camera);
      if (const auto cam2 = root["secondary_camera"]; cam2 && !cam2.IsNull()) {
        c.secondary_camera.emplace();
        r.read_camera(cam2, "secondary_camera", *c.secondary_camera);
      }
      if (const auto rf = root["rangefinder"]) {
        if (r.expect_map(rf, "rangefinder",
                         {"topology", "driver", "device", "baud", "noise_limit_m"})) {
          r.read_enum(rf, "rangefinder", "topology", kTopologyNames, c.rangefinder.topology);
          r.read_enum(rf, "rangefinder", "driver", kDriverNames, c.rangefinder.driver);
          r.read_string(rf, "rangefinder", "device", c.rangefinder.device);
          r.read_number(rf, "rangefinder", "baud", c.rangefinder.baud);
          r.read_number(rf, "rangefinder", "noise_limit_m", c.rangefinder.noise_limit_m);
        }
      }
      if (const auto fw = root["firmware"]) {
        if (r.expect_map(fw, "firmware", {"type"}))
          r.read_enum(fw, "firmware", "type", kFirmwareNames, c.firmware);
      }
      if (const auto ml = root["mavlink"]) {
        if (r.expect_map(ml, "mavlink",
                         {"url", "system_id", "fc_system_id", "fc_component_id",
                          "flow_component_id", "vio_component_id", "rates"})) {
          r.read_string(ml, "mavlink", "url", c.mavlink.url);
          r.read_number(ml, "mavlink", "system_id", c.mavlink.system_id);
          r.read_number(ml, "mavlink", "fc_system_id", c.mavlink.fc_system_id);
          r.read_number(ml, "mavlink", "fc_component_id", c.mavlink.fc_component_id);
          r.read_number(ml, "mavlink", "flow_component_id", c.mavlink.flow_component_id);
          r.read_number(ml, "mavlink", "vio_component_id", c.mavlink.vio_component_id);
          if (const auto rates = ml["rates"]) {
            if (r.expect_map(rates, "mavlink.rates", {"flow_hz", "distance_hz", "vio_hz"})) {
              r.read_rate(rates, "mavlink.rates", "flow_hz", c.mavlink.rates.flow_hz);
              r.read_rate(rates, "mavlink.rates", "distance_hz", c.mavlink.rates.distance_hz);
              r.read_rate(rates, "mavlink.rates", "vio_hz", c.mavlink.rates.vio_hz);
            }
          }
        }
      }
      if (const auto imu = root["imu"]) {
        if (r.expect_map(imu, "imu", {"source", "device"})) {
          r.read_enum(imu, "imu", "source", kImuNames, c.imu.source);
          r.read_string(imu, "imu", "device", c.imu.device);
        }
      }
      if (const auto http = root["http"]) {
        if (r.expect_map(http, "http", {"bind", "port", "token_file"})) {
          r.read_string(http, "http", "bind", c.http.bind);
          r.read_number(http, "http", "port", c.http.port);
          r.read_string(http, "http", "token_file", c.http.token_file);
        }
      }
      r.read_number(root, "", "output_rate_hz", c.output_rate_hz);
      r.read_number(root, "", "flow_quality_min", c.flow_quality_min);
      r.read_string(root, "", "data_dir", c.data_dir);
    }
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kParse, "config: {}", e.what());
  }
  // Type errors first: range checks on a field that did not parse would only repeat them.
  auto issues = std::move(r.issues);
  if (issues.empty()) issues = validate(c);
  if (!issues.empty()) {
    std::string msg =
        fmt::format("config has {} problem{}:", issues.size(), issues.size() == 1 ? "" : "s");
    for (const auto& i : issues) msg += fmt::format("\n  {}: {}", i.field, i.message);
    return fail(ErrorCode::kInvalidArgument, "{}", msg);
  }
  return c;
}

Result<Config> load_config_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(ErrorCode::kNotFound, "cannot open config file '{}'", path.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return fail(ErrorCode::kIo, "cannot read config file '{}'", path.string());
  auto parsed = parse_config(ss.str());
  if (!parsed) {
    return tl::unexpected(
        Error{parsed.error().code, fmt::format("{}: {}", path.string(), parsed.error().message)});
  }
  return parsed;
}

namespace {
// Unset rates stay `auto` so a later firmware change still picks that firmware's default.
void emit_rate(YAML::Emitter& e, const char* key, const std::optional<double>& hz) {
  e << YAML::Key << key << YAML::Value;
  if (hz) {
    e << *hz;
  } else {
    e << "auto";
  }
}

void emit_camera(YAML::Emitter& e, const CameraConfig& cam) {
  e << YAML::BeginMap;
  e << YAML::Key << "device" << YAML::Value << cam.device;
  e << YAML::Key << "bus" << YAML::Value << std::string(to_string(cam.bus));
  e << YAML::Key << "orientation" << YAML::Value << std::string(to_string(cam.orientation));
  e << YAML::Key << "width" << YAML::Value << cam.width;
  e << YAML::Key << "height" << YAML::Value << cam.height;
  e << YAML::Key << "fps" << YAML::Value << cam.fps;
  e << YAML::Key << "mount_rotation" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "roll_deg" << YAML::Value << cam.mount_rpy_deg[0];
  e << YAML::Key << "pitch_deg" << YAML::Value << cam.mount_rpy_deg[1];
  e << YAML::Key << "yaw_deg" << YAML::Value << cam.mount_rpy_deg[2];
  e << YAML::EndMap << YAML::EndMap;
}
}  // namespace

std::string to_yaml(const Config& c) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "mode" << YAML::Value << std::string(to_string(c.mode));
  e << YAML::Key << "camera" << YAML::Value;
  emit_camera(e, c.camera);
  if (c.secondary_camera) {
    e << YAML::Key << "secondary_camera" << YAML::Value;
    emit_camera(e, *c.secondary_camera);
  }
  e << YAML::Key << "rangefinder" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "topology" << YAML::Value << std::string(to_string(c.rangefinder.topology));
  e << YAML::Key << "driver" << YAML::Value << std::string(to_string(c.rangefinder.driver));
  e << YAML::Key << "device" << YAML::Value << c.rangefinder.device;
  e << YAML::Key << "baud" << YAML::Value << c.rangefinder.baud;
  e << YAML::Key << "noise_limit_m" << YAML::Value << c.rangefinder.noise_limit_m;
  e << YAML::EndMap;
  e << YAML::Key << "firmware" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "type" << YAML::Value << std::string(to_string(c.firmware)) << YAML::EndMap;
  e << YAML::Key << "mavlink" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "url" << YAML::Value << c.mavlink.url;
  e << YAML::Key << "system_id" << YAML::Value << c.mavlink.system_id;
  e << YAML::Key << "fc_system_id" << YAML::Value << c.mavlink.fc_system_id;
  e << YAML::Key << "fc_component_id" << YAML::Value << c.mavlink.fc_component_id;
  e << YAML::Key << "flow_component_id" << YAML::Value << c.mavlink.flow_component_id;
  e << YAML::Key << "vio_component_id" << YAML::Value << c.mavlink.vio_component_id;
  e << YAML::Key << "rates" << YAML::Value << YAML::BeginMap;
  emit_rate(e, "flow_hz", c.mavlink.rates.flow_hz);
  emit_rate(e, "distance_hz", c.mavlink.rates.distance_hz);
  emit_rate(e, "vio_hz", c.mavlink.rates.vio_hz);
  e << YAML::EndMap;
  e << YAML::EndMap;
  e << YAML::Key << "imu" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "source" << YAML::Value << std::string(to_string(c.imu.source));
  e << YAML::Key << "device" << YAML::Value << c.imu.device << YAML::EndMap;
  e << YAML::Key << "http" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "bind" << YAML::Value << c.http.bind;
  e << YAML::Key << "port" << YAML::Value << c.http.port;
  e << YAML::Key << "token_file" << YAML::Value << c.http.token_file << YAML::EndMap;
  e << YAML::Key << "output_rate_hz" << YAML::Value << c.output_rate_hz;
  e << YAML::Key << "flow_quality_min" << YAML::Value << c.flow_quality_min;
  e << YAML::Key << "data_dir" << YAML::Value << c.data_dir;
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

ConfigStore::ConfigStore(Config initial)
    : current_(std::make_shared<const Config>(std::move(initial))) {}

std::shared_ptr<const Config> ConfigStore::current() const {
  std::lock_guard lock(mutex_);
  return current_;
}

Status ConfigStore::replace(const Config& candidate) {
  const auto issues = validate(candidate);
  if (!issues.empty()) {
    std::string msg = "config rejected, keeping the previous one:";
    for (const auto& i : issues) msg += fmt::format("\n  {}: {}", i.field, i.message);
    return fail(ErrorCode::kInvalidArgument, "{}", msg);
  }
  auto next = std::make_shared<const Config>(candidate);
  std::lock_guard lock(mutex_);
  current_ = std::move(next);
  return ok();
}

Status ConfigStore::reload(const std::filesystem::path& path) {
  auto loaded = load_config_file(path);
  if (!loaded) {
    return fail(loaded.error().code, "config reload failed, keeping the previous one: {}",
                loaded.error().message);
  }
  return replace(*loaded);
}

}  // namespace vn
