// The VIO modes through the real Service on the simulator (issue 10 item 5): the test engine
// (tests/integration/truth_engine.cpp, built on the SDK, answering frames with the simulator's
// truth, so what reaches the FC can be checked against known poses; the real engine,
// apps/vision-nav-vio, is tested in tests/unit/vio and bench/vio_accuracy) is installed as
// vision-nav-vio in a temp install's vendor/ dir and told to behave or misbehave. What the
// simulated FC received over real UDP is checked: ODOMETRY in FRD matching the truth, never older
// than 200 ms, restarts within the stated times (2 s silence, ≤ 1 spawn per 5 s), heartbeats and
// snapshot saying so. Waits are bounded hang guards; the time bounds asserted are the design's,
// with slack.

#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <thread>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "calibration/camchain.hpp"
#include "core/fs.hpp"
#include "mavlink/frames.hpp"
#include "mavlink/generated/messages.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
constexpr uint8_t kVioComp = 197;
constexpr uint8_t kFlowComp = 198;
constexpr int64_t kMaxPoseAgeNs = 200 * kNsPerMs;

const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);  // TBB's pool is invisible to TSan; render serially
  return true;
}();

template <class Pred>
bool wait_for(Pred pred, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(20ms);
  }
  return pred();
}

struct Rig {
  struct Options {
    std::string engine_mode{"good"};
    int engine_n{1};
    bool install_engine{true};
    bool camchain{true};
    bool hybrid{false};
    Mode mode{Mode::kVio};
    int64_t min_restart_interval_ns{5 * kNsPerSec};  // the supervisor's, 0 = respawn at once
  };

  explicit Rig(const Options& o) {
    std::string tmpl = (fs::temp_directory_path() / "vn_vio_XXXXXX").string();
    root = ::mkdtemp(tmpl.data());
    fs::create_directories(root / "vendor");
    fs::create_directories(root / "run");
    fs::create_directories(root / "data");
    if (o.install_engine) fs::copy_file(VN_TRUTH_ENGINE_PATH, root / "vendor/vision-nav-vio");

    SimWorldOptions wo;
    wo.sim.trajectory = "figure8";
    wo.sim.duration_s = 60.0;
    wo.sim.speed_m_s = 0.8;
    wo.sim.camera.width = 160;
    wo.sim.camera.height = 120;
    wo.sim.camera.fx = wo.sim.camera.fy = 100.0;
    wo.sim.camera.cx = 79.5;
    wo.sim.camera.cy = 59.5;
    wo.sim.camera_fps = 20.0;
    wo.sim.imu_rate_hz = 200.0;
    wo.lead_s = 1.0;
    if (o.hybrid) wo.secondary_T_body_cam = forward_T_body_cam();
    auto w = SimWorld::create(wo);
    EXPECT_TRUE(w) << w.error().message;
    world = std::move(*w);
    const auto& so = world->sim_options();
    // The engine's spawn inherits these; set before this Rig's service starts any thread (the
    // previous Rig's are joined).
    // NOLINTBEGIN(concurrency-mt-unsafe)
    ::setenv("VN_TRUTH_MODE", o.engine_mode.c_str(), 1);
    ::setenv("VN_TRUTH_N", std::to_string(o.engine_n).c_str(), 1);
    ::setenv("VN_TRUTH_TRAJECTORY", so.trajectory.c_str(), 1);
    ::setenv("VN_TRUTH_DURATION_S", fmt::format("{}", so.duration_s).c_str(), 1);
    ::setenv("VN_TRUTH_SPEED", fmt::format("{}", so.speed_m_s).c_str(), 1);
    ::setenv("VN_TRUTH_HEIGHT", fmt::format("{}", so.height_m).c_str(), 1);
    ::setenv("VN_TRUTH_FPS", fmt::format("{}", so.camera_fps).c_str(), 1);
    ::setenv("VN_TRUTH_IMU_HZ", fmt::format("{}", so.imu_rate_hz).c_str(), 1);
    ::setenv("VN_TRUTH_SEED", std::to_string(so.seed).c_str(), 1);
    ::setenv("VN_TRUTH_START_NS", std::to_string(so.start_ns).c_str(), 1);
    // NOLINTEND(concurrency-mt-unsafe)

    if (o.camchain) {
      calibration::Camchain chain;
      chain.cameras.push_back({world->calibration(), "/cam0/image_raw", {}});
      if (o.hybrid)
        chain.cameras.push_back({*world->secondary_calibration(), "/cam1/image_raw", {}});
      auto text = calibration::write_camchain(chain);
      EXPECT_TRUE(text);
      EXPECT_TRUE(write_file_atomic(root / "data/camchain.yaml", *text));
    }

    mavlink::SimFcOptions fo;
    fo.firmware = Firmware::kArduPilot;
    auto r = SimFcRig::start(fo, *world);
    EXPECT_TRUE(r) << r.error().message;
    rig = std::move(*r);

    Config config;
    config.mode = o.mode;
    config.firmware = Firmware::kArduPilot;
    config.mavlink.url = rig->companion_url();
    config.camera.width = 160;
    config.camera.height = 120;
    config.output_rate_hz = 20.0;
    config.data_dir = (root / "data").string();
    if (o.hybrid) {
      config.camera.orientation = CameraOrientation::kDownward;
      config.camera.device = "/dev/video0";
      CameraConfig second = config.camera;
      second.device = "/dev/video1";
      second.orientation = CameraOrientation::kForward;
      config.secondary_camera = second;
    }
    ServiceOptions sopt;
    sopt.config = config;
    sopt.sources = world->sources_factory();
    sopt.skip_profile_gate = true;
    sopt.http = false;
    sopt.sd_notify = false;
    sopt.vio.engine.install_dir = root;
    sopt.vio.engine.runtime_dir = root / "run";
    sopt.vio.engine.slot_count = 4;
    sopt.vio.engine.slot_size = 160 * 120;
    sopt.vio.engine.min_restart_interval_ns = o.min_restart_interval_ns;
    sopt.vio.imu_rate_hz = 200.0;
    sopt.vio.camera_rate_hz = 20.0;
    service = std::make_unique<Service>(sopt);
  }
  ~Rig() {
    if (service) service->stop();
    if (rig) rig->stop();
    std::error_code ec;
    fs::remove_all(root, ec);
  }

