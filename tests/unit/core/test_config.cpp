#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>

#include "core/config.hpp"
#include "core/fs.hpp"

namespace vn {
namespace {

// Parses `yaml`, expects failure, and returns the message.
std::string error_of(const std::string& yaml) {
  auto r = parse_config(yaml);
  EXPECT_FALSE(r.has_value()) << "expected an error for:\n" << yaml;
  return r ? std::string() : r.error().message;
}

bool mentions(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

TEST(Config, DefaultsAreValid) {
  EXPECT_TRUE(validate(Config{}).empty());
  auto r = parse_config("mode: optical_flow\n");
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->mode, Mode::kOpticalFlow);
  EXPECT_EQ(r->flow_quality_min, 50);
  EXPECT_EQ(r->mavlink.flow_component_id, 198);
  EXPECT_EQ(r->mavlink.vio_component_id, 197);
  EXPECT_EQ(r->firmware, Firmware::kArduPilot);
}

TEST(Config, FullFileParses) {
  const char* yaml = R"(
mode: hybrid_of_plus_vio
camera: {device: /dev/video0, bus: uvc, orientation: forward, width: 1280, height: 720, fps: 60,
         mount_rotation: {roll_deg: 0, pitch_deg: -10, yaw_deg: 90}}
secondary_camera: {device: /dev/video2, orientation: downward}
rangefinder: {topology: fc, driver: relay, noise_limit_m: 0.2}
firmware: {type: px4}
mavlink: {url: "udp://127.0.0.1:14550", flow_component_id: 158, vio_component_id: 197}
imu: {source: bmi088_i2c, device: /dev/i2c-1}
http: {bind: 0.0.0.0, port: 9000}
output_rate_hz: 50
flow_quality_min: 80
data_dir: /home/pi/vn
)";
  auto r = parse_config(yaml);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->mode, Mode::kHybridOfPlusVio);
  EXPECT_EQ(r->camera.width, 1280);
  EXPECT_DOUBLE_EQ(r->camera.fps, 60.0);
  EXPECT_DOUBLE_EQ(r->camera.mount_rpy_deg[1], -10.0);
  EXPECT_DOUBLE_EQ(r->camera.mount_rpy_deg[2], 90.0);
  ASSERT_TRUE(r->secondary_camera);
  EXPECT_EQ(r->secondary_camera->device, "/dev/video2");
  EXPECT_EQ(r->rangefinder.topology, RangefinderTopology::kFc);
  EXPECT_DOUBLE_EQ(r->rangefinder.noise_limit_m, 0.2);
  EXPECT_EQ(r->firmware, Firmware::kPx4);
  EXPECT_EQ(r->mavlink.flow_component_id, 158);
  EXPECT_EQ(r->imu.source, ImuSourceKind::kBmi088I2c);
  EXPECT_EQ(r->http.port, 9000);
  EXPECT_EQ(r->flow_quality_min, 80);
  EXPECT_EQ(r->data_dir, "/home/pi/vn");
}

TEST(Config, EffectiveYamlRoundTrips) {
  Config c;
  c.mode = Mode::kOpticalFlowDegraded;
  c.camera.fps = 45.5;
  c.camera.mount_rpy_deg = {180.0, 0.0, -90.0};
  c.rangefinder.topology = RangefinderTopology::kNone;
  c.rangefinder.noise_limit_m = 0.0;
  c.firmware = Firmware::kInav;
  c.mavlink.url = "serial:/dev/ttyS1:115200";
  const std::string text = to_yaml(c);
  auto back = parse_config(text);
  ASSERT_TRUE(back) << back.error().message << "\n" << text;
  EXPECT_EQ(to_yaml(*back), text);
  EXPECT_EQ(back->mode, Mode::kOpticalFlowDegraded);
  EXPECT_DOUBLE_EQ(back->camera.fps, 45.5);
  EXPECT_EQ(back->firmware, Firmware::kInav);
  EXPECT_DOUBLE_EQ(back->rangefinder.noise_limit_m, 0.0);
}

TEST(Config, InavWithVioIsRejected) {
  for (const char* mode : {"vio", "vio_openvins", "vio_vins_fusion"}) {
    const auto msg = error_of(fmt::format(
        "mode: {}\nfirmware: {{type: inav}}\ncamera: {{orientation: forward}}\n", mode));
    EXPECT_TRUE(mentions(msg, "mode: '")) << msg;
    EXPECT_TRUE(mentions(msg, "inav")) << msg;
    EXPECT_TRUE(mentions(msg, "allowed with inav: off, optical_flow, optical_flow_degraded"))
        << msg;
  }
  EXPECT_TRUE(parse_config("mode: optical_flow\nfirmware: {type: inav}\n"));
}

