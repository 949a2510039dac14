// Fault injection on the simulator: the companion rangefinder fails and comes back. While it is
// dead the FC gets no DISTANCE_SENSOR from us and no flow scaled by it, the API's pre-arm report
// and the heartbeat say so; when it returns the service recovers by itself (mode, scale source,
// pre-arm, heartbeat). Waits are hang guards; the reaction times are printed and bounded with the
// same slack as tests/integration/test_service.cpp for loaded CI machines.

#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <thread>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "mavlink/generated/messages.hpp"
#include "support/small_sim.hpp"

// Last: resolv.h (pulled in by httplib) defines _res, which Eigen uses as a parameter name.
#include <httplib.h>

namespace vn::app {
namespace {

using namespace std::chrono_literals;
constexpr uint8_t kFlowComp = 198;

// TBB's pool is invisible to ThreadSanitizer: render serially.
const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);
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

nlohmann::json get_health(int port) {
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/v1/health");
  if (!r || r->status != 200) return {};
  return nlohmann::json::parse(r->body, nullptr, false);
}

std::string check_severity(const nlohmann::json& h, const std::string& id) {
  if (!h.is_object() || !h["preArmReport"].is_object()) return "";
  for (const auto& c : h["preArmReport"]["checks"]) {
    if (c["id"] == id) return c["severity"].get<std::string>();
  }
  return "";
}

std::vector<uint8_t> flow_heartbeats_since(const mavlink::SimFc& fc, int64_t t_ns) {
  std::vector<uint8_t> out;
  for (const auto& r : fc.received()) {
    if (r.t_rx_ns < t_ns || r.frame.compid != kFlowComp) continue;
    if (const auto* hb = std::get_if<mavlink::Heartbeat>(&r.msg)) out.push_back(hb->system_status);
  }
  return out;
}

TEST(FaultInjection, CompanionRangefinderDiesAndComesBack) {
  const Clock& clock = MonotonicClock::instance();
  std::string tmpl = (std::filesystem::temp_directory_path() / "vn_faults_XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const std::filesystem::path dir = tmpl;

  auto world = SimWorld::create(vn::testing::small_world_options(90.0));
  ASSERT_TRUE(world) << world.error().message;
  mavlink::SimFcOptions fo;
  fo.firmware = mavlink::Firmware::kArduPilot;
  auto rig = SimFcRig::start(fo, **world);
  ASSERT_TRUE(rig) << rig.error().message;

  const Config config = vn::testing::small_flow_config((*rig)->companion_url(), dir);
  Service service(vn::testing::sim_service_options(config, **world));
  ASSERT_TRUE(service.start());
  const int port = service.http_port();

  nlohmann::json h;
  const auto healthy = [&] {
    h = get_health(port);
    return h.is_object() && h["mode"] == "optical_flow" && h["flowScaleSource"] == "rangefinder" &&
           h["preArmReport"]["armable"] == true && check_severity(h, "rangefinder") == "ok";
  };
  ASSERT_TRUE(wait_for(healthy, 30s)) << h.dump(2);
  ASSERT_TRUE(wait_for(
      [&] {
        const auto hbs = flow_heartbeats_since((*rig)->fc(), clock.now_ns() - 1100 * kNsPerMs);
        return !hbs.empty() && hbs.back() == mavlink::MAV_STATE_ACTIVE;
      },
      5s));

  // Fault: the sensor stops answering.
  auto* range = (*world)->rangefinder();
  ASSERT_NE(range, nullptr);
  const int64_t t_kill = clock.now_ns();
  range->set_failing(true);
  int64_t t_api = -1;
  int64_t t_hb = -1;
  wait_for(
      [&] {
        const int64_t now = clock.now_ns();
        if (t_api < 0) {
          const auto j = get_health(port);
          if (check_severity(j, "rangefinder") == "blocking" &&
              j["preArmReport"]["armable"] == false)
            t_api = now;
        }
        if (t_hb < 0) {
          const auto hbs = flow_heartbeats_since((*rig)->fc(), t_kill);
          if (std::any_of(hbs.begin(), hbs.end(),
                          [](uint8_t s) { return s != mavlink::MAV_STATE_ACTIVE; }))
            t_hb = now;
        }
        return t_api >= 0 && t_hb >= 0;
      },
      10s);
  ASSERT_GE(t_api, 0) << "pre-arm never blocked on the dead rangefinder";
  ASSERT_GE(t_hb, 0) << "heartbeat never left ACTIVE";
  std::printf("rangefinder dead: pre-arm blocked after %.2f s, heartbeat changed after %.2f s\n",
              ns_to_s(t_api - t_kill), ns_to_s(t_hb - t_kill));
  EXPECT_LT(ns_to_s(t_api - t_kill), 2.5);
  EXPECT_LT(ns_to_s(t_hb - t_kill), 3.5);

  // While dead: after a staleness window, nothing we send claims a distance from it.
  std::this_thread::sleep_for(1500ms);
  const int64_t t_dead0 = t_kill + 500 * kNsPerMs;
  const int64_t t_dead1 = clock.now_ns();
  int dead_flows = 0;
  for (const auto& r : (*rig)->fc().received()) {
    if (r.t_rx_ns < t_dead0 || r.t_rx_ns > t_dead1 || r.frame.compid != kFlowComp) continue;
    EXPECT_EQ(std::get_if<mavlink::DistanceSensor>(&r.msg), nullptr)
        << "DISTANCE_SENSOR sent " << ns_to_s(r.t_rx_ns - t_kill) << " s after the sensor died";
    if (const auto* f = std::get_if<mavlink::OpticalFlow>(&r.msg)) {
      ++dead_flows;
      EXPECT_LE(f->ground_distance_m, 0.0f) << "flow carries a distance from a dead sensor";
    }
  }
  std::printf("OPTICAL_FLOW while the rangefinder was dead: %d\n", dead_flows);

  // Recovery: the sensor answers again and the service comes back by itself.
  const int64_t t_back = clock.now_ns();
  range->set_failing(false);
  const bool recovered = wait_for(healthy, 15s);
  EXPECT_TRUE(recovered) << "no recovery after the rangefinder came back: " << h.dump(2);
  if (recovered) std::printf("recovered after %.2f s\n", ns_to_s(clock.now_ns() - t_back));
  // ACTIVE also needs the flow quality over its gate for 0.5 s, which the simulated texture (and
  // a sanitizer build's dropped frames) can hold off for seconds: a generous hang guard.
  EXPECT_TRUE(wait_for(
      [&] {
        const auto hbs = flow_heartbeats_since((*rig)->fc(), clock.now_ns() - 1100 * kNsPerMs);
        return !hbs.empty() && hbs.back() == mavlink::MAV_STATE_ACTIVE;
      },
      30s))
      << "heartbeat not ACTIVE again";
  EXPECT_TRUE(wait_for(
      [&] {
        for (const auto& r : (*rig)->fc().received()) {
          if (r.t_rx_ns > t_back && std::get_if<mavlink::DistanceSensor>(&r.msg)) return true;
        }
        return false;
      },
      5s))
      << "DISTANCE_SENSOR did not resume";

  service.stop();
  (*rig)->stop();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vn::app
