#include "app/hardware_sources.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <map>

#include "capture/v4l2_source.hpp"
#include "imu/bmi088_i2c.hpp"
#include "rangefinder/lidarlite_i2c.hpp"
#include "rangefinder/tfluna_uart.hpp"
#include "rangefinder/vl53l1x_i2c.hpp"
#ifdef VN_HAVE_LIBCAMERA
#include "capture/libcamera_source.hpp"
#endif

namespace vn::app {
namespace {

std::unique_ptr<capture::CameraSource> default_camera(const CameraConfig& c,
                                                      const std::string& device) {
#ifdef VN_HAVE_LIBCAMERA
  if (c.bus == CameraBus::kCsi) {
    capture::LibcameraOptions lo;
    // A CSI camera is named by libcamera's id, not a /dev node; "auto" = the first camera.
    if (c.device != "auto" && c.device.rfind("/dev/", 0) != 0) lo.camera = c.device;
    lo.width = c.width;
    lo.height = c.height;
    lo.fps = c.fps;
    return std::make_unique<capture::LibcameraSource>(lo);
  }
#endif
  capture::V4l2Options vo;
  vo.device = device;
  vo.width = c.width;
  vo.height = c.height;
  vo.fps = c.fps;
  return std::make_unique<capture::V4l2Source>(vo);
}

// The device for `driver`: the configured one, else the first detected with that driver.
std::optional<std::string> device_for(const Config& c, RangefinderDriver driver,
                                      const autodetect::DetectReport* report) {
  if (c.rangefinder.device != "auto") return c.rangefinder.device;
  if (report == nullptr) return std::nullopt;
  for (const auto& f : report->rangefinders) {
    if (f.driver == driver) return f.device;
  }
  return std::nullopt;
}

// Opens (once per host path) the bus at system path `device`, keeping it alive in the sources.
Result<hal::I2cBus*> open_bus(ServiceSources& s, const HardwareSourceOptions& o,
                              std::map<std::string, hal::I2cBus*>& opened,
                              const std::string& device) {
  const std::string host = o.detect.tree.host_path(device).string();
  if (auto it = opened.find(host); it != opened.end()) return it->second;
  auto bus = o.detect.open_i2c(host);
  if (!bus) return tl::unexpected(bus.error());
  s.i2c_buses.push_back(*bus);
  opened[host] = s.i2c_buses.back().get();
  return s.i2c_buses.back().get();
}

void add_rangefinder(ServiceSources& s, const Config& c, const HardwareSourceOptions& o,
                     std::map<std::string, hal::I2cBus*>& opened, const Clock& clock,
                     const autodetect::DetectReport* report) {
  const auto topo = c.rangefinder.topology;
  if (topo != RangefinderTopology::kCompanion && topo != RangefinderTopology::kBoth) return;
  RangefinderDriver driver = c.rangefinder.driver;
  if (driver == RangefinderDriver::kAuto) {
    driver = RangefinderDriver::kNone;
    if (report != nullptr) {
      for (const auto& f : report->rangefinders) {
        if (f.driver != RangefinderDriver::kRelay && f.driver != RangefinderDriver::kNone) {
          driver = f.driver;
          break;
        }
      }
    }
    if (driver == RangefinderDriver::kNone) {
      s.problems.emplace_back(
          "rangefinder.driver auto: no companion rangefinder found (I2C 0x29/0x62, UART TF-Luna)");
      return;
    }
  }
  const auto device = device_for(c, driver, report);
  if (!device) {
    s.problems.push_back(fmt::format("rangefinder.device auto: no {} found", to_string(driver)));
    return;
  }
  switch (driver) {
    case RangefinderDriver::kTfluna: {
      rangefinder::TfLunaOptions to;
      to.baud = c.rangefinder.baud;
      const std::string host = o.detect.tree.host_path(*device).string();
      auto opener = [open = o.detect.open_serial, host, baud = c.rangefinder.baud] {
        return open(host, baud);
      };
      s.rangefinder = std::make_unique<rangefinder::TfLunaUart>(opener, clock, to);
      break;
    }
    case RangefinderDriver::kLidarlite:
    case RangefinderDriver::kVl53l1x: {
      auto bus = open_bus(s, o, opened, *device);
      if (!bus) {
        s.problems.push_back(fmt::format("rangefinder {} on {}: {}", to_string(driver), *device,
                                         bus.error().message));
        return;
      }
      if (driver == RangefinderDriver::kLidarlite) {
        s.rangefinder = std::make_unique<rangefinder::LidarLiteI2c>(**bus, clock);
      } else {
        s.rangefinder = std::make_unique<rangefinder::Vl53l1xI2c>(**bus, clock);
      }
      break;
    }
    case RangefinderDriver::kAuto:
    case RangefinderDriver::kNone:
    case RangefinderDriver::kRelay:
      return;  // validation refuses these with a companion topology
  }
  s.detected_rangefinder = std::string(to_string(driver));
}

void add_imu(ServiceSources& s, const Config& c, const HardwareSourceOptions& o,
             std::map<std::string, hal::I2cBus*>& opened, const Clock& clock,
             const autodetect::DetectReport* report) {
  ImuSourceKind kind = c.imu.source;
  if (kind == ImuSourceKind::kAuto) {
    kind = report != nullptr && report->imu == ImuSourceKind::kBmi088I2c
               ? ImuSourceKind::kBmi088I2c
               : ImuSourceKind::kMavlinkRawImu;
  }
  if (kind != ImuSourceKind::kBmi088I2c) {
    s.fc_imu_message = kind;
    s.imu_source_name = std::string(to_string(kind));
    return;
  }
  std::string device = c.imu.device;
  imu::Bmi088Options bo;
  if (report != nullptr && report->imu == ImuSourceKind::kBmi088I2c &&
      (device == "auto" || device == report->imu_device)) {
    device = report->imu_device;
    bo.accel_addr = report->imu_accel_addr;
    bo.gyro_addr = report->imu_gyro_addr;
  }
  const auto fall_back = [&](const std::string& why) {
    s.problems.push_back(why + "; using the FC's RAW_IMU");
    s.fc_imu_message = ImuSourceKind::kMavlinkRawImu;
    s.imu_source_name = std::string(to_string(ImuSourceKind::kMavlinkRawImu));
  };
  if (device == "auto") return fall_back("imu bmi088_i2c: no BMI088 found on I2C");
  auto bus = open_bus(s, o, opened, device);
  if (!bus) return fall_back(fmt::format("imu bmi088_i2c on {}: {}", device, bus.error().message));
  auto bmi = std::make_unique<imu::Bmi088I2c>(**bus, clock, bo);
  if (auto p = bmi->probe(); !p) {
    return fall_back(fmt::format("imu bmi088_i2c on {}: {}", device, p.error().message));
  }
  s.imu = std::move(bmi);
  s.imu_source_name = "bmi088_i2c";
}

// Hybrid's second camera: the configured device, or with "auto" the first detected camera that
// is not the primary (same bus preferred). Missing is a problem, not a failure: hybrid is then
// simply not an available mode.
void add_secondary_camera(ServiceSources& s, const CameraConfig& c2, const std::string& primary,
                          const HardwareSourceOptions& o, const autodetect::DetectReport* r) {
  std::string device = c2.device;
  if (device == "auto") {
    if (r != nullptr) {
      for (int pass = 0; pass < 2 && device == "auto"; ++pass) {
        for (const auto& cam : r->cameras) {
          if (cam.device == primary || (pass == 0 && cam.bus != c2.bus)) continue;
          device = cam.device;
          break;
        }
      }
    }
    if (device == "auto" && c2.bus != CameraBus::kCsi) {
      s.problems.push_back(fmt::format(
          "secondary_camera.device: auto found no second camera besides {} (hybrid unavailable)",
          primary));
      return;
    }
  } else if (device == primary) {
    s.problems.push_back(fmt::format(
        "secondary_camera.device: {} is the primary camera too (hybrid unavailable)", device));
    return;
  } else if (device.rfind('/', 0) == 0 &&
             !std::filesystem::exists(o.detect.tree.host_path(device))) {
    s.problems.push_back(
        fmt::format("secondary_camera.device: {} not found (hybrid unavailable)", device));
    return;
  }
  const std::string host =
      device.rfind('/', 0) == 0 ? o.detect.tree.host_path(device).string() : device;
  s.secondary_camera = o.make_camera(c2, host);
  if (!s.secondary_camera) {
    s.problems.push_back(fmt::format("secondary_camera {}: no source for it", device));
  }
}

}  // namespace

Result<ServiceSources> make_hardware_sources(const Config& c, HardwareSourceOptions o) {
  const Clock& clock = o.clock != nullptr ? *o.clock : MonotonicClock::instance();
  if (!o.detect.open_i2c) o.detect.open_i2c = autodetect::default_i2c_opener();
  if (!o.detect.open_serial) o.detect.open_serial = autodetect::default_serial_opener();
  if (!o.make_camera) o.make_camera = default_camera;
  o.detect.mavlink_url = c.mavlink.url;
  o.detect.probe_uart = o.probe_uart;
  if (o.detect.clock == nullptr) o.detect.clock = &clock;

  ServiceSources s;
  auto report = autodetect::detect(o.detect);
  const autodetect::DetectReport* r = report ? &*report : nullptr;
  if (!report) s.problems.push_back("autodetect: " + report.error().message);
  std::string device = c.camera.device;
  if (r != nullptr) {
    s.detected_camera_count = static_cast<int>(r->cameras.size());
    if (!r->rangefinders.empty()) {
      s.detected_rangefinder = std::string(to_string(r->rangefinders.front().driver));
    }
    s.suggested_mode = r->suggested_mode;
    s.suggested_mode_reason = r->suggested_mode_reason;
    for (const auto& p : r->problems) s.problems.push_back("autodetect: " + p);
    if (device == "auto") {
      for (const auto& cam : r->cameras) {
        if (cam.bus == c.camera.bus) {
          device = cam.device;
          break;
        }
      }
      if (device == "auto" && !r->cameras.empty()) device = r->cameras.front().device;
    }
  }
  if (device == "auto" && c.camera.bus != CameraBus::kCsi) {
    return fail(ErrorCode::kNotFound, "camera.device: auto found no camera");
  }
  const std::string host =
      device.rfind('/', 0) == 0 ? o.detect.tree.host_path(device).string() : device;
  s.camera = o.make_camera(c.camera, host);
  if (!s.camera) return fail(ErrorCode::kUnavailable, "camera {}: no source for it", device);
  if (c.secondary_camera) add_secondary_camera(s, *c.secondary_camera, device, o, r);
  std::map<std::string, hal::I2cBus*> opened;
  add_rangefinder(s, c, o, opened, clock, r);
  add_imu(s, c, o, opened, clock, r);
  return s;
}

}  // namespace vn::app