TEST(Config, OpticalFlowWithForwardCameraIsRejected) {
  auto msg = error_of("mode: optical_flow\ncamera: {orientation: forward}\n");
  EXPECT_TRUE(mentions(msg, "camera.orientation: mode 'optical_flow' needs a downward camera"))
      << msg;
  msg = error_of("mode: optical_flow_degraded\ncamera: {orientation: side}\n");
  EXPECT_TRUE(mentions(msg, "camera.orientation")) << msg;
  EXPECT_TRUE(parse_config("mode: optical_flow\ncamera: {orientation: downward}\n"));
  EXPECT_TRUE(parse_config("mode: vio\ncamera: {orientation: forward}\n"));
}

TEST(Config, HybridNeedsTwoDistinctOppositeCameras) {
  auto msg =
      error_of("mode: hybrid_of_plus_vio\ncamera: {device: /dev/video0, orientation: forward}\n");
  EXPECT_TRUE(mentions(msg, "secondary_camera: mode 'hybrid_of_plus_vio' needs a second camera"))
      << msg;

  msg = error_of(
      "mode: hybrid_of_plus_vio\ncamera: {device: /dev/video0, orientation: forward}\n"
      "secondary_camera: {device: /dev/video0, orientation: downward}\n");
  EXPECT_TRUE(mentions(msg, "secondary_camera.device: must be a different camera")) << msg;

  msg = error_of(
      "mode: hybrid_of_plus_vio\ncamera: {device: /dev/video0, orientation: forward}\n"
      "secondary_camera: {device: /dev/video2, orientation: forward}\n");
  EXPECT_TRUE(
      mentions(msg, "secondary_camera.orientation: hybrid needs one forward and one downward"))
      << msg;

  msg = error_of(
      "mode: hybrid_of_plus_vio\ncamera: {device: /dev/video0, orientation: auto}\n"
      "secondary_camera: {device: /dev/video2, orientation: downward}\n");
  EXPECT_TRUE(mentions(msg, "secondary_camera.orientation")) << msg;

  EXPECT_TRUE(parse_config(
      "mode: hybrid_of_plus_vio\ncamera: {device: /dev/video0, orientation: downward}\n"
      "secondary_camera: {device: /dev/video2, orientation: forward}\n"));
}

TEST(Config, BadDevicePathsAreRejected) {
  struct Case {
    const char* yaml;
    const char* field;
  };
  const Case cases[] = {
      {"camera: {device: video0}\n", "camera.device"},
      {"camera: {device: /tmp/video0}\n", "camera.device"},
      {"camera: {device: /dev/../etc/shadow}\n", "camera.device"},
      {"camera: {device: \"/dev/video 0\"}\n", "camera.device"},
      {"camera: {device: \"\"}\n", "camera.device"},
      {"rangefinder: {device: ttyUSB0}\n", "rangefinder.device"},
      {"imu: {device: /sys/bus/i2c}\n", "imu.device"},
      {"mavlink: {url: \"serial:ttyAMA0:921600\"}\n", "mavlink.url"},
      {"mavlink: {url: \"serial:/dev/ttyAMA0:12345\"}\n", "mavlink.url"},
      {"mavlink: {url: \"udp://127.0.0.1:0\"}\n", "mavlink.url"},
      {"mavlink: {url: \"udp://127.0.0.1\"}\n", "mavlink.url"},
      {"mavlink: {url: \"http://127.0.0.1:80\"}\n", "mavlink.url"},
      {"mavlink: {url: \"unix:relative.sock\"}\n", "mavlink.url"},
      {"mavlink: {url: \"serial:/tmp/ttyFAKE:115200\"}\n", "mavlink.url"},  // not under /dev
      {"data_dir: relative/dir\n", "data_dir"},
  };
  for (const auto& c : cases) {
    const auto msg = error_of(c.yaml);
    EXPECT_TRUE(mentions(msg, std::string(c.field) + ":")) << c.yaml << " -> " << msg;
  }
  for (const char* good :
       {"mavlink: {url: \"tcp://127.0.0.1:5760\"}\n", "mavlink: {url: \"udpin://0.0.0.0:14550\"}\n",
        "mavlink: {url: \"unix:/run/ados/mavlink.sock\"}\n",
        "rangefinder: {device: /dev/ttyUSB0, driver: tfluna}\n"}) {
    auto r = parse_config(good);
    EXPECT_TRUE(r) << good << " -> " << (r ? "" : r.error().message);
  }
}