  // ODOMETRY from our VIO component with its local pose time (FC time mapped back) and arrival.
  struct Odo {
    int64_t t_rx_ns;
    int64_t t_pose_ns;
    mavlink::Odometry m;
  };
  [[nodiscard]] std::vector<Odo> odometry() const {
    std::vector<Odo> out;
    for (const auto& r : rig->fc().received()) {
      if (r.frame.compid != kVioComp) continue;
      if (const auto* m = std::get_if<mavlink::Odometry>(&r.msg)) {
        // Before TIMESYNC converges the service sends local time as is (the FC clock runs 7 s
        // ahead); after, FC time. Either way the stamp maps back to one local pose time.
        const int64_t t_fc = static_cast<int64_t>(m->time_usec) * kNsPerUs;
        const int64_t synced = t_fc - rig->clock_offset_ns();
        const int64_t t_pose = std::llabs(r.t_rx_ns - synced) < kNsPerSec ? synced : t_fc;
        out.push_back({r.t_rx_ns, t_pose, *m});
      }
    }
    return out;
  }
  [[nodiscard]] std::vector<std::pair<int64_t, uint8_t>> heartbeats(uint8_t comp) const {
    std::vector<std::pair<int64_t, uint8_t>> out;
    for (const auto& r : rig->fc().received()) {
      if (r.frame.compid != comp) continue;
      if (const auto* hb = std::get_if<mavlink::Heartbeat>(&r.msg)) {
        out.emplace_back(r.t_rx_ns, hb->system_status);
      }
    }
    return out;
  }
  [[nodiscard]] int64_t now() const { return MonotonicClock::instance().now_ns(); }

  fs::path root;
  std::unique_ptr<SimWorld> world;
  std::unique_ptr<SimFcRig> rig;
  std::unique_ptr<Service> service;
};

