// Fault injection through the real service on the simulator, beyond the sensors: the FC's clock
// jumps (TIMESYNC), the disk is full when a calibration is saved, a config reload finds a bad
// file. The service stays up, keeps what it had, says why, and recovers when the fault clears.

#include <fcntl.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <functional>

#include "calibration/camchain.hpp"
#include "core/fs.hpp"
#include "fault_rig.hpp"

namespace vn::app::faults {
namespace {

const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);
  return true;
}();

double offset_ms(const nlohmann::json& h) {
  if (!h.is_object() || !h["timesync"].is_object() || h["timesync"]["valid"] != true) return NAN;
  return h["timesync"]["offsetMs"].get<double>();
}

// The FC's own rangefinder scales the flow: its DISTANCE_SENSOR stamps (FC boot time) are read
// through the TIMESYNC mapping, so a wrong mapping makes them stale, or fresh for 10 s.
TEST(ServiceFaults, FcClockJumpsTenSecondsEachWay) {
  Rig rig([](Config& c) { c.rangefinder.topology = RangefinderTopology::kFc; }, {},
          [](mavlink::SimFcOptions& fo, FaultControls& f) {
            fo.distance_sensor_rate_hz = 20.0;
            f.companion_rangefinder = false;
          });
  ASSERT_TRUE(rig.up());
  nlohmann::json h;
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);
  const double offset0_ms = static_cast<double>(rig.fc_rig->clock_offset_ns()) / 1e6;
  ASSERT_TRUE(
      wait_for([&] { return std::abs(offset_ms(get_health(rig.port)) - offset0_ms) < 5; }, 10s));

  for (const int64_t step_ns : {10 * kNsPerSec, -10 * kNsPerSec}) {
    const int64_t t_jump = rig.clock.now_ns();
    const double target_ms = offset0_ms + static_cast<double>(step_ns > 0 ? step_ns : 0) / 1e6;
    rig.fc_rig->fc().set_clock_offset_ns(rig.fc_rig->clock_offset_ns() + step_ns);
    double t_conv = -1;
    bool saw_invalid = false;
    wait_for(
        [&] {
          const auto j = get_health(rig.port);
          if (j.is_object() && j["timesync"]["valid"] == false) saw_invalid = true;
          if (std::abs(offset_ms(j) - target_ms) < 5) {
            t_conv = ns_to_s(rig.clock.now_ns() - t_jump);
            return true;
          }
          return false;
        },
        10s);
    std::printf(
        "[figure] FC clock %+.0f s: mapping re-converged after %.2f s (invalid seen meanwhile: "
        "%s)\n",
        ns_to_s(step_ns), t_conv, saw_invalid ? "yes" : "no");
    ASSERT_GE(t_conv, 0) << "TIMESYNC never re-converged after the FC clock jumped";
    EXPECT_LT(t_conv, 3.0);
    // The FC's readings mapped with the new offset scale the flow again: recovery by itself.
    ASSERT_TRUE(
        rig.recover(t_jump, "rangefinder", step_ns > 0 ? "FC clock +10 s" : "FC clock -10 s"));
    EXPECT_GT(rig.flows_since(t_jump), 0);
  }
  // Stamps are our clock (ArduPilot and PX4 map them themselves): none wildly off on arrival.
  const auto a = rig.audit(0, rig.clock.now_ns());
  std::printf("[figure] clock jumps: %d OPTICAL_FLOW, oldest on arrival %.1f ms\n", a.flows,
              a.max_flow_age_ms);
  EXPECT_EQ(rig.service->running_mode(), Mode::kOpticalFlow);
}

std::string camchain_text(const SimWorld& world, double timeshift_s) {
  calibration::Camchain chain;
  calibration::CamchainCamera cam;
  cam.calibration = world.calibration();
  cam.calibration.timeshift_cam_imu_s = timeshift_s;
  chain.cameras.push_back(cam);
  auto text = calibration::write_camchain(chain);
  return text ? *text : std::string();
}

