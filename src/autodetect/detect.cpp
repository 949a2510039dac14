#include "autodetect/detect.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <sstream>
#include <string_view>

#include "imu/bmi088_i2c.hpp"
#include "rangefinder/lidarlite_i2c.hpp"
#include "rangefinder/tfluna_uart.hpp"
#include "rangefinder/vl53l1x_i2c.hpp"

namespace vn::autodetect {

namespace fs = std::filesystem;

namespace {

std::string trim(std::string s) {
  auto not_space = [](unsigned char c) { return !std::isspace(c); };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  return s;
}

std::string normalise_profile(std::string s) {
  s = trim(std::move(s));
  if (s.size() >= 2 && (s.front() == '"' || s.front() == '\'') && s.back() == s.front()) {
    s = s.substr(1, s.size() - 2);
  }
  for (auto& c : s) {
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (c == '-' || c == ' ') c = '_';
  }
  return s;
}

bool is_ground_station_name(const std::string& n) {
  return n == "ground_station" || n == "groundstation" || n == "gcs" || n == "ground";
}

bool starts_with(std::string_view s, std::string_view p) {
  return s.substr(0, p.size()) == p;
}

// Receivers of MIPI CSI-2 / parallel camera interfaces on the SoCs people fly.
constexpr std::array<std::string_view, 20> kCsiDrivers{
    "unicam",       "bcm2835-unicam", "rp1-cfe",    "rkisp1",      "rkcif",
    "rockchip-cif", "sun6i-csi",      "sun6i-isp",  "tegra-video", "tegra-vi",
    "imx7-csi",     "imx-media",      "mxc-isi",    "qcom-camss",  "camss",
    "cdns-csi2rx",  "j721e-csi2rx",   "stm32-dcmi", "atmel-isc",   "mtk-cam"};

// V4L2 memory-to-memory devices (codecs, ISPs used as converters) are not cameras.
constexpr uint32_t kCapM2m = 0x00008000;
constexpr uint32_t kCapM2mMplane = 0x00004000;

std::string hex2(unsigned v) {
  return fmt::format("0x{:02x}", v);
}

}  // namespace

std::optional<std::string> fc_port_from_mavlink_url(const std::string& url) {
  constexpr std::string_view kPrefix = "serial:";
  if (!starts_with(url, kPrefix)) return std::nullopt;
  std::string rest = url.substr(kPrefix.size());
  const auto colon = rest.rfind(':');
  if (colon != std::string::npos && colon > 0 &&
      std::all_of(rest.begin() + static_cast<long>(colon) + 1, rest.end(),
                  [](unsigned char c) { return std::isdigit(c); })) {
    rest = rest.substr(0, colon);
  }
  if (rest.empty()) return std::nullopt;
  return rest;
}

ProfileInfo detect_profile(const hal::DeviceTree& tree,
                           const std::function<std::optional<std::string>(const char*)>& getenv) {
  ProfileInfo p;
  p.source = "none";
  if (auto text = tree.read_text("/etc/ados/profile.conf")) {
    std::istringstream in(*text);
    std::string line;
    while (std::getline(in, line)) {
      line = trim(line.substr(0, line.find('#')));
      if (line.empty()) continue;
      const auto eq = line.find('=');
      if (eq == std::string::npos) {
        p.name = normalise_profile(line);
      } else {
        const std::string key = normalise_profile(line.substr(0, eq));
        if (key == "profile" || key == "ados_profile")
          p.name = normalise_profile(line.substr(eq + 1));
      }
      if (!p.name.empty()) break;
    }
    if (!p.name.empty()) p.source = "/etc/ados/profile.conf";
  }
  if (p.name.empty() && getenv) {
    if (auto env = getenv("ADOS_PROFILE"); env && !trim(*env).empty()) {
      p.name = normalise_profile(*env);
      p.source = "ADOS_PROFILE";
    }
  }
  p.ground_station = is_ground_station_name(p.name);
  return p;
}

Status profile_allows_service(const ProfileInfo& profile) {
  if (profile.ground_station) {
    return fail(ErrorCode::kUnavailable,
                "host profile '{}' (from {}) is a ground station: vision-nav does not enable on "
                "a ground station",
                profile.name, profile.source);
  }
  return ok();
}

namespace {

void detect_cameras(const DetectOptions& o, hal::V4l2Device& video, DetectReport& r) {
  for (const auto& node : o.tree.list("/dev", "video")) {
    auto caps = hal::query_caps(video, o.tree.host_path(node).string());
    if (!caps) {
      r.skipped_video.push_back(fmt::format("{}: {}", node, caps.error().message));
      continue;
    }
    const uint32_t c = caps->capabilities;
    if ((c & (kCapM2m | kCapM2mMplane)) != 0) {
      r.skipped_video.push_back(
          fmt::format("{}: memory-to-memory device ({})", node, caps->driver));
      continue;
    }
    if ((c & (hal::kCapVideoCapture | hal::kCapVideoCaptureMplane)) == 0) {
      r.skipped_video.push_back(
          fmt::format("{}: no video capture ({} metadata/output node)", node, caps->driver));
      continue;
    }
    CameraInfo cam;
    cam.device = node;
    cam.driver = caps->driver;
    cam.card = caps->card;
    cam.bus_info = caps->bus_info;
    // sysfs: /sys/class/video4linux/videoN/device is a link into the bus the node hangs off,
    // and a media controller (mediaN) beside it is how CSI pipelines are described.
    const std::string sys = "/sys/class/video4linux/" + fs::path(node).filename().string();
    std::error_code ec;
    const fs::path dev_link = fs::canonical(o.tree.resolve(sys + "/device"), ec);
    const std::string dev_path = ec ? std::string() : dev_link.generic_string();
    const bool sys_usb = dev_path.find("/usb") != std::string::npos;
    const bool has_media = !o.tree.list(sys + "/device", "media").empty();
    const bool csi_driver =
        std::find(kCsiDrivers.begin(), kCsiDrivers.end(), cam.driver) != kCsiDrivers.end();
    if (cam.driver == "uvcvideo") {
      cam.bus = CameraBus::kUvc;
      cam.why_bus = "driver uvcvideo";
    } else if (starts_with(cam.bus_info, "usb-") || sys_usb) {
      cam.bus = CameraBus::kUvc;
      cam.why_bus = starts_with(cam.bus_info, "usb-") ? "bus_info " + cam.bus_info
                                                      : "sysfs device on a USB bus";
    } else if (csi_driver) {
      cam.bus = CameraBus::kCsi;
      cam.why_bus =
          "CSI receiver driver " + cam.driver + (has_media ? " with media controller" : "");
    } else if (starts_with(cam.bus_info, "platform:") && has_media) {
      cam.bus = CameraBus::kCsi;
      cam.why_bus = "platform device with a media controller (" + cam.bus_info + ")";
    } else {
      cam.bus = CameraBus::kUvc;
      cam.why_bus = "driver " + cam.driver + " not a known CSI receiver: treated as plain V4L2";
    }
    r.cameras.push_back(std::move(cam));
  }
}

void detect_i2c(const DetectOptions& o, const Clock& clock, DetectReport& r) {
  for (const auto& bus_path : o.tree.list("/dev", "i2c-")) {
    auto bus = o.open_i2c(o.tree.host_path(bus_path).string());
    if (!bus) {
      r.problems.push_back(fmt::format("{}: {}", bus_path, bus.error().message));
      continue;
    }
    rangefinder::Vl53l1xI2c vl(**bus, clock);
    if (vl.probe()) {
      r.rangefinders.push_back(
          {RangefinderDriver::kVl53l1x, bus_path, "VL53L1X: model id 0xEACC at 0x29"});
    }
    rangefinder::LidarLiteOptions llo;
    llo.busy_poll_interval_us = 1000;
    rangefinder::LidarLiteI2c ll(**bus, clock, llo);
    if (ll.probe()) {
      r.rangefinders.push_back({RangefinderDriver::kLidarlite, bus_path,
                                "LIDAR-Lite v3 at 0x62: health bit set, acquisition completed"});
    }
    if (r.imu != ImuSourceKind::kBmi088I2c) {
      for (auto [acc, gyr] :
           {std::pair<uint8_t, uint8_t>{0x18, 0x68}, {0x19, 0x69}, {0x18, 0x69}, {0x19, 0x68}}) {
        imu::Bmi088Options bo;
        bo.accel_addr = acc;
        bo.gyro_addr = gyr;
        imu::Bmi088I2c bmi(**bus, clock, bo);
        if (bmi.probe()) {
          r.imu = ImuSourceKind::kBmi088I2c;
          r.imu_device = bus_path;
          r.imu_accel_addr = acc;
          r.imu_gyro_addr = gyr;
          r.imu_detail = fmt::format("BMI088 on {}: accel chip id 0x1E at {}, gyro 0x0F at {}",
                                     bus_path, hex2(acc), hex2(gyr));
          break;
        }
      }
    }
  }
}

void detect_uart(const DetectOptions& o, const Clock& clock, DetectReport& r) {
  std::optional<std::string> fc_canonical;
  if (r.fc_serial_port) fc_canonical = o.tree.canonical(*r.fc_serial_port);
  std::set<std::string> seen;
  std::vector<std::string> candidates;
  for (std::string_view prefix : {"ttyUSB", "ttyACM", "ttyAMA", "ttyTHS", "ttyS", "serial"}) {
    for (auto& p : o.tree.list("/dev", prefix)) candidates.push_back(p);
  }
  for (const auto& port : candidates) {
    const std::string canon = o.tree.canonical(port);
    if (fc_canonical && canon == *fc_canonical) continue;  // never touch the FC's port
    if (!seen.insert(canon).second) continue;              // same port under another name
    // PCs expose 4–32 ttyS nodes with no UART behind them; the 8250 driver says so with
    // type 0 (PORT_UNKNOWN). Listening on those would only add seconds to start-up.
    const std::string tty = fs::path(canon).filename().string();
    if (starts_with(tty, "ttyS")) {
      if (auto type = o.tree.read_line("/sys/class/tty/" + tty + "/type"); type && *type == "0") {
        continue;
      }
    }
    const std::string host = o.tree.host_path(port).string();
    std::error_code ec;
    if (fs::is_directory(host, ec)) continue;  // /dev/serial/ holds by-id links, not a port
    rangefinder::TfLunaOptions to;
    to.read_timeout_ms = 20;
    to.silence_timeout_ns = int64_t{o.uart_listen_ms} * kNsPerMs;
    to.baud = o.tfluna_baud;
    rangefinder::TfLunaUart tf(
        [&]() -> Result<std::unique_ptr<hal::SerialPort>> {
          return o.open_serial(host, o.tfluna_baud);
        },
        clock, to);
    r.uart_probed.push_back(port);
    auto st = tf.probe();
    if (st) {
      r.rangefinders.push_back(
          {RangefinderDriver::kTfluna, port,
           fmt::format("TF-Luna: valid frames at {} baud (listened only)", o.tfluna_baud)});
    } else if (st.error().code != ErrorCode::kNotFound) {
      r.problems.push_back(fmt::format("{}: {}", port, st.error().message));
    }
  }
}

void suggest(const DetectOptions& o, DetectReport& r) {
  if (r.profile.ground_station) {
    r.suggested_mode = Mode::kOff;
    r.suggested_mode_reason =
        fmt::format("host profile '{}' is a ground station: the service stays off", r.profile.name);
    return;
  }
  if (r.cameras.empty()) {
    r.suggested_mode = Mode::kOff;
    r.suggested_mode_reason = "no usable camera found: nothing to estimate from";
    return;
  }
  const CameraInfo& cam = r.cameras.front();
  const std::string cam_text = fmt::format("{} ({}, {})", cam.device, to_string(cam.bus),
                                           cam.card.empty() ? cam.driver : cam.card);
  if (!r.rangefinders.empty()) {
    const auto& rf = r.rangefinders.front();
    r.suggested_mode = Mode::kOpticalFlow;
    r.suggested_mode_reason = fmt::format(
        "camera {} with rangefinder {} on {}: optical flow scaled "
        "by measured height",
        cam_text, to_string(rf.driver), rf.device);
  } else {
    r.suggested_mode = Mode::kOpticalFlowDegraded;
    r.suggested_mode_reason = fmt::format(
        "camera {} but no rangefinder (none on I2C or UART; {}): optical flow scaled by the "
        "MAVLink height ladder",
        cam_text,
        o.fc_distance_sensor.has_value() ? "the FC sends no DISTANCE_SENSOR"
                                         : "the FC's DISTANCE_SENSOR was not checked: no link");
  }
  if (r.imu != ImuSourceKind::kAuto) {
    r.suggested_mode_reason +=
        "; VIO is possible with this IMU once the camera and camera-IMU calibration exist";
  }
}

}  // namespace

I2cOpener default_i2c_opener() {
  return [](const std::string& path) -> Result<std::shared_ptr<hal::I2cBus>> {
    auto bus = hal::LinuxI2cBus::open(path);
    if (!bus) return tl::unexpected(bus.error());
    return std::shared_ptr<hal::I2cBus>(std::move(*bus));
  };
}

SerialPortOpener default_serial_opener() {
  return [](const std::string& path, int baud) -> Result<std::unique_ptr<hal::SerialPort>> {
    auto port = hal::TermiosSerialPort::open(path, {.baud = baud, .exclusive = true});
    if (!port) return tl::unexpected(port.error());
    return std::unique_ptr<hal::SerialPort>(std::move(*port));
  };
}

Result<DetectReport> detect(const DetectOptions& options) {
  DetectOptions o = options;
  if (o.uart_listen_ms <= 0) {
    return fail(ErrorCode::kInvalidArgument, "detect: uart_listen_ms must be > 0, got {}",
                o.uart_listen_ms);
  }
  if (!o.getenv) {
    o.getenv = [](const char* name) -> std::optional<std::string> {
      const char* v = std::getenv(name);  // NOLINT(concurrency-mt-unsafe): start-up, one thread
      if (v == nullptr) return std::nullopt;
      return std::string(v);
    };
  }
  if (!o.video) o.video = hal::make_system_v4l2_device();
  if (!o.open_i2c) o.open_i2c = default_i2c_opener();
  if (!o.open_serial) o.open_serial = default_serial_opener();
  const Clock& clock = o.clock != nullptr ? *o.clock : MonotonicClock::instance();

  DetectReport r;
  r.profile = detect_profile(o.tree, o.getenv);
  r.fc_serial_port = fc_port_from_mavlink_url(o.mavlink_url);
  detect_cameras(o, *o.video, r);
  if (o.probe_i2c) detect_i2c(o, clock, r);
  if (o.probe_uart) detect_uart(o, clock, r);
  if (o.fc_distance_sensor.value_or(false)) {
    r.rangefinders.push_back({RangefinderDriver::kRelay, "mavlink",
                              "the flight controller sends a downward DISTANCE_SENSOR"});
  }
  const bool companion =
      std::any_of(r.rangefinders.begin(), r.rangefinders.end(),
                  [](const auto& f) { return f.driver != RangefinderDriver::kRelay; });
  const bool fc = o.fc_distance_sensor.value_or(false);
  r.rangefinder_topology = companion && fc ? RangefinderTopology::kBoth
                           : companion     ? RangefinderTopology::kCompanion
                           : fc            ? RangefinderTopology::kFc
                                           : RangefinderTopology::kNone;
  if (r.imu != ImuSourceKind::kBmi088I2c) {
    if (o.fc_imu.value_or(false)) {
      r.imu = ImuSourceKind::kMavlinkRawImu;
      r.imu_detail = "no BMI088 on I2C; the flight controller streams RAW_IMU";
    } else if (!o.fc_imu.has_value()) {
      r.imu = ImuSourceKind::kAuto;
      r.imu_detail =
          "no BMI088 on I2C; MAVLink RAW_IMU will be used if the FC streams it "
          "(not verified: no link during detect)";
    } else {
      r.imu = ImuSourceKind::kAuto;
      r.imu_detail = "no IMU: no BMI088 on I2C and the FC sends no RAW_IMU/SCALED_IMU2";
    }
  }
  suggest(o, r);
  return r;
}

std::string to_text(const DetectReport& r) {
  std::string s;
  auto line = [&](std::string_view text) {
    s += text;
    s += '\n';
  };
  line(fmt::format("profile:      {} (from {}){}",
                   r.profile.name.empty() ? "(none)" : r.profile.name, r.profile.source,
                   r.profile.ground_station ? "  GROUND STATION: service refuses to enable" : ""));
  line(fmt::format("cameras:      {}", r.cameras.size()));
  for (const auto& c : r.cameras) {
    line(fmt::format("  {}  {}  {} [{}] {}  ({})", c.device, to_string(c.bus), c.card, c.driver,
                     c.bus_info, c.why_bus));
  }
  for (const auto& sk : r.skipped_video) line("  skipped " + sk);
  line(fmt::format("rangefinder:  topology {}", to_string(r.rangefinder_topology)));
  for (const auto& f : r.rangefinders) {
    line(fmt::format("  {} on {}: {}", to_string(f.driver), f.device, f.detail));
  }
  if (r.fc_serial_port) line(fmt::format("  FC port {} excluded from probing", *r.fc_serial_port));
  line(fmt::format("imu:          {}: {}", to_string(r.imu), r.imu_detail));
  for (const auto& p : r.problems) line("problem:      " + p);
  line(fmt::format("suggested:    {}", to_string(r.suggested_mode)));
  line(fmt::format("reason:       {}", r.suggested_mode_reason));
  return s;
}

nlohmann::json to_json(const DetectReport& r) {
  nlohmann::json j;
  j["profile"] = {
      {"name", r.profile.name.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.profile.name)},
      {"source", r.profile.source},
      {"groundStation", r.profile.ground_station}};
  j["cameras"] = nlohmann::json::array();
  for (const auto& c : r.cameras) {
    j["cameras"].push_back({{"device", c.device},
                            {"bus", std::string(to_string(c.bus))},
                            {"driver", c.driver},
                            {"card", c.card},
                            {"busInfo", c.bus_info},
                            {"whyBus", c.why_bus}});
  }
  j["skippedVideo"] = r.skipped_video;
  j["detectedCameraCount"] = r.cameras.size();
  j["recommendedCameraId"] =
      r.cameras.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.cameras.front().device);
  j["rangefinders"] = nlohmann::json::array();
  for (const auto& f : r.rangefinders) {
    j["rangefinders"].push_back(
        {{"driver", std::string(to_string(f.driver))}, {"device", f.device}, {"detail", f.detail}});
  }
  j["rangefinderTopology"] = std::string(to_string(r.rangefinder_topology));
  j["detectedRangefinderDriver"] =
      r.rangefinders.empty()
          ? nlohmann::json(nullptr)
          : nlohmann::json(std::string(to_string(r.rangefinders.front().driver)));
  j["imuSource"] = r.imu == ImuSourceKind::kAuto ? nlohmann::json(nullptr)
                                                 : nlohmann::json(std::string(to_string(r.imu)));
  j["imuDetail"] = r.imu_detail;
  j["imuDevice"] = r.imu_device.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.imu_device);
  j["fcSerialPort"] =
      r.fc_serial_port ? nlohmann::json(*r.fc_serial_port) : nlohmann::json(nullptr);
  j["uartProbed"] = r.uart_probed;
  j["problems"] = r.problems;
  j["suggestedMode"] = std::string(to_string(r.suggested_mode));
  j["suggestedModeReason"] = r.suggested_mode_reason;
  return j;
}

}  // namespace vn::autodetect
