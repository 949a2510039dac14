// The service on the simulator (issue 7 item 9): simulated camera, IMU and rangefinder twin, the
// HTTP API on a free loopback port, and the simulated ArduPilot FC on a real UDP link on
// 127.0.0.1. Waits are bounded (hang guards), never timing asserts on the CPU's speed; the only
// timing asserted is the ~1 s reaction to a dead rangefinder, with generous slack.

#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <thread>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "calibration/camchain.hpp"
#include "core/fs.hpp"
#include "mavlink/generated/messages.hpp"
#include "support/small_sim.hpp"

// Last: resolv.h (pulled in by httplib) defines _res, which Eigen uses as a parameter name.
#include <httplib.h>

namespace vn::app {
namespace {

using namespace std::chrono_literals;
constexpr uint8_t kFlowComp = 198;

// OpenCV's parallel_for_ runs on TBB's pool, whose synchronisation ThreadSanitizer cannot see
// (reports inside cv::ParallelLoopBodyLambdaWrapper). The simulator renders serially here.
const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);
  return true;
}();

std::filesystem::path temp_dir() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "vn_service_XXXXXX").string();
  char* made = ::mkdtemp(tmpl.data());
  return made ? std::filesystem::path(made) : std::filesystem::path();
}

// Polls `pred` every 20 ms until true or `limit` passes (a hang guard, not a timing assert).
template <class Pred>
bool wait_for(Pred pred, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(20ms);
  }
  return pred();
}

nlohmann::json get_health(int port) {
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/v1/health");
  if (!r || r->status != 200) return {};
  return nlohmann::json::parse(r->body, nullptr, false);
}

const nlohmann::json* find_check(const nlohmann::json& report, const std::string& id) {
  for (const auto& c : report["checks"]) {
    if (c["id"] == id) return &c;
  }
  return nullptr;
}

// Heartbeats from our flow component received at or after t_ns.
std::vector<uint8_t> flow_heartbeats_since(const mavlink::SimFc& fc, int64_t t_ns) {
  std::vector<uint8_t> out;
  for (const auto& r : fc.received()) {
    if (r.t_rx_ns < t_ns || r.frame.compid != kFlowComp) continue;
    if (const auto* hb = std::get_if<mavlink::Heartbeat>(&r.msg)) out.push_back(hb->system_status);
  }
  return out;
}