// Disk full, by the kernel's own refusal: RLIMIT_FSIZE makes write() past the limit fail with
// EFBIG (SIGXFSZ ignored), the way ENOSPC fails it, in the real atomic-write path (no tmpfs and
// no root needed). The limit is the process's, so the test keeps it short.
// Saving a calibration while the disk is full: `fill` makes writes fail (and returns false if
// it could not), `unfill` gives the space back, `os_error` is the errno text the answer must carry.
void disk_full_keeps_the_saved_calibration(Rig& rig, const std::function<bool()>& fill,
                                           const std::function<void()>& unfill,
                                           const char* os_error) {
  httplib::Client c("127.0.0.1", rig.port);
  const httplib::Headers auth{{"Authorization", "Bearer test-token"}};
  // Offsets at or below the world's true one (0): a claimed positive offset the camera does not
  // have stamps outputs in the future, which the encoder rightly refuses (future_sample).
  const std::string first = camchain_text(*rig.world, -0.002);
  const std::string second = camchain_text(*rig.world, -0.004);
  ASSERT_FALSE(first.empty());
  auto r = c.Put("/api/v1/calibration/camchain", auth, first, "application/yaml");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;

  ASSERT_TRUE(fill());
  auto full = c.Put("/api/v1/calibration/camchain", auth, second, "application/yaml");
  const Status direct = rig.service->upload_camchain(second);
  unfill();

  ASSERT_TRUE(full) << "the API did not answer with the disk full";
  EXPECT_GE(full->status, 500) << full->body;
  std::printf("[figure] disk full (%s): HTTP %d %s\n", os_error, full->status, full->body.c_str());
  EXPECT_NE(full->body.find(os_error), std::string::npos) << full->body;
  ASSERT_FALSE(direct);
  EXPECT_NE(direct.error().message.find("camchain"), std::string::npos) << direct.error().message;
  // The saved calibration is intact, still in use, and no temp file is left behind.
  auto kept = read_file(rig.service->camchain_path());
  ASSERT_TRUE(kept);
  EXPECT_EQ(*kept, first);
  EXPECT_NEAR(rig.service->calibration().timeshift_cam_imu_s, -0.002, 1e-9);
  for (const auto& e :
       std::filesystem::directory_iterator(rig.service->camchain_path().parent_path())) {
    EXPECT_EQ(e.path().filename().string().find(".camchain.yaml.tmp"), std::string::npos)
        << "temp file left: " << e.path();
  }
  // Space back: the same upload succeeds, and the service never stopped.
  auto again = c.Put("/api/v1/calibration/camchain", auth, second, "application/yaml");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 200) << again->body;
  EXPECT_NEAR(rig.service->calibration().timeshift_cam_imu_s, -0.004, 1e-9);
  const int64_t t = rig.clock.now_ns();
  EXPECT_TRUE(wait_for([&] { return rig.flows_since(t) > 5; }, 15s));
}

// The file-size limit (RLIMIT_FSIZE → EFBIG): a write refused part-way, on any machine.
TEST(ServiceFaults, DiskFullWhenSavingCalibrationKeepsTheSavedOne) {
  Rig rig;
  ASSERT_TRUE(rig.up());
  ASSERT_TRUE(wait_for([&] { return get_health(rig.port).is_object(); }, 10s));
  constexpr rlim_t kLimit = 64;  // bytes: far below a camchain
  struct rlimit old_limit {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old_limit), 0);
  void (*old_handler)(int) = SIG_DFL;
  disk_full_keeps_the_saved_calibration(
      rig,
      [&] {
        old_handler = ::signal(SIGXFSZ, SIG_IGN);
        struct rlimit tiny = old_limit;
        tiny.rlim_cur = kLimit;
        return ::setrlimit(RLIMIT_FSIZE, &tiny) == 0;
      },
      [&] {
        ::setrlimit(RLIMIT_FSIZE, &old_limit);
        ::signal(SIGXFSZ, old_handler);
      },
      "File too large");
}

