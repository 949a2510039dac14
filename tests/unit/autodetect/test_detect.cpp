// Autodetect against fake device trees: a temp dir with /dev, /sys, /etc; V4L2 nodes are
// hal::FakeCamera models behind the one V4L2 seam (the same fake capture's tests stream from); I2C
// buses are fake buses with chip models; serial ports are real ptys linked into the fake /dev.
#include <fmt/ranges.h>
#include <gtest/gtest.h>
#include <poll.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>

#include "autodetect/detect.hpp"
#include "hal/fake_i2c_bus.hpp"
#include "hal/fake_v4l2.hpp"
#include "rangefinder/tfluna_uart.hpp"
#include "unit/imu/bmi088_model.hpp"
#include "unit/rangefinder/chip_models.hpp"
#include "unit/rangefinder/pty_helper.hpp"

namespace vn::autodetect {
namespace {

namespace fs = std::filesystem;

class DetectTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            (std::string("vn_detect_") +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_ / "dev");
    fs::create_directories(root_ / "etc/ados");
    video_ = std::make_shared<hal::FakeV4l2Device>();
  }
  void TearDown() override { fs::remove_all(root_); }

  void touch(const std::string& rel, const std::string& content = "") {
    fs::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << content;
  }
  // A video node with its QUERYCAP answer and its sysfs device link.
  void add_video(const std::string& name, hal::VideoCaps caps, const std::string& sys_device_rel,
                 bool media = false) {
    touch("dev/" + name);
    video_->add_node((root_ / "dev" / name).string(), caps);
    fs::create_directories(root_ / sys_device_rel);
    if (media) fs::create_directories(root_ / sys_device_rel / "media0");
    fs::create_directories(root_ / "sys/class/video4linux" / name);
    fs::create_symlink(root_ / sys_device_rel, root_ / "sys/class/video4linux" / name / "device");
  }
  void add_i2c(const std::string& name, std::shared_ptr<hal::FakeI2cBus> bus) {
    touch("dev/" + name);
    buses_[(root_ / "dev" / name).string()] = std::move(bus);
  }
  // /dev/<name> → the pty's slave (through a /dev/pts link to the real one).
  void add_pty(const std::string& name, const testing::Pty& pty) {
    if (!fs::exists(root_ / "dev/pts", ec_))
      fs::create_directory_symlink("/dev/pts", root_ / "dev/pts");
    fs::create_symlink(pty.slave_path, root_ / "dev" / name);
  }
  DetectOptions options() {
    DetectOptions o;
    o.tree = hal::DeviceTree(root_);
    o.getenv = [this](const char* n) -> std::optional<std::string> {
      auto it = env_.find(n);
      if (it == env_.end()) return std::nullopt;
      return it->second;
    };
    o.video = video_;
    o.open_i2c = [this](const std::string& p) -> Result<std::shared_ptr<hal::I2cBus>> {
      auto it = buses_.find(p);
      if (it == buses_.end()) return fail(ErrorCode::kIo, "no such bus {}", p);
      return std::shared_ptr<hal::I2cBus>(it->second);
    };
    o.open_serial = [this](const std::string& p,
                           int baud) -> Result<std::unique_ptr<hal::SerialPort>> {
      opened_.push_back(p);
      auto port = hal::TermiosSerialPort::open(p, {.baud = baud, .exclusive = true});
      if (!port) return tl::unexpected(port.error());
      return std::unique_ptr<hal::SerialPort>(std::move(*port));
    };
    o.uart_listen_ms = 100;
    o.mavlink_url = "udp://127.0.0.1:14550";
    return o;
  }
  static hal::VideoCaps uvc(const std::string& card) {
    return {"uvcvideo", card, "usb-0000:01:00.0-1.2", hal::kCapVideoCapture | hal::kCapStreaming};
  }

  fs::path root_;
  std::error_code ec_;
  std::shared_ptr<hal::FakeV4l2Device> video_;
  std::map<std::string, std::shared_ptr<hal::FakeI2cBus>> buses_;
  std::map<std::string, std::string> env_;
  std::vector<std::string> opened_;
};