TEST(ServiceOnSimulator, FlowToSimulatedFcOverUdpThenRangefinderDies) {
  const Clock& clock = MonotonicClock::instance();
  const auto dir = temp_dir();
  ASSERT_FALSE(dir.empty());

  auto world = SimWorld::create(vn::testing::small_world_options());
  ASSERT_TRUE(world) << world.error().message;

  mavlink::SimFcOptions fo;
  fo.firmware = mavlink::Firmware::kArduPilot;
  auto rig = SimFcRig::start(fo, **world);
  ASSERT_TRUE(rig) << rig.error().message;

  const Config config = vn::testing::small_flow_config((*rig)->companion_url(), dir);
  Service service(vn::testing::sim_service_options(config, **world, "test-token"));
  ASSERT_TRUE(service.start());
  const int port = service.http_port();
  ASSERT_GT(port, 0);

  // Converged flow with a fresh rangefinder, seen through the API. The estimator's state can
  // turn converged a frame before an output carrying it is published (which is what the
  // heartbeat's companionState follows), so all three are waited for.
  nlohmann::json h;
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h.is_object() && h["estimatorState"] == "converged" &&
               h["preArmReport"]["armable"] == true && h["companionState"] == "active";
      },
      20s))
      << h.dump(2);
  EXPECT_EQ(h["mode"], "optical_flow");
  EXPECT_EQ(h["flowScaleSource"], "rangefinder");
  EXPECT_EQ(h["imuSource"], "sim");
  ASSERT_TRUE(h["imuRateHz"].is_number());
  EXPECT_NEAR(h["imuRateHz"].get<double>(), 200.0, 20.0);
  EXPECT_EQ(h["cameraIntrinsicsLoaded"], false);  // no camchain in the data dir yet
  EXPECT_EQ(h["companionState"], "active");
  EXPECT_EQ(h["detectedRangefinderDriver"], "sim");
  const auto avail = h["availableEstimators"].get<std::vector<std::string>>();
  EXPECT_NE(std::find(avail.begin(), avail.end(), "optical_flow"), avail.end());
  EXPECT_NE(std::find(avail.begin(), avail.end(), "off"), avail.end());
  EXPECT_EQ(std::find(avail.begin(), avail.end(), "vio"), avail.end());  // no engine in this build
  for (const char* id : {"companion_active", "flow_quality", "rangefinder"}) {
    const auto* c = find_check(h["preArmReport"], id);
    ASSERT_NE(c, nullptr) << id;
    EXPECT_EQ((*c)["severity"], "ok") << id;
  }
  EXPECT_TRUE(h["pipeline"]["latencyExposureToEstimateMs"].get<double>() > 0.0);
  ASSERT_TRUE(std::filesystem::exists(service.state_file_path()));
  {
    auto text = read_file(service.state_file_path());
    ASSERT_TRUE(text);
    auto j = nlohmann::json::parse(*text, nullptr, false);
    ASSERT_TRUE(j.is_object());
    EXPECT_TRUE(j.contains("preArmReport"));
  }

  // Two seconds of flow at the FC: rate and values against truth.
  const int64_t w0 = clock.now_ns();
  std::this_thread::sleep_for(2s);
  const int64_t w1 = clock.now_ns();
  const auto flows = (*rig)->fc().received();
  int n = 0;
  int compared = 0;
  double sq_err = 0.0;
  double max_h_err = 0.0;
  for (const auto& r : flows) {
    if (r.t_rx_ns < w0 || r.t_rx_ns >= w1 || r.frame.compid != kFlowComp) continue;
    const auto* f = std::get_if<mavlink::OpticalFlow>(&r.msg);
    if (!f) continue;
    ++n;
    if (n % 10 == 1) {
      std::printf(
          "OPTICAL_FLOW t_us=%llu rx=%lld q=%d dist=%.2f rate=(%.3f, %.3f)\n",
          static_cast<unsigned long long>(f->time_usec), static_cast<long long>(r.t_rx_ns / 1000),
          f->quality, static_cast<double>(f->ground_distance_m),
          static_cast<double>(f->flow_rate_x_rad_s), static_cast<double>(f->flow_rate_y_rad_s));
    }
    if (f->quality == 0 || f->ground_distance_m <= 0.0f) continue;
    // The sample time in local time (the FC clock runs offset from ours).
    // Until TIMESYNC converges (5 round trips at 1 Hz) the router sends local time as is.
    int64_t t_local = static_cast<int64_t>(f->time_usec) * 1000;
    if (std::llabs(t_local - r.t_rx_ns) > 500 * kNsPerMs) t_local -= (*rig)->clock_offset_ns();
    if (std::llabs(t_local - r.t_rx_ns) > 500 * kNsPerMs) continue;
    const auto truth = (*world)->truth_at(t_local);
    const Mat3 R = truth.T_world_body.linear();
    const Vec3 v_flu = R.transpose() * truth.v_world_m_s;
    const Vec3 w_flu = truth.omega_body_rad_s;
    // ArduPilot: body velocity = distance·(flow_rate − gyro) in FRD (DESIGN §6 signs).
    const double hgt = static_cast<double>(f->ground_distance_m);
    const double vx = hgt * (static_cast<double>(f->flow_rate_y_rad_s) + w_flu.y());
    const double vy = -hgt * (static_cast<double>(f->flow_rate_x_rad_s) - w_flu.x());
    sq_err += std::pow(vx - v_flu.x(), 2) + std::pow(vy - (-v_flu.y()), 2);
    max_h_err = std::max(max_h_err, std::abs(hgt * R(2, 2) - truth.height_m));
    ++compared;
  }
  const double rate = n / ns_to_s(w1 - w0);
  EXPECT_GE(rate, 10.0) << n << " OPTICAL_FLOW in the window";
  EXPECT_LE(rate, 21.0) << "ArduPilot takes at most ~22 Hz";
  ASSERT_GE(compared, 10);
  const double rms = std::sqrt(sq_err / compared);
  EXPECT_LT(rms, 0.25) << "velocity implied by the FC's flow messages vs truth [m/s]";
  EXPECT_LT(max_h_err, 0.15) << "ground distance vs true height [m]";
  EXPECT_FALSE((*rig)->fc().received_of<mavlink::DistanceSensor>().empty());
  {
    const auto hbs = flow_heartbeats_since((*rig)->fc(), w0);
    ASSERT_FALSE(hbs.empty());
    EXPECT_EQ(hbs.back(), mavlink::MAV_STATE_ACTIVE);
  }

  // An impossible mode is refused with the reason and the running one kept.
  {
    auto refused = service.set_mode("vio");
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find("vio"), std::string::npos) << refused.error().message;
    httplib::Client c("127.0.0.1", port);
    httplib::Headers auth{{"Authorization", "Bearer test-token"}};
    auto r = c.Post("/api/v1/mode", auth, R"({"mode":"bogus"})", "application/json");
    ASSERT_TRUE(r);
    EXPECT_GE(r->status, 400);
    EXPECT_EQ(service.running_mode(), Mode::kOpticalFlow);
  }

  // Camchain upload through the API: a bad one is refused and nothing saved, a good one is
  // persisted and flips cameraIntrinsicsLoaded, and its timeshift reaches the estimator's params.
  {
    httplib::Client c("127.0.0.1", port);
    httplib::Headers auth{{"Authorization", "Bearer test-token"}};
    auto bad = c.Put("/api/v1/calibration/camchain", auth, "cam0: {camera_model: pinhole}\n",
                     "application/yaml");
    ASSERT_TRUE(bad);
    EXPECT_GE(bad->status, 400);
    EXPECT_FALSE(std::filesystem::exists(service.camchain_path()));
    calibration::Camchain chain;
    calibration::CamchainCamera cam;
    cam.calibration = (*world)->calibration();
    cam.calibration.timeshift_cam_imu_s = 0.004;
    chain.cameras.push_back(cam);
    auto text = calibration::write_camchain(chain);
    ASSERT_TRUE(text) << text.error().message;
    auto good = c.Put("/api/v1/calibration/camchain", auth, *text, "application/yaml");
    ASSERT_TRUE(good);
    EXPECT_EQ(good->status, 200) << good->body;
    EXPECT_TRUE(std::filesystem::exists(service.camchain_path()));
    EXPECT_FALSE(service.calibration().placeholder);
    EXPECT_NEAR(service.calibration().timeshift_cam_imu_s, 0.004, 1e-9);
    EXPECT_TRUE(wait_for([&] { return get_health(port)["cameraIntrinsicsLoaded"] == true; }, 5s));
    auto bad2 = c.Put("/api/v1/calibration/camchain", auth, "not: [yaml", "application/yaml");
    ASSERT_TRUE(bad2);
    EXPECT_GE(bad2->status, 400);
    auto kept = read_file(service.camchain_path());
    ASSERT_TRUE(kept);
    EXPECT_EQ(*kept, *text);
  }
  // The swap restarted the estimator; let it converge again before unplugging the rangefinder.
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h["estimatorState"] == "converged" && h["preArmReport"]["armable"] == true;
      },
      20s))
      << h.dump(2);
  ASSERT_TRUE(wait_for(
      [&] {
        const auto hbs = flow_heartbeats_since((*rig)->fc(), clock.now_ns() - 1100 * kNsPerMs);
        return !hbs.empty() && hbs.back() == mavlink::MAV_STATE_ACTIVE;
      },
      5s));

  // Unplug the rangefinder: the snapshot, the pre-arm report and the heartbeat follow.
  auto* range = (*world)->rangefinder();
  ASSERT_NE(range, nullptr);
  const int64_t t_kill = clock.now_ns();
  range->set_failing(true);
  int64_t t_api = -1;
  int64_t t_hb = -1;
  nlohmann::json after;
  wait_for(
      [&] {
        const int64_t now = clock.now_ns();
        if (t_api < 0) {
          auto j = get_health(port);
          const auto* rc = j.is_object() ? find_check(j["preArmReport"], "rangefinder") : nullptr;
          if (rc && (*rc)["severity"] == "blocking" && j["preArmReport"]["armable"] == false) {
            t_api = now;
            after = j;
          }
        }
        if (t_hb < 0) {
          const auto hbs = flow_heartbeats_since((*rig)->fc(), t_kill);
          if (std::any_of(hbs.begin(), hbs.end(),
                          [](uint8_t s) { return s != mavlink::MAV_STATE_ACTIVE; }))
            t_hb = now;
        }
        return t_api >= 0 && t_hb >= 0;
      },
      8s);
  ASSERT_GE(t_api, 0) << "pre-arm never blocked on the dead rangefinder";
  ASSERT_GE(t_hb, 0) << "heartbeat status never changed";
  const double api_s = ns_to_s(t_api - t_kill);
  const double hb_s = ns_to_s(t_hb - t_kill);
  std::printf(
      "rangefinder unplugged: API pre-arm blocked after %.2f s, heartbeat changed after %.2f s\n",
      api_s, hb_s);
  // API: the driver's 3 failed reads (built at request time). Heartbeat: flip, then STANDBY or
  // 0.5 s degraded → CRITICAL, sent on change. Slack for loaded CI machines.
  EXPECT_LT(api_s, 2.5);
  EXPECT_LT(hb_s, 3.5);
  // The API answers from live state, so pre-arm can block before the auto-flip's estimator has
  // produced its first output: wait for that, then check what it says.
  EXPECT_TRUE(wait_for(
      [&] {
        after = get_health(port);
        return after["mode"] == "optical_flow_degraded" && !after["flowScaleSource"].is_null();
      },
      5s));
  EXPECT_EQ(after["mode"], "optical_flow_degraded");  // auto-flip, live
  EXPECT_NE(after["flowScaleSource"], "rangefinder");

  // Live reconfigure without restart: off, then stop sends FLIGHT_TERMINATION.
  ASSERT_TRUE(service.set_mode("off"));
  EXPECT_TRUE(wait_for([&] { return service.running_mode() == Mode::kOff; }, 5s));
  EXPECT_GE(service.pipeline_stats().estimator_swaps, 2u);
  const int64_t t_stop = clock.now_ns();
  service.stop();
  EXPECT_TRUE(wait_for(
      [&] {
        const auto hbs = flow_heartbeats_since((*rig)->fc(), t_stop);
        return !hbs.empty() && hbs.back() == mavlink::MAV_STATE_FLIGHT_TERMINATION;
      },
      3s));
  (*rig)->stop();
  std::filesystem::remove_all(dir);
}