// A filesystem really out of space (ENOSPC): the data dir becomes a 256 KiB tmpfs, filled to
// the last block. Mounting needs CAP_SYS_ADMIN (root, as in CI's VM); without it there is no
// way to fill a filesystem safely, and the test says so instead of passing.
TEST(ServiceFaults, NoSpaceLeftWhenSavingCalibrationKeepsTheSavedOne) {
  Rig rig;
  ASSERT_TRUE(rig.up());
  ASSERT_TRUE(wait_for([&] { return get_health(rig.port).is_object(); }, 10s));
  const std::filesystem::path data = rig.service->camchain_path().parent_path();
  if (::mount("tmpfs", data.c_str(), "tmpfs", 0, "size=256k,mode=0755") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs on " << data << " (" << std::strerror(errno)
                 << "): needs CAP_SYS_ADMIN; the EFBIG variant above still runs";
  }
  struct Unmount {
    std::filesystem::path p;
    ~Unmount() { ::umount2(p.c_str(), MNT_DETACH); }
  } unmount{data};
  const auto filler = data / "filler";
  disk_full_keeps_the_saved_calibration(
      rig,
      [&] {
        const int fd = ::open(filler.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
        if (fd < 0) return false;
        const std::string block(4096, 'x');
        while (::write(fd, block.data(), block.size()) > 0) {
        }
        const bool full = errno == ENOSPC;
        ::close(fd);
        return full;
      },
      [&] { std::filesystem::remove(filler); }, "No space left on device");
}

TEST(ServiceFaults, ConfigReloadWithABadFileKeepsTheOldOne) {
  std::filesystem::path cfg_path;
  Rig rig({}, [&](ServiceOptions& so) {
    cfg_path = std::filesystem::path(so.config->data_dir) / "vision-nav.yaml";
    std::ofstream(cfg_path) << to_yaml(*so.config);
    so.config_path = cfg_path;
    so.config.reset();
  });
  ASSERT_TRUE(rig.up());
  nlohmann::json h;
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);
  const std::string before = rig.service->config_yaml();

  struct Bad {
    const char* what;
    std::string text;
    const char* reason;  // the refusal must name this
  };
  Config wrong_rate = vn::testing::small_flow_config(rig.fc_rig->companion_url(), rig.dir);
  wrong_rate.output_rate_hz = 500;
  Config inav_vio = vn::testing::small_flow_config(rig.fc_rig->companion_url(), rig.dir);
  inav_vio.firmware = Firmware::kInav;
  inav_vio.mode = Mode::kVio;
  const Bad bads[] = {
      {"not YAML", "mode: [optical_flow\n", "vision-nav.yaml"},
      {"out of range", to_yaml(wrong_rate), "output_rate_hz"},
      {"impossible combination", to_yaml(inav_vio), "mode"},
      {"empty file", "", ""},
  };
  const int64_t t0 = rig.clock.now_ns();
  for (const auto& b : bads) {
    ASSERT_TRUE(write_file_atomic(cfg_path, b.text));
    const auto r = rig.service->reload();  // what SIGHUP runs (run_until_signal)
    ASSERT_FALSE(r) << b.what << " was accepted";
    std::printf("[figure] reload with %s: %s\n", b.what, r.error().message.c_str());
    EXPECT_NE(r.error().message.find("old config kept"), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find(b.reason), std::string::npos) << r.error().message;
    EXPECT_EQ(rig.service->config_yaml(), before) << b.what;
    EXPECT_EQ(rig.service->running_mode(), Mode::kOpticalFlow);
  }
  // Flow never stopped, nothing stale went out, and the old config still runs.
  std::this_thread::sleep_for(1s);
  EXPECT_TRUE(rig.healthy(&h)) << h.dump(2);
  EXPECT_GT(rig.flows_since(t0), 5);
  rig.audit(t0, rig.clock.now_ns());
  // A good file is taken live.
  Config slower = vn::testing::small_flow_config(rig.fc_rig->companion_url(), rig.dir);
  slower.output_rate_hz = 10;
  ASSERT_TRUE(write_file_atomic(cfg_path, to_yaml(slower)));
  ASSERT_TRUE(rig.service->reload());
  EXPECT_NE(rig.service->config_yaml().find("output_rate_hz: 10"), std::string::npos)
      << rig.service->config_yaml();
  ASSERT_TRUE(rig.wait_healthy(15s, &h)) << h.dump(2);
}

}  // namespace
}  // namespace vn::app::faults