TEST_F(DetectTest, ProfileFileThenEnvironment) {
  hal::DeviceTree tree(root_);
  auto env = [&](const char* n) -> std::optional<std::string> {
    return std::string(n) == "ADOS_PROFILE" ? std::optional<std::string>("Ground-Station")
                                            : std::nullopt;
  };
  auto p = detect_profile(tree, env);
  EXPECT_EQ(p.name, "ground_station");
  EXPECT_EQ(p.source, "ADOS_PROFILE");
  EXPECT_TRUE(p.ground_station);
  EXPECT_FALSE(profile_allows_service(p));
  touch("etc/ados/profile.conf", "# ADOS host role\nprofile = \"drone\"\n");
  p = detect_profile(tree, env);  // the file wins over the environment
  EXPECT_EQ(p.name, "drone");
  EXPECT_EQ(p.source, "/etc/ados/profile.conf");
  EXPECT_FALSE(p.ground_station);
  EXPECT_TRUE(profile_allows_service(p));
  touch("etc/ados/profile.conf", "gcs\n");
  EXPECT_TRUE(detect_profile(tree, nullptr).ground_station);
}

TEST_F(DetectTest, GroundStationRefusesAndSuggestsOff) {
  touch("etc/ados/profile.conf", "profile=ground_station\n");
  add_video("video0", uvc("HD Webcam"), "sys/devices/pci0000:00/usb1/1-1/1-1:1.0");
  auto o = options();
  o.probe_uart = false;
  auto r = detect(o);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->profile.ground_station);
  EXPECT_EQ(r->suggested_mode, Mode::kOff);
  EXPECT_NE(r->suggested_mode_reason.find("ground station"), std::string::npos);
  EXPECT_NE(to_text(*r).find("refuses"), std::string::npos);
}

TEST_F(DetectTest, CamerasClassifiedByDriverAndSysfsNotName) {
  // UVC pair: capture node + metadata node.
  add_video("video0", uvc("HD Webcam C270"), "sys/devices/pci0000:00/usb1/1-1/1-1:1.0");
  add_video("video1", {"uvcvideo", "HD Webcam C270", "usb-0000:01:00.0-1.2", hal::kCapMetaCapture},
            "sys/devices/pci0000:00/usb1/1-1/1-1:1.0");
  // Pi camera on unicam (platform bus, media controller).
  add_video("video2", {"unicam", "unicam", "platform:fe801000.csi", hal::kCapVideoCapture},
            "sys/devices/platform/soc/fe801000.csi", true);
  // A codec (memory-to-memory) that also says "capture".
  add_video("video10",
            {"bcm2835-codec", "bcm2835-codec-decode", "platform:bcm2835-codec",
             hal::kCapVideoCaptureMplane | 0x00004000u},
            "sys/devices/platform/soc/codec");
  // An unknown CSI receiver: only the platform bus + media controller say CSI.
  add_video("video3", {"acme-csi2", "acme", "platform:1000.csi", hal::kCapVideoCaptureMplane},
            "sys/devices/platform/1000.csi", true);
  // A USB camera with another driver, known as USB only through sysfs.
  add_video("video4", {"gspca_ov534", "USB Camera-B4.09.24.1", "", hal::kCapVideoCapture},
            "sys/devices/pci0000:00/usb2/2-1/2-1:1.0");
  // QUERYCAP fails (a dead node).
  touch("dev/video5");
  auto o = options();
  o.probe_uart = false;
  auto r = detect(o);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->cameras.size(), 4u);
  EXPECT_EQ(r->cameras[0].device, "/dev/video0");
  EXPECT_EQ(r->cameras[0].bus, CameraBus::kUvc);
  EXPECT_EQ(r->cameras[1].device, "/dev/video2");
  EXPECT_EQ(r->cameras[1].bus, CameraBus::kCsi);
  EXPECT_EQ(r->cameras[2].device, "/dev/video3");
  EXPECT_EQ(r->cameras[2].bus, CameraBus::kCsi);
  EXPECT_NE(r->cameras[2].why_bus.find("media controller"), std::string::npos);
  EXPECT_EQ(r->cameras[3].device, "/dev/video4");
  EXPECT_EQ(r->cameras[3].bus, CameraBus::kUvc);
  EXPECT_EQ(r->skipped_video.size(), 3u);  // metadata, codec, dead node
  auto j = to_json(*r);
  EXPECT_EQ(j["detectedCameraCount"], 4);
  EXPECT_EQ(j["recommendedCameraId"], "/dev/video0");
  EXPECT_EQ(j["cameras"][1]["bus"], "csi");
}