TEST(ServiceOnSimulator, InvalidConfigRefusedAndOldKept) {
  const auto dir = temp_dir();
  SimWorldOptions wo;
  wo.sim.duration_s = 30.0;
  wo.sim.camera.width = 160;
  wo.sim.camera.height = 120;
  wo.sim.camera.fx = wo.sim.camera.fy = 100.0;
  wo.sim.camera.cx = 79.5;
  wo.sim.camera.cy = 59.5;
  wo.sim.imu_rate_hz = 200.0;
  auto world = SimWorld::create(wo);
  ASSERT_TRUE(world);
  auto rig = SimFcRig::start(mavlink::SimFcOptions{}, **world);
  ASSERT_TRUE(rig);
  Config config;
  config.mode = Mode::kOpticalFlow;
  config.mavlink.url = (*rig)->companion_url();
  config.camera.width = 160;
  config.camera.height = 120;
  config.data_dir = dir.string();
  const auto cfg_path = dir / "vision-nav.yaml";
  ASSERT_TRUE(write_file_atomic(cfg_path, to_yaml(config)));
  ServiceOptions so;
  so.config_path = cfg_path;
  so.sources = (*world)->sources_factory();
  so.skip_profile_gate = true;
  so.http = false;
  so.sd_notify = false;
  Service service(so);
  ASSERT_TRUE(service.start());
  // iNav cannot take VIO: refused naming the field, old config kept.
  Config bad = config;
  bad.firmware = Firmware::kInav;
  bad.mode = Mode::kVio;
  auto r = service.apply_config(bad);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("old config kept"), std::string::npos) << r.error().message;
  EXPECT_NE(service.config_yaml().find("optical_flow"), std::string::npos);
  // A broken file on SIGHUP-reload is refused too; a good one swaps the estimator live.
  ASSERT_TRUE(write_file_atomic(cfg_path, "mode: [broken\n"));
  EXPECT_FALSE(service.reload());
  EXPECT_EQ(service.running_mode(), Mode::kOpticalFlow);
  Config degraded = config;
  degraded.mode = Mode::kOpticalFlowDegraded;
  ASSERT_TRUE(write_file_atomic(cfg_path, to_yaml(degraded)));
  ASSERT_TRUE(service.reload());
  EXPECT_TRUE(wait_for([&] { return service.running_mode() == Mode::kOpticalFlowDegraded; }, 5s));
  service.stop();
  (*rig)->stop();
  std::filesystem::remove_all(dir);
}

