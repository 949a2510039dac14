// Supervisor tests against a real child process (the fake engine, spawned from a temp install's
// vendor/ dir). Timeouts run on a FakeClock the test moves; the loops below wait for the child to
// act and are bounded by iteration counts, not timed.
#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "shim/engine.hpp"

namespace vn::shim {
namespace {

namespace fs = std::filesystem;

class TempInstall {
 public:
  TempInstall() {
    char tmpl[] = "/tmp/vn-shim-test-XXXXXX";
    root = ::mkdtemp(tmpl);
    fs::create_directories(root / "vendor");
    fs::create_directories(root / "libexec/vision-nav");
    fs::create_directories(root / "run");
  }
  ~TempInstall() {
    std::error_code ec;
    fs::remove_all(root, ec);
  }
  void install_fake(const fs::path& dir, const std::string& name = "vn-fake-engine") const {
    fs::copy_file(VN_FAKE_ENGINE_PATH, dir / name, fs::copy_options::overwrite_existing);
  }
  EngineOptions options() const {
    EngineOptions o;
    o.install_dir = root;
    o.allowlist = {"vn-fake-engine"};
    o.runtime_dir = root / "run";
    o.slot_count = 3;
    o.slot_size = 64 * 48;
    return o;
  }
  fs::path root;
};

CameraCalibration real_calibration() {
  CameraCalibration c;
  c.width = 64;
  c.height = 48;
  c.fx = 412.5;
  c.placeholder = false;
  return c;
}

Config test_config() {
  return *make_config(real_calibration(), 200.0, 30.0);
}

// Ticks (sleeping a little between, so the child can run) until pred holds or the bound is hit.
template <class Pred>
bool pump_until(EngineSupervisor& sup, Pred pred, int max_iterations = 2000) {
  for (int i = 0; i < max_iterations; ++i) {
    sup.tick();
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

bool has_event(const std::vector<EngineEvent>& events, const std::string& needle) {
  for (const auto& e : events) {
    if (e.text.find(needle) != std::string::npos) return true;
  }
  return false;
}

std::string all_events(const std::vector<EngineEvent>& events) {
  std::string s;
  for (const auto& e : events) s += e.level + ": " + e.text + "\n";
  return s;
}

Frame make_frame(uint64_t seq, uint8_t fill, int64_t t_ns) {
  Frame f;
  f.seq = seq;
  f.t_exposure_ns = t_ns;
  f.gray = cv::Mat(48, 64, CV_8UC1, cv::Scalar(fill));
  return f;
}

class EngineTest : public ::testing::Test {
 protected:
  void SetUp() override { install.install_fake(install.root / "vendor"); }
  void set_mode(const char* mode, int n = 1) {
    ::setenv("VN_FAKE_ENGINE_MODE", mode, 1);
    ::setenv("VN_FAKE_ENGINE_N", std::to_string(n).c_str(), 1);
  }
  EngineEntry entry{"fake", "vn-fake-engine"};
  TempInstall install;
  FakeClock clock{1'000 * kNsPerSec};
};

TEST(EngineRegistry, HasBuiltInAndThirdPartyEntries) {
  ASSERT_TRUE(find_engine("vio"));
  EXPECT_EQ(find_engine("vio")->binary, "vision-nav-vio");
  EXPECT_EQ(find_engine("vio_openvins")->binary, "vision-nav-openvins");
  EXPECT_EQ(find_engine("vio_vins_fusion")->binary, "vision-nav-vins-fusion");
  auto missing = find_engine("orb_slam");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("known: vio, vio_openvins, vio_vins_fusion"),
            std::string::npos);
}

TEST(EngineResolve, AllowlistAndDirectoriesAreEnforced) {
  TempInstall inst;
  auto o = inst.options();
  EXPECT_NE(resolve_engine_binary("bash", o).error().message.find("not on the allowlist"),
            std::string::npos);
  EXPECT_NE(resolve_engine_binary("../vn-fake-engine", o).error().message.find("plain basename"),
            std::string::npos);
  auto missing = resolve_engine_binary("vn-fake-engine", o);
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  EXPECT_NE(missing.error().message.find((inst.root / "vendor/vn-fake-engine").string()),
            std::string::npos);
  // Found in libexec when vendor/ lacks it.
  inst.install_fake(inst.root / "libexec/vision-nav");
  auto in_libexec = resolve_engine_binary("vn-fake-engine", o);
  ASSERT_TRUE(in_libexec) << in_libexec.error().message;
  EXPECT_EQ(in_libexec->parent_path(), fs::canonical(inst.root / "libexec/vision-nav"));
  // A vendor/ symlink pointing outside the allowed dir is refused.
  inst.install_fake(inst.root, "outside");
  fs::create_symlink(inst.root / "outside", inst.root / "vendor/vn-fake-engine");
  auto escaped = resolve_engine_binary("vn-fake-engine", o);
  ASSERT_FALSE(escaped);
  EXPECT_NE(escaped.error().message.find("outside"), std::string::npos);
  // Not executable.
  fs::remove(inst.root / "vendor/vn-fake-engine");
  {
    std::FILE* f = std::fopen((inst.root / "vendor/vn-fake-engine").c_str(), "w");
    std::fclose(f);
  }
  EXPECT_NE(resolve_engine_binary("vn-fake-engine", o).error().message.find("not an executable"),
            std::string::npos);
}

TEST(EngineConfig, PlaceholderIntrinsicsAreRefusedAndExtrinsicsInverted) {
  CameraCalibration placeholder;
  auto r = make_config(placeholder, 200.0, 30.0);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("placeholder intrinsics"), std::string::npos);
  CameraCalibration c = real_calibration();
  c.T_body_cam = Iso3::Identity();
  c.T_body_cam.translation() = Vec3(0.1, 0.0, -0.05);  // camera 10 cm ahead, 5 cm below the IMU
  c.timeshift_cam_imu_s = 0.003;
  auto cfg = make_config(c, 200.0, 30.0);
  ASSERT_TRUE(cfg);
  EXPECT_DOUBLE_EQ(cfg->T_cam_imu[3], -0.1);  // row 0, col 3: IMU origin seen from the camera
  EXPECT_DOUBLE_EQ(cfg->T_cam_imu[11], 0.05);
  EXPECT_DOUBLE_EQ(cfg->T_cam_imu[15], 1.0);
  EXPECT_DOUBLE_EQ(cfg->intrinsics.fx, 412.5);
  EXPECT_EQ(cfg->intrinsics.model, "radtan");
  EXPECT_EQ(cfg->intrinsics.distortion_coeffs.size(), 4u);
  EXPECT_DOUBLE_EQ(cfg->timeshift_cam_imu_s, 0.003);
}

TEST_F(EngineTest, GoodEngineGetsConfigImuAndFramesAndReturnsPoses) {
  set_mode("good");
  EngineSupervisor sup(entry, install.options(), clock);
  ASSERT_TRUE(sup.start(test_config()));
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }))
      << all_events(sup.drain_events());
  EXPECT_EQ(sup.engine_name(), "fake-engine");
  for (int i = 0; i < 25; ++i) {
    ImuSample s;
    s.t_sample_ns = clock.now_ns() + i * 5 * kNsPerMs;
    sup.push_imu(s);
  }
  EXPECT_EQ(sup.imu_sent(), 25u);
  for (uint64_t k = 0; k < 3; ++k) {
    ASSERT_TRUE(sup.push_frame(
        make_frame(k, static_cast<uint8_t>(10 + k), (2000 + int64_t(k)) * kNsPerMs)));
  }
  std::vector<Pose> poses;
  ASSERT_TRUE(pump_until(sup, [&] {
    for (auto& p : sup.drain_poses()) poses.push_back(p);
    return poses.size() >= 3;
  }));
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(poses[k].ts_us, (2000 + static_cast<int64_t>(k)) * 1000);  // stamped with the frame
    EXPECT_DOUBLE_EQ(poses[k].position[0], 10.0 + static_cast<double>(k));  // pixels via the ring
    EXPECT_DOUBLE_EQ(poses[k].position[1], static_cast<double>(k));         // ring seq from 0
    EXPECT_DOUBLE_EQ(poses[k].position[2], 64.0 * 48.0);
    EXPECT_EQ(poses[k].feature_count, 25u);  // every IMU sample arrived before the frames
  }
  const auto events = sup.drain_events();
  EXPECT_TRUE(has_event(events, "config fx=412.5 width=64 model=radtan")) << all_events(events);
  // Alive keeps it running across simulated seconds.
  for (int i = 0; i < 4; ++i) {
    const uint64_t before = sup.alive_count();
    ASSERT_TRUE(pump_until(sup, [&] { return sup.alive_count() > before; }));
    clock.advance_ns(1500 * kNsPerMs);
    sup.tick();
    ASSERT_EQ(sup.state(), EngineState::kRunning) << all_events(sup.drain_events());
  }
  EXPECT_EQ(sup.reset_counter(), 0u);
  sup.stop();
  EXPECT_EQ(sup.state(), EngineState::kStopped);
}