TEST(Config, OutOfRangeNumbersAreRejectedNotClamped) {
  struct Case {
    const char* yaml;
    const char* expect;
  };
  const Case cases[] = {
      {"camera: {fps: 500}\n", "camera.fps: must be in [1, 240], got 500"},
      {"camera: {fps: 0}\n", "camera.fps: must be in [1, 240], got 0"},
      {"camera: {width: 32}\n", "camera.width: must be in [64, 4096], got 32"},
      {"camera: {height: 10000}\n", "camera.height: must be in [48, 4096], got 10000"},
      {"camera: {mount_rotation: {yaw_deg: 270}}\n",
       "camera.mount_rotation.yaw_deg: must be in [-180, 180], got 270"},
      {"flow_quality_min: 256\n", "flow_quality_min: must be in [0, 255], got 256"},
      {"flow_quality_min: -1\n", "flow_quality_min: must be in [0, 255], got -1"},
      {"output_rate_hz: 0.5\n", "output_rate_hz: must be in [1, 200], got 0.5"},
      {"output_rate_hz: .nan\n", "output_rate_hz: must be in [1, 200], got nan"},
      {"mavlink: {system_id: 0}\n", "mavlink.system_id: must be in [1, 255], got 0"},
      {"mavlink: {flow_component_id: 300}\n",
       "mavlink.flow_component_id: must be in [1, 255], got 300"},
      {"http: {port: 70000}\n", "http.port: must be in [1, 65535], got 70000"},
      {"rangefinder: {baud: 1234}\n", "rangefinder.baud: must be a standard rate"},
      {"rangefinder: {noise_limit_m: -0.1}\n",
       "rangefinder.noise_limit_m: must be in [0, 1] m (0 = no noise check), got -0.1"},
      {"rangefinder: {noise_limit_m: .nan}\n",
       "rangefinder.noise_limit_m: must be in [0, 1] m (0 = no noise check), got nan"},
  };
  for (const auto& c : cases) {
    const auto msg = error_of(c.yaml);
    EXPECT_TRUE(mentions(msg, c.expect)) << c.yaml << " -> " << msg;
  }
}

TEST(Config, CrossFieldRules) {
  auto msg = error_of("mavlink: {flow_component_id: 197, vio_component_id: 197}\n");
  EXPECT_TRUE(mentions(msg, "mavlink.vio_component_id: must differ")) << msg;
  msg = error_of("mode: optical_flow\nrangefinder: {topology: none}\n");
  EXPECT_TRUE(mentions(msg, "rangefinder.topology")) << msg;
  EXPECT_TRUE(parse_config("mode: optical_flow_degraded\nrangefinder: {topology: none}\n"));
  msg = error_of("rangefinder: {topology: companion, driver: relay}\n");
  EXPECT_TRUE(mentions(msg, "rangefinder.driver")) << msg;
}

TEST(Config, EnumErrorsListAllowedValues) {
  auto msg = error_of("mode: flow\n");
  EXPECT_TRUE(
      mentions(msg,
               "mode: must be one of off, optical_flow, optical_flow_degraded, vio_openvins, "
               "vio_vins_fusion, vio, hybrid_of_plus_vio, got 'flow'"))
      << msg;
  msg = error_of("firmware: {type: betaflight}\n");
  EXPECT_TRUE(mentions(msg, "firmware.type: must be one of ardupilot, px4, inav, got 'betaflight'"))
      << msg;
  msg = error_of("camera: {orientation: up}\n");
  EXPECT_TRUE(mentions(msg, "camera.orientation: must be one of auto, downward, forward, side"))
      << msg;
}

TEST(Config, UnknownFieldsAndWrongTypesAreNamed) {
  auto msg = error_of("camera: {fpss: 30}\n");
  EXPECT_TRUE(mentions(msg, "camera.fpss: unknown field")) << msg;
  msg = error_of("colour: blue\n");
  EXPECT_TRUE(mentions(msg, "colour: unknown field")) << msg;
  msg = error_of("camera: {fps: fast}\n");
  EXPECT_TRUE(mentions(msg, "camera.fps: must be a number, got 'fast'")) << msg;
  msg = error_of("camera: {width: 64.5}\n");
  EXPECT_TRUE(mentions(msg, "camera.width: must be an integer, got '64.5'")) << msg;
  msg = error_of("camera: [1, 2]\n");
  EXPECT_TRUE(mentions(msg, "camera: must be a mapping")) << msg;
  msg = error_of("mode: [optical_flow\n");
  EXPECT_TRUE(mentions(msg, "not valid YAML")) << msg;
  EXPECT_TRUE(mentions(error_of(""), "empty"));
}