TEST_F(DetectTest, FullDroneI2cAndUartWithFcPortUntouched) {
  touch("etc/ados/profile.conf", "profile=drone\n");
  add_video("video0", uvc("Downward cam"), "sys/devices/pci0000:00/usb1/1-1/1-1:1.0");
  // i2c-1: VL53L1X + BMI088 + an impostor nothing should claim; i2c-2: LIDAR-Lite.
  auto bus1 = std::make_shared<hal::FakeI2cBus>("i2c-1");
  bus1->attach(0x29, std::make_shared<vn::testing::Vl53l1xModel>());
  bus1->attach(0x19, std::make_shared<vn::testing::Bmi088AccelModel>());
  bus1->attach(0x69, std::make_shared<vn::testing::Bmi088GyroModel>());
  bus1->attach(0x50, std::make_shared<hal::RegisterDevice>(1));  // an EEPROM
  add_i2c("i2c-1", bus1);
  auto bus2 = std::make_shared<hal::FakeI2cBus>("i2c-2");
  bus2->attach(0x62, std::make_shared<vn::testing::LidarLiteModel>(250, 2));
  add_i2c("i2c-2", bus2);
  // UART: a TF-Luna on ttyUSB0, the FC on ttyAMA0 (also reachable as serial0), a dead ttyS0.
  vn::testing::Pty tfluna;
  vn::testing::Pty fc;
  add_pty("ttyUSB0", tfluna);
  add_pty("ttyAMA0", fc);
  fs::create_symlink("ttyAMA0", root_ / "dev/serial0");
  fs::create_directories(root_ / "dev/serial/by-id");  // udev's directory, not a port
  touch("dev/ttyS0");  // a plain file: tcgetattr fails → a problem, not a crash
  touch("dev/ttyS1");  // a phantom 8250 port (type 0): not even opened
  touch("sys/class/tty/ttyS1/type", "0\n");
  for (int i = 0; i < 20; ++i)
    ASSERT_TRUE(tfluna.send(rangefinder::encode_tfluna_frame(180, 900, 2248)));
  // The FC streams bytes that happen to look like TF-Luna frames: it must still not be opened.
  for (int i = 0; i < 20; ++i)
    ASSERT_TRUE(fc.send(rangefinder::encode_tfluna_frame(999, 900, 2248)));
  auto o = options();
  o.mavlink_url = "serial:/dev/serial0:921600";
  o.fc_imu = true;
  auto r = detect(o);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->fc_serial_port.value_or(""), "/dev/serial0");
  const std::string fc_host = (root_ / "dev/pts" / fs::path(fc.slave_path).filename()).string();
  ASSERT_FALSE(opened_.empty());
  for (const auto& p : opened_) EXPECT_NE(p, fc_host) << "the FC's port was opened";
  EXPECT_EQ(std::count(r->uart_probed.begin(), r->uart_probed.end(), "/dev/ttyS1"), 0);
  EXPECT_EQ(std::count(r->uart_probed.begin(), r->uart_probed.end(), "/dev/ttyS0"), 1);
  for (const auto& p : r->uart_probed) {
    EXPECT_NE(p, "/dev/serial0");
    EXPECT_NE(p, "/dev/ttyAMA0");
  }
  pollfd pfd{fc.master, POLLIN, 0};
  EXPECT_EQ(::poll(&pfd, 1, 0), 0) << "something was written to the FC's port";
  pollfd tpfd{tfluna.master, POLLIN, 0};
  EXPECT_EQ(::poll(&tpfd, 1, 0), 0) << "the TF-Luna probe wrote to the sensor";

  std::map<RangefinderDriver, std::string> found;
  for (const auto& f : r->rangefinders) found[f.driver] = f.device;
  EXPECT_EQ(found[RangefinderDriver::kVl53l1x], "/dev/i2c-1");
  EXPECT_EQ(found[RangefinderDriver::kLidarlite], "/dev/i2c-2");
  EXPECT_EQ(found[RangefinderDriver::kTfluna], "/dev/ttyUSB0");
  EXPECT_EQ(found.size(), 3u);
  EXPECT_EQ(r->rangefinder_topology, RangefinderTopology::kCompanion);
  EXPECT_EQ(r->imu, ImuSourceKind::kBmi088I2c);  // preferred over the FC's RAW_IMU
  EXPECT_NE(r->imu_detail.find("0x19"), std::string::npos);
  EXPECT_EQ(r->suggested_mode, Mode::kOpticalFlow);
  EXPECT_FALSE(r->problems.empty());       // the dead ttyS0
  EXPECT_EQ(bus1->write_count(0x50), 0u);  // the EEPROM was never written
  auto j = to_json(*r);
  EXPECT_EQ(j["suggestedMode"], "optical_flow");
  EXPECT_EQ(j["rangefinderTopology"], "companion");
  EXPECT_EQ(j["imuSource"], "bmi088_i2c");
  EXPECT_EQ(j["fcSerialPort"], "/dev/serial0");
  const std::string text = to_text(*r);
  EXPECT_NE(text.find("excluded"), std::string::npos);
  EXPECT_NE(text.find("vl53l1x"), std::string::npos);
}