// Every ODOMETRY must be at most 200 ms old on arrival (and none may come from the future).
int check_ages(const std::vector<Rig::Odo>& odo) {
  int synced = 0;
  int64_t worst = 0;
  for (const auto& o : odo) {
    const int64_t age = o.t_rx_ns - o.t_pose_ns;
    worst = std::max(worst, age);
    ++synced;
    EXPECT_LE(age, kMaxPoseAgeNs) << "pose " << static_cast<double>(age) / 1e6
                                  << " ms old reached the FC";
    EXPECT_GE(age, -5 * kNsPerMs) << "pose from the future";
  }
  std::printf("  [figure] %d ODOMETRY at the FC, oldest on arrival %.1f ms\n", synced,
              static_cast<double>(worst) / 1e6);
  return synced;
}

bool has_vio_event(const nlohmann::json& h, const std::string& needle) {
  if (!h.contains("vio")) return false;
  for (const auto& e : h["vio"]["events"]) {
    if (e["text"].get<std::string>().find(needle) != std::string::npos) return true;
  }
  return false;
}

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

TEST(ServiceVio, TruthEngineReachesTheFcAsFrdOdometryNeverStale) {
  Rig r({});
  ASSERT_TRUE(r.service->start());
  ASSERT_TRUE(wait_for([&] { return r.odometry().size() >= 60; }, 20s));
  const auto odo = r.odometry();
  const int synced = check_ages(odo);
  EXPECT_GE(synced, 60);
  int compared = 0;
  for (const auto& o : odo) {
    const auto t = r.world->truth_at(o.t_pose_ns);
    const Vec3 p = t.T_world_body.translation();
    // World z-up (engine heading) → LOCAL_FRD: y and z flip.
    EXPECT_NEAR(o.m.x_m, p.x(), 0.02);
    EXPECT_NEAR(o.m.y_m, -p.y(), 0.02);
    EXPECT_NEAR(o.m.z_m, -p.z(), 0.02);
    const auto frd = mavlink::to_frd(p, Quat(t.T_world_body.linear()), t.v_world_m_s,
                                     Mat6::Identity(), Mat3::Identity());
    EXPECT_NEAR(o.m.q[0], frd.q_frd_body.w(), 1e-3);
    EXPECT_NEAR(o.m.q[3], frd.q_frd_body.z(), 1e-3);
    EXPECT_NEAR(o.m.vx_m_s, frd.velocity_body_m_s.x(), 1e-3);
    EXPECT_NEAR(o.m.vy_m_s, frd.velocity_body_m_s.y(), 1e-3);
    EXPECT_NEAR(o.m.velocity_covariance[0], 1e-4, 1e-6);  // carried from the engine
    EXPECT_EQ(o.m.frame_id, mavlink::MAV_FRAME_LOCAL_FRD);
    EXPECT_EQ(o.m.reset_counter, 0);
    ++compared;
  }
  EXPECT_GE(compared, 60);
  // The engine's rate: one pose per 20 Hz frame, bar the odd dropped frame.
  const double span_s = ns_to_s(odo.back().t_pose_ns - odo[odo.size() - 40].t_pose_ns);
  const auto ps = r.service->pipeline_stats();
  std::printf("  [figure] VIO rate at the FC %.1f Hz (camera 20 Hz)\n", 39.0 / span_s);
  EXPECT_GE(39.0 / span_s, 15.0) << "captured " << ps.frames_captured << " estimated "
                                 << ps.frames_estimated << " dropped " << ps.frames_dropped
                                 << " outputs " << ps.outputs << " published " << ps.published
                                 << " latency max " << ps.latency.exposure_to_link_ms_max;
  const auto snap = r.service->build_snapshot(r.now());
  EXPECT_TRUE(contains(snap.available_estimators, "vio"));
  EXPECT_EQ(snap.vio_state, "converged");
  EXPECT_EQ(snap.vio_supported, std::optional<bool>(true));
  const auto h = r.service->health();
  EXPECT_EQ(h["vio"]["engineRunning"], true);
  EXPECT_LE(h["vio"]["poseAgeMs"].get<double>(), 200.0);
  EXPECT_TRUE(has_vio_event(h, "handshake") || has_vio_event(h, "running")) << h["vio"].dump();
}