TEST(Config, ReportsEveryProblemAtOnce) {
  const auto msg = error_of("camera: {fps: 500, width: 1}\nflow_quality_min: 999\n");
  EXPECT_TRUE(mentions(msg, "config has 3 problems")) << msg;
}

class ConfigFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("vn_config_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

TEST_F(ConfigFileTest, StoreKeepsLastGoodConfigOnBadReload) {
  const auto path = dir_ / "vision-nav.yaml";
  ASSERT_TRUE(write_file_atomic(path, "mode: optical_flow\nflow_quality_min: 70\n"));
  ConfigStore store;
  ASSERT_TRUE(store.reload(path));
  EXPECT_EQ(store.current()->flow_quality_min, 70);
  const auto snapshot = store.current();

  ASSERT_TRUE(write_file_atomic(path, "mode: optical_flow\nflow_quality_min: 900\n"));
  auto bad = store.reload(path);
  ASSERT_FALSE(bad);
  EXPECT_TRUE(mentions(bad.error().message, "keeping the previous one")) << bad.error().message;
  EXPECT_TRUE(mentions(bad.error().message, "flow_quality_min")) << bad.error().message;
  EXPECT_EQ(store.current()->flow_quality_min, 70);
  EXPECT_EQ(store.current(), snapshot);

  std::filesystem::remove(path);
  EXPECT_FALSE(store.reload(path));
  EXPECT_EQ(store.current()->flow_quality_min, 70);

  Config invalid;
  invalid.camera.fps = -3;
  EXPECT_FALSE(store.replace(invalid));
  EXPECT_EQ(store.current()->flow_quality_min, 70);

  Config good;
  good.flow_quality_min = 10;
  EXPECT_TRUE(store.replace(good));
  EXPECT_EQ(store.current()->flow_quality_min, 10);
  EXPECT_EQ(snapshot->flow_quality_min, 70);  // old snapshots stay valid for their holders
}

TEST_F(ConfigFileTest, LoadNamesTheFile) {
  auto r = load_config_file(dir_ / "missing.yaml");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_TRUE(mentions(r.error().message, "missing.yaml"));
  const auto path = dir_ / "bad.yaml";
  ASSERT_TRUE(write_file_atomic(path, "camera: {fps: 0}\n"));
  r = load_config_file(path);
  ASSERT_FALSE(r);
  EXPECT_TRUE(mentions(r.error().message, "bad.yaml: config has 1 problem")) << r.error().message;
}

TEST_F(ConfigFileTest, AtomicWriteReplacesWholeFileAndLeavesNoTemp) {
  const auto path = dir_ / "calib.yaml";
  ASSERT_TRUE(write_file_atomic(path, "old contents"));
  ASSERT_TRUE(write_file_atomic(path, "new"));
  auto text = read_file(path);
  ASSERT_TRUE(text);
  EXPECT_EQ(*text, "new");
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir_)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1);
  // A write into a missing directory fails and reports the path; nothing is created.
  auto bad = write_file_atomic(dir_ / "nope" / "x.yaml", "x");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kIo);
  EXPECT_FALSE(std::filesystem::exists(dir_ / "nope"));
}

TEST(ConfigRates, UnsetRatesAreTheFirmwaresDefaults) {
  Config c;  // ArduPilot
  EXPECT_FALSE(c.mavlink.rates.flow_hz);
  auto r = resolved_rates(c);
  ASSERT_TRUE(r.flow_hz);
  EXPECT_DOUBLE_EQ(*r.flow_hz, 20.0);  // EKF3 drops samples closer than 50 ms
  EXPECT_FALSE(r.distance_hz);         // every new reading
  EXPECT_FALSE(r.vio_hz);              // every estimator output
  c.firmware = Firmware::kPx4;
  r = resolved_rates(c);
  EXPECT_FALSE(r.flow_hz);  // PX4: every window, up to the camera rate
  c.mavlink.rates.vio_hz = 40.0;
  r = resolved_rates(c);
  ASSERT_TRUE(r.vio_hz);
  EXPECT_DOUBLE_EQ(*r.vio_hz, 40.0);
}