TEST_F(EngineTest, StreamSocketFallbackWorksEndToEnd) {
  set_mode("good");
  auto o = install.options();
  o.force_stream_socket = true;
  EngineSupervisor sup(entry, o, clock);
  ASSERT_TRUE(sup.start(test_config()));
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }));
  ASSERT_TRUE(sup.push_frame(make_frame(0, 99, 5 * kNsPerSec)));
  std::vector<Pose> poses;
  ASSERT_TRUE(pump_until(sup, [&] {
    poses = sup.drain_poses();
    return !poses.empty();
  }));
  EXPECT_DOUBLE_EQ(poses[0].position[0], 99.0);
}

TEST_F(EngineTest, CrashedEngineIsRestartedNoSoonerThanFiveSeconds) {
  set_mode("crash", 2);
  EngineSupervisor sup(entry, install.options(), clock);
  ASSERT_TRUE(sup.start(test_config()));
  const int64_t t_spawn = clock.now_ns();
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }));
  ASSERT_TRUE(sup.push_frame(make_frame(0, 1, 1)));
  ASSERT_TRUE(sup.push_frame(make_frame(1, 2, 2)));
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kWaitingRestart; }));
  auto events = sup.drain_events();
  EXPECT_TRUE(has_event(events, "exited with code 3")) << all_events(events);
  EXPECT_EQ(sup.reset_counter(), 0u);
  EXPECT_EQ(sup.next_spawn_ns(), t_spawn + 5 * kNsPerSec);
  EXPECT_FALSE(sup.push_frame(make_frame(2, 3, 3)));  // refused while down, not blocked
  clock.advance_ns(4900 * kNsPerMs);
  sup.tick();
  EXPECT_EQ(sup.state(), EngineState::kWaitingRestart);
  clock.advance_ns(100 * kNsPerMs);
  sup.tick();
  EXPECT_EQ(sup.state(), EngineState::kHandshaking);
  EXPECT_EQ(sup.reset_counter(), 1u);
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }));
}