TEST(ServiceVio, CrashedEngineRestartsWithinFiveSecondsAndResetCounterBumps) {
  Rig r({.engine_mode = "crash", .engine_n = 30});
  ASSERT_TRUE(r.service->start());
  const int64_t t_start = r.now();
  auto restarted = [&] {
    for (const auto& o : r.odometry()) {
      if (o.m.reset_counter >= 1) return true;
    }
    return false;
  };
  ASSERT_TRUE(wait_for(restarted, 25s));
  const auto odo = r.odometry();
  check_ages(odo);
  int64_t last_before = -1, first_after = -1;
  for (const auto& o : odo) {
    if (o.m.reset_counter == 0) last_before = o.t_rx_ns;
    if (o.m.reset_counter >= 1 && first_after < 0) first_after = o.t_rx_ns;
  }
  ASSERT_GT(last_before, 0);
  // Spawn → 30 frames (1.5 s) → crash; the restart waits for 5 s after the first spawn. The gap
  // the autopilot sees is therefore < 5 s; allow handshake and scheduling slack.
  EXPECT_LT(first_after - last_before, 6 * kNsPerSec);
  EXPECT_LT(first_after - t_start, 10 * kNsPerSec);
  std::printf("  [figure] crash: VIO gap at the FC %.2f s\n",
              static_cast<double>(first_after - last_before) / 1e9);
  // The VIO heartbeat said CRITICAL during the gap (1 s without output), and the snapshot saw the
  // failure in the events.
  bool critical = false;
  for (const auto& [t, st] : r.heartbeats(kVioComp)) {
    critical =
        critical || (t > last_before && t < first_after && st == mavlink::MAV_STATE_CRITICAL);
  }
  EXPECT_TRUE(critical);
  const auto h = r.service->health();
  EXPECT_TRUE(has_vio_event(h, "exit")) << h["vio"].dump();
  EXPECT_GE(h["vio"]["engineRestarts"].get<double>(), 1.0);
}

TEST(ServiceVio, HungEngineIsRestartedAfterTwoSecondsOfSilenceAndNoStalePoseIsSent) {
  Rig r({.engine_mode = "hang", .engine_n = 20});
  ASSERT_TRUE(r.service->start());
  ASSERT_TRUE(wait_for(
      [&] {
        const auto h = r.service->health();
        return h.contains("vio") && h["vio"]["engineRestarts"].is_number() &&
               h["vio"]["engineRestarts"].get<double>() >= 1.0;
      },
      25s));
  const auto odo = r.odometry();
  ASSERT_FALSE(odo.empty());
  check_ages(odo);
  // After the hang the engine said nothing; the service must not have replayed its last pose.
  const int64_t last_rx = odo.back().t_rx_ns;
  std::this_thread::sleep_for(1500ms);
  for (const auto& o : r.odometry()) {
    if (o.t_rx_ns > last_rx) {
      EXPECT_EQ(o.m.reset_counter, 1) << "only poses of the restarted engine may follow";
    }
  }
  const auto h = r.service->health();
  EXPECT_TRUE(has_vio_event(h, "silent")) << h["vio"].dump();
}

