// The hardware sources of `vision-nav run` against a fake device tree: /dev and /sys in a temp
// dir, V4L2 answered through the QUERYCAP seam, I2C buses with chip models from the datasheets,
// a TF-Luna on a real pseudo-terminal. Nothing here touches a real device.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>

#include "app/hardware_sources.hpp"
#include "capture/v4l2_source.hpp"
#include "hal/fake_i2c_bus.hpp"
#include "hal/fake_v4l2.hpp"
#include "imu/bmi088_i2c.hpp"
#include "rangefinder/tfluna_uart.hpp"
#include "unit/imu/bmi088_model.hpp"
#include "unit/rangefinder/chip_models.hpp"
#include "unit/rangefinder/pty_helper.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;

class HardwareSourcesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            (std::string("vn_hwsrc_") +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_ / "dev");
    video_ = std::make_shared<hal::FakeV4l2Device>();
  }
  void TearDown() override { fs::remove_all(root_); }

  void touch(const std::string& rel) {
    fs::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << "";
  }
  void add_uvc(const std::string& name) {
    touch("dev/" + name);
    video_->add_node((root_ / "dev" / name).string(), {"uvcvideo", "Downward cam", "usb-1",
                                                       hal::kCapVideoCapture | hal::kCapStreaming});
    const auto sys = root_ / "sys/devices/usb1/1-1" / name;
    fs::create_directories(sys);
    fs::create_directories(root_ / "sys/class/video4linux" / name);
    fs::create_symlink(sys, root_ / "sys/class/video4linux" / name / "device");
  }
  void add_i2c(const std::string& name, std::shared_ptr<hal::FakeI2cBus> bus) {
    touch("dev/" + name);
    buses_[(root_ / "dev" / name).string()] = std::move(bus);
  }
  HardwareSourceOptions options() {
    HardwareSourceOptions o;
    o.detect.tree = hal::DeviceTree(root_);
    o.detect.getenv = [](const char*) -> std::optional<std::string> { return std::nullopt; };
    o.detect.video = video_;
    o.detect.open_i2c = [this](const std::string& p) -> Result<std::shared_ptr<hal::I2cBus>> {
      ++i2c_opens_[p];
      auto it = buses_.find(p);
      if (it == buses_.end()) return fail(ErrorCode::kNotFound, "no such bus {}", p);
      return std::shared_ptr<hal::I2cBus>(it->second);
    };
    o.detect.open_serial = [](const std::string& p,
                              int baud) -> Result<std::unique_ptr<hal::SerialPort>> {
      auto port = hal::TermiosSerialPort::open(p, {.baud = baud, .exclusive = true});
      if (!port) return tl::unexpected(port.error());
      return std::unique_ptr<hal::SerialPort>(std::move(*port));
    };
    o.make_camera = [this](const CameraConfig& c, const std::string& host) {
      if (camera_host_.empty()) camera_host_ = host;
      camera_hosts_.push_back(host);
      capture::V4l2Options vo;
      vo.device = host;
      vo.width = c.width;
      vo.height = c.height;
      return std::unique_ptr<capture::CameraSource>(std::make_unique<capture::V4l2Source>(vo));
    };
    return o;
  }
  static Config config() {
    Config c;
    c.mavlink.url = "udp://127.0.0.1:14550";
    return c;
  }

  fs::path root_;
  std::shared_ptr<hal::FakeV4l2Device> video_;
  std::map<std::string, std::shared_ptr<hal::FakeI2cBus>> buses_;
  std::map<std::string, int> i2c_opens_;
  std::string camera_host_;                // the first camera made (the primary)
  std::vector<std::string> camera_hosts_;  // every camera made, in order
};

TEST_F(HardwareSourcesTest, DetectedVl53l1xAndBmi088OnOneBusAreStartedWithTheirDrivers) {
  add_uvc("video0");
  auto bus = std::make_shared<hal::FakeI2cBus>("i2c-1");
  bus->attach(0x29, std::make_shared<vn::testing::Vl53l1xModel>(1200, 0, 0));
  bus->attach(0x19, std::make_shared<vn::testing::Bmi088AccelModel>());
  auto gyro = std::make_shared<vn::testing::Bmi088GyroModel>();
  gyro->set_rate_dps({10.0, 0.0, 0.0});
  bus->attach(0x69, gyro);
  add_i2c("i2c-1", bus);

  auto s = make_hardware_sources(config(), options());
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(camera_host_, (root_ / "dev/video0").string());
  EXPECT_EQ(s->detected_camera_count, 1);
  ASSERT_NE(s->rangefinder, nullptr);
  EXPECT_EQ(s->rangefinder->driver(), "vl53l1x");
  EXPECT_EQ(s->detected_rangefinder, "vl53l1x");
  ASSERT_NE(s->imu, nullptr);
  EXPECT_EQ(s->imu->name(), "bmi088_i2c");
  EXPECT_EQ(s->imu_source_name, "bmi088_i2c");
  // Autodetect probes with its own handle; the drivers share one handle to the bus.
  EXPECT_EQ(s->i2c_buses.size(), 1u);
  EXPECT_TRUE(s->problems.empty()) << s->problems.front();

  // The drivers really talk to the chips: a range and a gyro sample come out.
  Status st = fail(ErrorCode::kIo, "not run");
  for (int i = 0; i < 50 && !(st = s->rangefinder->step()); ++i) {
  }
  const auto r = s->rangefinder->latest();
  ASSERT_TRUE(r.reading.has_value()) << (st ? std::string("no reading") : st.error().message);
  EXPECT_NEAR(r.reading->range_m, 1.2, 0.01);
  std::vector<ImuSample> got;
  s->imu->set_sink([&](const ImuSample& x) { got.push_back(x); });
  auto* bmi = dynamic_cast<imu::Bmi088I2c*>(s->imu.get());
  ASSERT_NE(bmi, nullptr);
  ASSERT_TRUE(bmi->step());
  ASSERT_EQ(got.size(), 1u);
  EXPECT_NEAR(got[0].gyro_rad_s.x(), 10.0 * std::numbers::pi / 180.0, 0.01);
}