TEST_F(DetectTest, ImpostorsAreNotRangefinders) {
  auto bus = std::make_shared<hal::FakeI2cBus>();
  auto not_vl = std::make_shared<hal::RegisterDevice>(2);
  not_vl->set(0x010F, 0xEE);
  not_vl->set(0x0110, 0xAA);
  bus->attach(0x29, not_vl);
  bus->attach(0x62, std::make_shared<hal::RegisterDevice>(1));  // no health bit
  add_i2c("i2c-0", bus);
  add_video("video0", uvc("cam"), "sys/devices/usb1/1-1");
  auto o = options();
  o.probe_uart = false;
  auto r = detect(o);
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->rangefinders.empty());
  EXPECT_EQ(r->rangefinder_topology, RangefinderTopology::kNone);
  EXPECT_EQ(bus->write_count(0x62), 0u);  // no acquisition command to an unidentified device
  EXPECT_EQ(r->suggested_mode, Mode::kOpticalFlowDegraded);
  EXPECT_NE(r->suggested_mode_reason.find("no rangefinder"), std::string::npos);
}

TEST_F(DetectTest, FcRelayAloneGivesFcTopology) {
  add_video("video0", uvc("cam"), "sys/devices/usb1/1-1");
  auto o = options();
  o.probe_uart = false;
  o.fc_distance_sensor = true;
  o.fc_imu = false;
  auto r = detect(o);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->rangefinder_topology, RangefinderTopology::kFc);
  EXPECT_EQ(r->suggested_mode, Mode::kOpticalFlow);
  EXPECT_EQ(r->imu, ImuSourceKind::kAuto);
  EXPECT_NE(r->imu_detail.find("no IMU"), std::string::npos);
  EXPECT_TRUE(to_json(*r)["imuSource"].is_null());
}

TEST_F(DetectTest, NoCameraSuggestsOff) {
  auto o = options();
  o.probe_uart = false;
  auto r = detect(o);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->suggested_mode, Mode::kOff);
  EXPECT_NE(r->suggested_mode_reason.find("no usable camera"), std::string::npos);
  EXPECT_TRUE(to_json(*r)["recommendedCameraId"].is_null());
}

TEST(DetectUrl, FcPortFromMavlinkUrl) {
  EXPECT_EQ(fc_port_from_mavlink_url("serial:/dev/ttyAMA0:921600").value(), "/dev/ttyAMA0");
  EXPECT_EQ(fc_port_from_mavlink_url("serial:/dev/ttyACM0").value(), "/dev/ttyACM0");
  EXPECT_FALSE(fc_port_from_mavlink_url("udp://127.0.0.1:14550"));
  EXPECT_FALSE(fc_port_from_mavlink_url("tcp://127.0.0.1:5760"));
}

TEST(DetectOptionsCheck, RejectsBadListenTime) {
  DetectOptions o;
  o.uart_listen_ms = 0;
  auto r = detect(o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace vn::autodetect