TEST_F(EngineTest, HungEngineIsRestartedAfterTwoSecondsOfSilence) {
  set_mode("hang");
  EngineSupervisor sup(entry, install.options(), clock);
  ASSERT_TRUE(sup.start(test_config()));
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }));
  const pid_t first = sup.pid();
  clock.advance_ns(2000 * kNsPerMs);
  sup.tick();
  EXPECT_EQ(sup.state(), EngineState::kRunning);  // exactly 2 s is not yet "more than 2 s"
  clock.advance_ns(1 * kNsPerMs);
  sup.tick();
  ASSERT_EQ(sup.state(), EngineState::kWaitingRestart);
  EXPECT_TRUE(has_event(sup.drain_events(), "silent for 2001 ms"));
  clock.advance_ns(3000 * kNsPerMs);  // 5.001 s after the first spawn
  sup.tick();
  EXPECT_EQ(sup.state(), EngineState::kHandshaking);
  EXPECT_NE(sup.pid(), first);
  EXPECT_EQ(sup.reset_counter(), 1u);
}

TEST_F(EngineTest, EngineThatNeverSaysHelloTimesOutAfterFiveSeconds) {
  set_mode("silent");
  EngineSupervisor sup(entry, install.options(), clock);
  ASSERT_TRUE(sup.start(test_config()));
  for (int i = 0; i < 20; ++i) {
    sup.tick();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(sup.state(), EngineState::kHandshaking);
  clock.advance_ns(5001 * kNsPerMs);
  sup.tick();
  ASSERT_EQ(sup.state(), EngineState::kWaitingRestart);
  EXPECT_TRUE(has_event(sup.drain_events(), "no handshake within 5000 ms"));
}

TEST_F(EngineTest, WrongProtocolVersionFailsHandshakeAndRepeatedFailuresBackOff) {
  set_mode("bad_version");
  EngineSupervisor sup(entry, install.options(), clock);
  ASSERT_TRUE(sup.start(test_config()));
  std::vector<int64_t> delays_ms;
  for (int failure = 1; failure <= 5; ++failure) {
    ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kWaitingRestart; }));
    const auto events = sup.drain_events();
    EXPECT_TRUE(has_event(events, "hello.protocol_version: unsupported version 2"))
        << all_events(events);
    delays_ms.push_back((sup.next_spawn_ns() - clock.now_ns()) / kNsPerMs);
    clock.set_ns(sup.next_spawn_ns());
    sup.tick();
    ASSERT_EQ(sup.state(), EngineState::kHandshaking);
  }
  EXPECT_EQ(sup.reset_counter(), 5u);
  // The first three wait out the 5 s spawn interval (less the little time already elapsed: none
  // on the fake clock), then the interval doubles.
  EXPECT_EQ(delays_ms, (std::vector<int64_t>{5000, 5000, 5000, 10000, 20000}));
}