TEST(ServiceOnSimulator, FcRelayedRangefinderScalesFlowAndItsSilenceFlipsToDegraded) {
  const Clock& clock = MonotonicClock::instance();
  const auto dir = temp_dir();
  ASSERT_FALSE(dir.empty());
  SimWorldOptions wo = vn::testing::small_world_options();
  wo.rangefinder = false;  // the companion has none: the FC's DISTANCE_SENSOR is the only one
  auto world = SimWorld::create(wo);
  ASSERT_TRUE(world) << world.error().message;
  mavlink::SimFcOptions fo;
  fo.firmware = mavlink::Firmware::kArduPilot;
  fo.distance_sensor_rate_hz = 20.0;
  auto rig = SimFcRig::start(fo, **world);
  ASSERT_TRUE(rig) << rig.error().message;

  Config config = vn::testing::small_flow_config((*rig)->companion_url(), dir);
  config.rangefinder.topology = RangefinderTopology::kFc;
  config.rangefinder.driver = RangefinderDriver::kRelay;
  Service service(vn::testing::sim_service_options(config, **world, "test-token"));
  ASSERT_TRUE(service.start());
  const int port = service.http_port();

  nlohmann::json h;
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h.is_object() && h["estimatorState"] == "converged" &&
               h["flowScaleSource"] == "rangefinder";
      },
      20s))
      << h.dump(2);
  EXPECT_EQ(h["mode"], "optical_flow");
  const auto* rc = find_check(h["preArmReport"], "rangefinder");
  ASSERT_NE(rc, nullptr);
  EXPECT_EQ((*rc)["severity"], "ok");
  ASSERT_TRUE(h["flowDistanceM"].is_number());
  const double truth_h = (*world)->truth_at(clock.now_ns()).height_m;
  EXPECT_NEAR(h["flowDistanceM"].get<double>(), truth_h, 0.3);
  // The FC's own reading is not sent back to it.
  for (const auto& r : (*rig)->fc().received()) {
    EXPECT_FALSE(std::holds_alternative<mavlink::DistanceSensor>(r.msg))
        << "echoed DISTANCE_SENSOR from component " << int{r.frame.compid};
  }

  // The FC's rangefinder goes silent: optical_flow runs degraded, and comes back with it.
  (*rig)->fc().set_distance_sensor(false);
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h.is_object() && h["mode"] == "optical_flow_degraded";
      },
      10s))
      << h.dump(2);
  (*rig)->fc().set_distance_sensor(true);
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h.is_object() && h["mode"] == "optical_flow";
      },
      10s))
      << h.dump(2);
  service.stop();
  std::filesystem::remove_all(dir);
}