// Issue 12 §2, engine crash and hang through the service: from the engine's last pose, the
// pre-arm report and the VIO heartbeat must say so within 1 s (slack for loaded machines), no
// pose of the dead engine may follow, and the restarted engine brings the state back by itself
// with the reset counter bumped.
void engine_fault_reported_and_recovered(const std::string& mode) {
  Rig r({.engine_mode = mode, .engine_n = 40, .min_restart_interval_ns = 0});
  ASSERT_TRUE(r.service->start());
  // Converged first.
  ASSERT_TRUE(wait_for(
      [&] {
        const auto h = r.service->health();
        return h["vioState"] == "converged" && r.odometry().size() >= 20;
      },
      20s));
  // Watch until the engine has died (no pose for 0.3 s), then time the reactions from its last
  // pose on the wire.
  int64_t t_last = -1;
  ASSERT_TRUE(wait_for(
      [&] {
        const auto odo = r.odometry();
        if (odo.empty()) return false;
        t_last = odo.back().t_rx_ns;
        return r.now() - t_last > 300 * kNsPerMs;
      },
      20s));
  double t_prearm = -1, t_hb = -1;
  std::string why;
  wait_for(
      [&] {
        const int64_t now = r.now();
        if (t_prearm < 0) {
          // The sim gives VIO no sync measurement (pending), so armable is false throughout:
          // the check that must name the dead engine is the estimator's own (or liveness).
          const auto h = r.service->health();
          for (const auto& c : h["preArmReport"]["checks"]) {
            if (c["severity"] == "blocking" &&
                (c["id"] == "estimator_converged" || c["id"] == "companion_active")) {
              t_prearm = ns_to_s(now - t_last);
              why = c["id"].get<std::string>() + ": " + c["detail"].get<std::string>();
              break;
            }
          }
        }
        if (t_hb < 0) {
          for (const auto& [t, st] : r.heartbeats(kVioComp)) {
            if (t > t_last && st != mavlink::MAV_STATE_ACTIVE) {
              t_hb = ns_to_s(t - t_last);
              break;
            }
          }
        }
        return t_prearm >= 0 && t_hb >= 0;
      },
      10s);
  std::printf(
      "  [figure] engine %s: pre-arm blocked %.2f s after the last pose (%s), VIO "
      "heartbeat left ACTIVE after %.2f s\n",
      mode.c_str(), t_prearm, why.c_str(), t_hb);
  ASSERT_GE(t_prearm, 0) << "pre-arm never blocked on a dead engine";
  ASSERT_GE(t_hb, 0) << "the VIO heartbeat stayed ACTIVE with a dead engine";
  EXPECT_LT(t_prearm, 1.5);
  EXPECT_LT(t_hb, 1.5);
  // Recovery: the supervisor restarts the engine; poses resume with reset_counter 1.
  ASSERT_TRUE(wait_for(
      [&] {
        const auto h = r.service->health();
        // (The restarted engine misbehaves again after its 40 frames: counters only grow.)
        return h["vioState"] == "converged" && h["vioResetCounter"].is_number() &&
               h["vioResetCounter"].get<int>() >= 1 && r.odometry().back().m.reset_counter >= 1;
      },
      20s))
      << r.service->health().dump(2);
  std::printf("  [figure] engine %s: converged again %.2f s after the last pose\n", mode.c_str(),
              ns_to_s(r.now() - t_last));
  for (const auto& o : r.odometry()) {
    if (o.t_rx_ns > t_last) {
      EXPECT_GE(o.m.reset_counter, 1) << "a pose of the dead engine followed";
    }
  }
  check_ages(r.odometry());
}

TEST(ServiceVio, EngineCrashIsReportedWithinASecondAndRecovers) {
  engine_fault_reported_and_recovered("crash");
}

TEST(ServiceVio, EngineHangIsReportedWithinASecondAndRecovers) {
  engine_fault_reported_and_recovered("hang");
}

TEST(ServiceVio, GarbageFromTheEngineIsDroppedAndPosesKeepFlowing) {
  Rig r({.engine_mode = "garbage"});
  ASSERT_TRUE(r.service->start());
  ASSERT_TRUE(wait_for([&] { return r.odometry().size() >= 40; }, 20s));
  EXPECT_GE(check_ages(r.odometry()), 20);
  const auto h = r.service->health();
  EXPECT_EQ(h["vio"]["engineRestarts"].get<double>(), 0.0);
  EXPECT_EQ(h["vio"]["engineRunning"], true);
}