TEST_F(HardwareSourcesTest, ConfiguredDeviceThatIsMissingIsAProblemNotAFailure) {
  add_uvc("video0");
  Config c = config();
  c.rangefinder.driver = RangefinderDriver::kLidarlite;
  c.rangefinder.device = "/dev/i2c-7";
  c.imu.source = ImuSourceKind::kBmi088I2c;
  c.imu.device = "/dev/i2c-7";
  auto s = make_hardware_sources(c, options());
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->rangefinder, nullptr);
  EXPECT_EQ(s->imu, nullptr);
  EXPECT_EQ(s->fc_imu_message, ImuSourceKind::kMavlinkRawImu);
  EXPECT_EQ(s->imu_source_name, "mavlink_raw_imu");
  ASSERT_EQ(s->problems.size(), 2u);
  EXPECT_NE(s->problems[0].find("lidarlite on /dev/i2c-7"), std::string::npos) << s->problems[0];
  EXPECT_NE(s->problems[1].find("bmi088_i2c on /dev/i2c-7"), std::string::npos) << s->problems[1];
  EXPECT_NE(s->problems[1].find("RAW_IMU"), std::string::npos) << s->problems[1];
}

TEST_F(HardwareSourcesTest, FcTopologyUsesNoCompanionDriverAndScaledImu2WhenAsked) {
  add_uvc("video0");
  auto bus = std::make_shared<hal::FakeI2cBus>("i2c-1");
  bus->attach(0x62, std::make_shared<vn::testing::LidarLiteModel>(250, 0));
  add_i2c("i2c-1", bus);
  Config c = config();
  c.rangefinder.topology = RangefinderTopology::kFc;
  c.rangefinder.driver = RangefinderDriver::kRelay;
  c.imu.source = ImuSourceKind::kMavlinkScaledImu2;
  auto s = make_hardware_sources(c, options());
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->rangefinder, nullptr);  // the FC owns the rangefinder; the service relays it
  EXPECT_EQ(s->imu, nullptr);
  EXPECT_EQ(s->fc_imu_message, ImuSourceKind::kMavlinkScaledImu2);
  EXPECT_EQ(s->imu_source_name, "mavlink_scaled_imu2");
}

TEST_F(HardwareSourcesTest, ExplicitTfLunaOnASerialPortStreams) {
  add_uvc("video0");
  vn::testing::Pty pty;
  ASSERT_FALSE(pty.slave_path.empty());
  fs::create_directory_symlink("/dev/pts", root_ / "dev/pts");
  fs::create_symlink(pty.slave_path, root_ / "dev/ttyUSB0");
  Config c = config();
  c.rangefinder.driver = RangefinderDriver::kTfluna;
  c.rangefinder.device = "/dev/ttyUSB0";
  auto s = make_hardware_sources(c, options());
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_NE(s->rangefinder, nullptr);
  EXPECT_EQ(s->rangefinder->driver(), "tfluna");
  for (int i = 0; i < 5; ++i)
    ASSERT_TRUE(pty.send(rangefinder::encode_tfluna_frame(180, 900, 2248)));
  for (int i = 0; i < 20 && !s->rangefinder->latest().reading; ++i) (void)s->rangefinder->step();
  const auto r = s->rangefinder->latest();
  ASSERT_TRUE(r.reading.has_value());
  EXPECT_NEAR(r.reading->range_m, 1.80, 1e-6);
}

TEST_F(HardwareSourcesTest, HybridGetsTheSecondDetectedCameraAndMissingOneIsAProblem) {
  add_uvc("video0");
  add_uvc("video2");
  Config c = config();
  c.camera.device = "/dev/video2";
  c.secondary_camera = CameraConfig{};  // device auto: any camera but the primary
  auto s = make_hardware_sources(c, options());
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_NE(s->secondary_camera, nullptr);
  ASSERT_EQ(camera_hosts_.size(), 2u);
  EXPECT_EQ(camera_hosts_[0], (root_ / "dev/video2").string());
  EXPECT_EQ(camera_hosts_[1], (root_ / "dev/video0").string());

  // Naming the primary again, or a device that is not there: no second camera, a named problem.
  for (const char* dev : {"/dev/video2", "/dev/video7"}) {
    c.secondary_camera->device = dev;
    auto t = make_hardware_sources(c, options());
    ASSERT_TRUE(t) << t.error().message;
    EXPECT_EQ(t->secondary_camera, nullptr) << dev;
    bool named = false;
    for (const auto& p : t->problems) named = named || p.find("secondary_camera.device") == 0;
    EXPECT_TRUE(named) << dev;
  }
}

TEST_F(HardwareSourcesTest, OneCameraOnlyLeavesHybridWithoutItsSecond) {
  add_uvc("video0");
  Config c = config();
  c.secondary_camera = CameraConfig{};
  auto s = make_hardware_sources(c, options());
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_NE(s->camera, nullptr);
  EXPECT_EQ(s->secondary_camera, nullptr);
  bool named = false;
  for (const auto& p : s->problems)
    named = named || p.find("no second camera") != std::string::npos;
  EXPECT_TRUE(named);
}

TEST_F(HardwareSourcesTest, NoCameraIsAnErrorNamingTheField) {
  auto s = make_hardware_sources(config(), options());
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("camera.device"), std::string::npos) << s.error().message;
}

}  // namespace
}  // namespace vn::app