TEST_F(EngineTest, GarbageFromEngineIsDroppedAndServiceKeepsRunning) {
  set_mode("garbage");
  EngineSupervisor sup(entry, install.options(), clock);
  ASSERT_TRUE(sup.start(test_config()));
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }));
  std::vector<EngineEvent> events;
  ASSERT_TRUE(pump_until(sup, [&] {
    for (auto& e : sup.drain_events()) events.push_back(e);
    return has_event(events, "bad message dropped");
  }));
  ASSERT_TRUE(sup.push_frame(make_frame(0, 7, 1)));
  std::vector<Pose> poses;
  ASSERT_TRUE(pump_until(sup, [&] {
    poses = sup.drain_poses();
    return !poses.empty();
  }));
  EXPECT_EQ(sup.state(), EngineState::kRunning);
  EXPECT_EQ(sup.reset_counter(), 0u);
}

TEST_F(EngineTest, FloodingEngineIsBoundedPerTickAndQueueIsCapped) {
  set_mode("flood");
  auto o = install.options();
  o.max_queued_poses = 16;
  EngineSupervisor sup(entry, o, clock);
  ASSERT_TRUE(sup.start(test_config()));
  ASSERT_TRUE(pump_until(sup, [&] { return sup.state() == EngineState::kRunning; }));
  std::vector<Pose> poses;
  ASSERT_TRUE(pump_until(sup, [&] {
    poses = sup.drain_poses();
    return poses.size() == 16;  // the flood fills the queue within one tick
  }));
  for (std::size_t i = 1; i < poses.size(); ++i) {
    EXPECT_GT(poses[i].ts_us, poses[i - 1].ts_us);  // newest kept, in order
  }
  EXPECT_EQ(sup.state(), EngineState::kRunning);
  EXPECT_GT(sup.alive_count(), 0u);
}

TEST_F(EngineTest, StartRefusesBinaryOutsideTheInstall) {
  EngineSupervisor sup(EngineEntry{"x", "vision-nav-openvins"}, install.options(), clock);
  auto s = sup.start(test_config());
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kNotFound);
  EXPECT_EQ(sup.state(), EngineState::kStopped);
}

}  // namespace
}  // namespace vn::shim