// The "SITL": a simulated FC flying a figure-eight, which sends its true state only when asked
// (ArduPilot SIM_STATE, PX4 HIL_STATE_QUATERNION); vision-nav renders along it and flies on it.
void fly_on_the_fcs_true_state(Firmware firmware) {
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
  auto sitl_world = SimWorld::create(wo);
  ASSERT_TRUE(sitl_world) << sitl_world.error().message;
  mavlink::SimFcOptions fo;
  fo.firmware = firmware;
  fo.imu_rate_hz = 200.0;
  auto sitl = SimFcRig::start(fo, **sitl_world);
  ASSERT_TRUE(sitl) << sitl.error().message;

  // vision-nav sim --truth-from-fc --mavlink <sitl>: renders along what the FC reports.
  SimServiceRunOptions o;
  o.world.sim = wo.sim;
  o.world.sim.duration_s = 12.0;  // TIMESYNC needs ~5 s before the FC's RAW_IMU is usable
  o.truth_from_fc = true;
  o.mavlink_url = (*sitl)->companion_url();
  o.http_port = 0;
  o.data_dir = temp_dir();
  o.config.mode = Mode::kOpticalFlow;
  o.config.firmware = firmware;
  SimServiceCallbacks cb;
  cb.status = [](const SimStatus& st) { std::printf("%s\n", format_status(st).c_str()); };
  auto summary = run_sim_service(o, cb);
  (*sitl)->stop();
  if (summary) std::printf("%s\n", format_summary(*summary).c_str());
  ASSERT_TRUE(summary) << summary.error().message;
  std::printf("truth-from-fc: %lld valid flow outputs, velocity RMS %.4f m/s vs the FC's state\n",
              static_cast<long long>(summary->valid_flow_outputs),
              summary->velocity_rms_m_s.value_or(-1.0));
  // It asked for the true state with MAV_CMD_SET_MESSAGE_INTERVAL, and flew on it.
  const uint32_t truth_id =
      firmware == Firmware::kPx4 ? mavlink::HilStateQuaternion::kId : mavlink::SimState::kId;
  bool asked = false;
  for (const auto& [frame, cmd] : (*sitl)->fc().received_of<mavlink::CommandLong>()) {
    asked = asked || (cmd.command == 511 && static_cast<uint32_t>(cmd.param1) == truth_id);
  }
  EXPECT_TRUE(asked);
  EXPECT_GT((*sitl)->fc().true_state_rate_hz(), 0.0);  // accepted: its truth stream flowed
  EXPECT_GT(summary->valid_flow_outputs, 40);
  ASSERT_TRUE(summary->velocity_rms_m_s.has_value());
  // Against the autopilot's own velocity (the figure-eight peaks at 0.8 m/s). Measured 0.10 m/s:
  // the FC's RAW_IMU (1 mrad/s steps, TIMESYNC-mapped) and pose latency cost accuracy against
  // the built-in trajectory's 0.008 m/s; a wrong axis or sign would give ~0.8 m/s.
  EXPECT_LT(*summary->velocity_rms_m_s, 0.25);
  // And the FC got the flow.
  int flows = 0;
  for (const auto& r : (*sitl)->fc().received()) {
    flows += std::holds_alternative<mavlink::OpticalFlow>(r.msg) ||
                     std::holds_alternative<mavlink::OpticalFlowRad>(r.msg)
                 ? 1
                 : 0;
  }
  std::printf("truth-from-fc: %d OPTICAL_FLOW at the FC of %lld outputs\n", flows,
              static_cast<long long>(summary->outputs));
  // Each frame waits (bounded) for the FC's RAW_IMU to cover it, and the estimator does not hold
  // frames for an IMU that is not streaming yet (before TIMESYNC converges): so nearly every
  // output reaches the FC inside its window. Measured 219 of 221; before the fix 11 of 214 (the
  // rest refused stale_sample, one or two frame periods late).
  EXPECT_GE(flows, summary->outputs * 9 / 10);
  std::filesystem::remove_all(o.data_dir);
}

TEST(ServiceOnSimulator, TruthFromFcRendersAlongArduPilotsSimState) {
  fly_on_the_fcs_true_state(Firmware::kArduPilot);
}

TEST(ServiceOnSimulator, TruthFromFcRendersAlongPx4sGroundTruthStream) {
  fly_on_the_fcs_true_state(Firmware::kPx4);
}

}  // namespace
}  // namespace vn::app