TEST(ServiceVio, WrongProtocolVersionIsRefusedAndTheServiceKeepsRunning) {
  Rig r({.engine_mode = "bad_version"});
  ASSERT_TRUE(r.service->start());
  ASSERT_TRUE(wait_for(
      [&] {
        const auto h = r.service->health();
        return has_vio_event(h, "version");
      },
      15s));
  EXPECT_TRUE(r.odometry().empty());
  const uint64_t before = r.service->pipeline_stats().frames_estimated;
  std::this_thread::sleep_for(500ms);
  EXPECT_GT(r.service->pipeline_stats().frames_estimated, before);  // the pipeline runs on
  const auto snap = r.service->build_snapshot(r.now());
  ASSERT_TRUE(snap.pre_arm_report);
  EXPECT_FALSE(snap.pre_arm_report->armable);
  EXPECT_NE(snap.vio_state, "converged");
}

TEST(ServiceVio, FloodOfStalePosesNeverReachesTheFc) {
  Rig r({.engine_mode = "flood"});
  ASSERT_TRUE(r.service->start());
  ASSERT_TRUE(wait_for([&] { return r.service->pipeline_stats().frames_estimated >= 40; }, 20s));
  EXPECT_TRUE(r.odometry().empty()) << "a pose stamped seconds ago was sent";
  // The estimator thread is not swamped: frames keep going through (whether the supervisor also
  // restarted the flooder depends on how the machine keeps up with it, so it is not asserted).
  const uint64_t before = r.service->pipeline_stats().frames_estimated;
  ASSERT_TRUE(
      wait_for([&] { return r.service->pipeline_stats().frames_estimated >= before + 5; }, 5s));
  const auto h = r.service->health();
  EXPECT_TRUE(h.contains("vio"));
  EXPECT_TRUE(r.odometry().empty());
}

TEST(ServiceVio, PlaceholderCalibrationOrMissingEngineKeepVioOutOfTheListAndBlockPreArm) {
  {
    Rig r({.camchain = false});
    ASSERT_TRUE(r.service->start());  // the service starts anyway, idle, with the reason
    const auto snap = r.service->build_snapshot(r.now());
    EXPECT_FALSE(contains(snap.available_estimators, "vio"));
    ASSERT_TRUE(snap.pre_arm_report);
    EXPECT_FALSE(snap.pre_arm_report->armable);
    bool intrinsics_blocking = false;
    for (const auto& c : snap.pre_arm_report->checks) {
      intrinsics_blocking = intrinsics_blocking || (c.id == "intrinsics_loaded" &&
                                                    c.severity == health::CheckSeverity::kBlocking);
    }
    EXPECT_TRUE(intrinsics_blocking);
    const auto h = r.service->health();
    EXPECT_NE(h["vio"]["error"].get<std::string>().find("placeholder"), std::string::npos);
    // A camchain upload makes it real: the engine starts and poses reach the FC.
    calibration::Camchain chain;
    chain.cameras.push_back({r.world->calibration(), "/cam0/image_raw", {}});
    auto text = calibration::write_camchain(chain);
    ASSERT_TRUE(text);
    ASSERT_TRUE(r.service->upload_camchain(*text));
    ASSERT_TRUE(wait_for([&] { return r.odometry().size() >= 10; }, 20s));
    EXPECT_TRUE(contains(r.service->build_snapshot(r.now()).available_estimators, "vio"));
  }
  {
    Rig r({.install_engine = false, .mode = Mode::kOpticalFlow});
    ASSERT_TRUE(r.service->start());
    const auto snap = r.service->build_snapshot(r.now());
    EXPECT_FALSE(contains(snap.available_estimators, "vio"));
    EXPECT_TRUE(contains(snap.available_estimators, "optical_flow"));
    EXPECT_EQ(snap.vio_supported, std::optional<bool>(false));
    auto refused = r.service->set_mode("vio");
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find("not installed"), std::string::npos)
        << refused.error().message;
  }
}

