#pragma once
// Start-up hardware detection (DESIGN §2 autodetect, §8): host profile gate, cameras (V4L2
// QUERYCAP through the hal seam; CSI vs UVC from driver, bus and sysfs, never the node name),
// rangefinders (I2C probes with positive identification, then listen-only UART probes that
// skip the flight controller's port), IMU (BMI088 chip ids, else MAVLink) and a suggested mode.

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "hal/device_tree.hpp"
#include "hal/i2c_bus.hpp"
#include "hal/serial_port.hpp"
#include "hal/v4l2.hpp"

namespace vn::autodetect {

/// The host's role, from /etc/ados/profile.conf or ADOS_PROFILE.
struct ProfileInfo {
  std::string name;    ///< normalised profile name ("drone", "ground_station", ...), "" if none
  std::string source;  ///< "/etc/ados/profile.conf", "ADOS_PROFILE" or "none"
  bool ground_station{false};  ///< the service must not enable here
};

/// One usable video capture node.
struct CameraInfo {
  std::string device;              ///< "/dev/video0"
  CameraBus bus{CameraBus::kUvc};  ///< how it is attached
  std::string driver;              ///< V4L2 driver name
  std::string card;                ///< V4L2 card name
  std::string bus_info;            ///< V4L2 bus_info
  std::string why_bus;             ///< what decided uvc vs csi
};

/// A rangefinder that answered its identification.
struct RangefinderFound {
  RangefinderDriver driver{RangefinderDriver::kNone};  ///< tfluna, lidarlite, vl53l1x, relay
  std::string device;  ///< "/dev/i2c-1" or "/dev/ttyUSB0" or "mavlink"
  std::string detail;  ///< "VL53L1X model id 0xEACC at 0x29"
};

/// Everything detect() found.
struct DetectReport {
  ProfileInfo profile;                         ///< host role
  std::vector<CameraInfo> cameras;             ///< usable capture nodes, in device order
  std::vector<std::string> skipped_video;      ///< "/dev/video1: metadata only" etc.
  std::vector<RangefinderFound> rangefinders;  ///< companion-side and FC relay
  RangefinderTopology rangefinder_topology{RangefinderTopology::kNone};  ///< companion/fc/both/none
  ImuSourceKind imu{ImuSourceKind::kAuto};    ///< bmi088_i2c, mavlink_raw_imu, or auto = none found
  std::string imu_detail;                     ///< what identified it
  std::string imu_device;                     ///< bmi088_i2c: its bus ("/dev/i2c-1"), else ""
  uint8_t imu_accel_addr{0};                  ///< bmi088_i2c: accelerometer address found
  uint8_t imu_gyro_addr{0};                   ///< bmi088_i2c: gyroscope address found
  std::optional<std::string> fc_serial_port;  ///< the port excluded from probing
  std::vector<std::string> uart_probed;       ///< ports listened on
  std::vector<std::string> problems;          ///< non-fatal errors met while probing
  Mode suggested_mode{Mode::kOff};            ///< what to run
  std::string suggested_mode_reason;          ///< why, for people
};

/// Opens an I2C bus given its host path.
using I2cOpener = std::function<Result<std::shared_ptr<hal::I2cBus>>(const std::string& host_path)>;
/// Opens a serial port given its host path and baud.
using SerialPortOpener =
    std::function<Result<std::unique_ptr<hal::SerialPort>>(const std::string& host_path, int baud)>;

/// The real i2c-dev opener (hal::LinuxI2cBus::open).
I2cOpener default_i2c_opener();
/// The real termios opener (exclusive access, raw).
SerialPortOpener default_serial_opener();

/// Inputs of detect(). Defaults probe the real system.
struct DetectOptions {
  hal::DeviceTree tree{"/"};  ///< where /dev, /sys, /etc are
  std::function<std::optional<std::string>(const char*)>
      getenv;                              ///< environment (default ::getenv)
  std::shared_ptr<hal::V4l2Device> video;  ///< the V4L2 seam for QUERYCAP (default real syscalls)
  I2cOpener open_i2c;                      ///< default hal::LinuxI2cBus::open
  SerialPortOpener open_serial;            ///< default hal::TermiosSerialPort::open (exclusive)
  const Clock* clock{nullptr};             ///< for UART listening (default MonotonicClock)
  std::string mavlink_url;                 ///< the FC link; a serial: URL's port is never probed
  bool probe_i2c{true};                    ///< probe /dev/i2c-* buses
  bool probe_uart{true};                   ///< listen on serial ports for a TF-Luna
  int tfluna_baud{115200};                 ///< TF-Luna default rate
  int uart_listen_ms{300};  ///< listen this long per port (TF-Luna streams at 100 Hz)
  std::optional<bool>
      fc_distance_sensor;      ///< the FC sends a downward DISTANCE_SENSOR (unknown if nullopt)
  std::optional<bool> fc_imu;  ///< the FC streams RAW_IMU / SCALED_IMU2 (unknown if nullopt)
};

/// The serial device of a "serial:/dev/X:BAUD" MAVLink URL, nullopt for network URLs.
std::optional<std::string> fc_port_from_mavlink_url(const std::string& url);

/// Reads the profile: /etc/ados/profile.conf first (a "profile=NAME" line or a bare name),
/// then ADOS_PROFILE. Ground-station names: ground_station, ground-station, groundstation, gcs.
ProfileInfo detect_profile(const hal::DeviceTree& tree,
                           const std::function<std::optional<std::string>(const char*)>& getenv);
/// kUnavailable with the reason when the service must not enable on this host.
Status profile_allows_service(const ProfileInfo& profile);

/// Runs every probe and suggests a mode. Errors only for unusable options; hardware problems
/// are listed in the report's `problems`.
Result<DetectReport> detect(const DetectOptions& options);

/// A human-readable multi-line summary (what `vision-nav detect` prints).
std::string to_text(const DetectReport& report);
/// The report as JSON (camelCase keys, as in the health snapshot).
nlohmann::json to_json(const DetectReport& report);

}  // namespace vn::autodetect