TEST(ConfigRates, ParseAutoAndNumbers) {
  auto r = parse_config("mavlink: {rates: {flow_hz: 10, distance_hz: auto, vio_hz: 25.5}}\n");
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_TRUE(r->mavlink.rates.flow_hz);
  EXPECT_DOUBLE_EQ(*r->mavlink.rates.flow_hz, 10.0);
  EXPECT_FALSE(r->mavlink.rates.distance_hz);
  ASSERT_TRUE(r->mavlink.rates.vio_hz);
  EXPECT_DOUBLE_EQ(*r->mavlink.rates.vio_hz, 25.5);
  auto msg = error_of("mavlink: {rates: {flow_hz: fast}}\n");
  EXPECT_TRUE(mentions(msg, "mavlink.rates.flow_hz: must be a number, got 'fast' or 'auto'"))
      << msg;
  msg = error_of("mavlink: {rates: {flow: 10}}\n");
  EXPECT_TRUE(mentions(
      msg, "mavlink.rates.flow: unknown field; allowed here: flow_hz, distance_hz, vio_hz"))
      << msg;
}

TEST(ConfigRates, OutOfRangeIsRejectedPerFirmwareNeverClamped) {
  auto msg = error_of("mavlink: {rates: {flow_hz: 30}}\n");  // ArduPilot
  EXPECT_TRUE(mentions(msg,
                       "mavlink.rates.flow_hz: must be in [4, 20] for firmware.type ardupilot "
                       "(EKF3 drops flow samples closer than 50 ms), got 30"))
      << msg;
  EXPECT_TRUE(parse_config("firmware: {type: px4}\nmavlink: {rates: {flow_hz: 30}}\n"));
  msg = error_of("firmware: {type: px4}\nmavlink: {rates: {vio_hz: 5}}\n");
  EXPECT_TRUE(mentions(msg, "mavlink.rates.vio_hz: must be in [10, 200] for firmware.type px4"))
      << msg;
  msg = error_of("mavlink: {rates: {vio_hz: 2}}\n");
  EXPECT_TRUE(
      mentions(msg, "mavlink.rates.vio_hz: must be in [4, 200] for firmware.type ardupilot"))
      << msg;
  msg = error_of("mavlink: {rates: {distance_hz: 1}}\n");
  EXPECT_TRUE(mentions(msg, "mavlink.rates.distance_hz: must be in [4, 100]")) << msg;
  msg = error_of("firmware: {type: inav}\nmavlink: {rates: {flow_hz: 5}}\n");
  EXPECT_TRUE(mentions(msg, "mavlink.rates.flow_hz: must be in [10, 200] for firmware.type inav"))
      << msg;
  // Streams a firmware does not have: set means a misunderstanding, so say so.
  msg = error_of("firmware: {type: px4}\nmavlink: {rates: {distance_hz: 10}}\n");
  EXPECT_TRUE(mentions(msg,
                       "mavlink.rates.distance_hz: firmware.type px4 has no such stream (PX4 takes "
                       "the distance inside OPTICAL_FLOW_RAD)"))
      << msg;
  msg = error_of("firmware: {type: inav}\nmavlink: {rates: {vio_hz: 10}}\n");
  EXPECT_TRUE(mentions(msg, "mavlink.rates.vio_hz: firmware.type inav has no such stream")) << msg;
  Config nan_rate;
  nan_rate.mavlink.rates.flow_hz = std::numeric_limits<double>::quiet_NaN();
  ASSERT_EQ(validate(nan_rate).size(), 1u);
  EXPECT_EQ(validate(nan_rate)[0].field, "mavlink.rates.flow_hz");
}

TEST(ConfigRates, RoundTripKeepsAutoAndNumbers) {
  Config c;
  c.firmware = Firmware::kPx4;
  c.mavlink.rates.vio_hz = 45.0;
  const std::string text = to_yaml(c);
  EXPECT_TRUE(mentions(text, "flow_hz: auto")) << text;
  EXPECT_TRUE(mentions(text, "vio_hz: 45")) << text;
  auto back = parse_config(text);
  ASSERT_TRUE(back) << back.error().message << "\n" << text;
  EXPECT_FALSE(back->mavlink.rates.flow_hz);
  EXPECT_FALSE(back->mavlink.rates.distance_hz);
  ASSERT_TRUE(back->mavlink.rates.vio_hz);
  EXPECT_DOUBLE_EQ(*back->mavlink.rates.vio_hz, 45.0);
  EXPECT_EQ(to_yaml(*back), text);
}

TEST(ConfigFirmware, ParseFirmwareListsTheNames) {
  EXPECT_EQ(*parse_firmware("ardupilot"), Firmware::kArduPilot);
  EXPECT_EQ(*parse_firmware("px4"), Firmware::kPx4);
  EXPECT_EQ(*parse_firmware("inav"), Firmware::kInav);
  auto bad = parse_firmware("betaflight");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message,
            "firmware.type: must be one of ardupilot, px4, inav, got 'betaflight'");
  EXPECT_EQ(to_string(Firmware::kArduPilot), "ardupilot");
}

}  // namespace
}  // namespace vn