TEST(ServiceVio, HybridVioOnForwardFlowOnDownwardAndFlowSurvivesVioCrash) {
  // Respawned at once, as when the crash comes more than the restart interval after the spawn (a
  // slow first handshake): the supervisor goes from running to handshaking in one tick and the
  // VIO half never reports "failed", yet the banner must show through the gap.
  Rig r({.engine_mode = "crash",
         .engine_n = 40,
         .hybrid = true,
         .mode = Mode::kHybridOfPlusVio,
         .min_restart_interval_ns = 0});
  auto started = r.service->start();
  ASSERT_TRUE(started) << started.error().message;
  ASSERT_TRUE(wait_for([&] { return r.odometry().size() >= 10; }, 20s));
  // The crash under test is the one after these poses: count from the first engine's reset
  // counter on the wire, whatever an earlier failed spawn may have made it.
  const uint8_t reset0 = r.odometry().front().m.reset_counter;
  EXPECT_EQ(reset0, 0) << "the first engine did not come up at its first spawn";
  // Wait until the engine crashed and restarted (reset counter reset0 + 1 on the wire).
  auto restarted = [&] {
    for (const auto& o : r.odometry()) {
      if (o.m.reset_counter > reset0) return true;
    }
    return false;
  };
  bool saw_banner = false;
  ASSERT_TRUE(wait_for(
      [&] {
        const auto h = r.service->health();
        saw_banner = saw_banner || (h.contains("hybrid") && h["hybrid"]["vioDown"] == true &&
                                    h["hybrid"]["banner"].is_string());
        return restarted();
      },
      25s));
  EXPECT_TRUE(saw_banner);
  const auto odo = r.odometry();
  check_ages(odo);
  int64_t last_before = -1, first_after = -1;
  for (const auto& o : odo) {
    if (o.m.reset_counter == reset0) last_before = o.t_rx_ns;
    if (o.m.reset_counter > reset0 && first_after < 0) first_after = o.t_rx_ns;
  }
  ASSERT_GT(last_before, 0) << "no pose of the crashing engine reached the FC";
  ASSERT_GT(first_after, last_before) << "no pose of the restarted engine reached the FC";
  // Flow kept flowing on its own component, with non-zero quality, through the VIO gap.
  int flow_in_gap = 0;
  int good_quality = 0;
  for (const auto& rec : r.rig->fc().received()) {
    if (rec.frame.compid != kFlowComp) continue;
    if (const auto* f = std::get_if<mavlink::OpticalFlow>(&rec.msg)) {
      if (rec.t_rx_ns > last_before + 300 * kNsPerMs && rec.t_rx_ns < first_after) {
        ++flow_in_gap;
        if (f->quality > 0) ++good_quality;
      }
    }
  }
  std::printf("  [figure] hybrid: VIO gap %.2f s, %d OPTICAL_FLOW in it (%d with quality > 0)\n",
              static_cast<double>(first_after - last_before) / 1e9, flow_in_gap, good_quality);
  // The gap is the respawned engine's handshake (0.6 s here, seconds under a sanitizer): flow at
  // the downward camera's 20 Hz must fill at least half of it after the first 300 ms.
  const double window_s = static_cast<double>(first_after - last_before) / 1e9 - 0.3;
  ASSERT_GT(window_s, 0.15) << "the VIO gap is too short to judge the flow in it";
  EXPECT_GE(flow_in_gap, std::max(3, static_cast<int>(0.5 * 20.0 * window_s)));
  EXPECT_GE(good_quality, flow_in_gap / 2);
  // No ODOMETRY ever came from the flow component, nor flow from the VIO one.
  for (const auto& rec : r.rig->fc().received()) {
    if (rec.frame.compid == kFlowComp) {
      EXPECT_FALSE(std::holds_alternative<mavlink::Odometry>(rec.msg));
    }
    if (rec.frame.compid == kVioComp) {
      EXPECT_FALSE(std::holds_alternative<mavlink::OpticalFlow>(rec.msg));
    }
  }
  // VIO poses are the forward camera's frames' truth: the body pose, whichever camera.
  for (const auto& o : odo) {
    const Vec3 p = r.world->truth_at(o.t_pose_ns).T_world_body.translation();
    EXPECT_NEAR(o.m.x_m, p.x(), 0.02);
    EXPECT_NEAR(o.m.y_m, -p.y(), 0.02);
  }
  const auto snap = r.service->build_snapshot(r.now());
  EXPECT_EQ(snap.mode, "hybrid_of_plus_vio");
  EXPECT_TRUE(snap.flow_quality.has_value());
}

}  // namespace
}  // namespace vn::app
