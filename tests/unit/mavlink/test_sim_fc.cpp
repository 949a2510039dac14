// End to end over real loopback UDP: the companion's Router on udp://127.0.0.1:P, the simulated
// FC on udpin://127.0.0.1:P. Both run their links' I/O threads; this thread drives time.

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numbers>
#include <thread>

#include "mavlink/link.hpp"
#include "mavlink/params.hpp"
#include "mavlink/router.hpp"
#include "mavlink/sim_fc.hpp"

namespace vn::mavlink {
namespace {

uint16_t free_udp_port() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

struct Rig {
  const Clock& clock = MonotonicClock::instance();
  std::unique_ptr<Link> fc_link;
  std::unique_ptr<Link> companion_link;
  std::unique_ptr<SimFc> fc;
  std::unique_ptr<Router> router;

  Rig(const SimFcOptions& fc_opts, RouterOptions router_opts, SimFc::TruthFn truth) {
    const uint16_t port = free_udp_port();
    fc_link = std::move(*make_link(*parse_link_url(fmt::format("udpin://127.0.0.1:{}", port))));
    companion_link =
        std::move(*make_link(*parse_link_url(fmt::format("udp://127.0.0.1:{}", port))));
    fc = std::make_unique<SimFc>(fc_opts, std::move(truth),
                                 [this](std::span<const uint8_t> b) { return fc_link->send(b); });
    router = std::make_unique<Router>(
        router_opts, [this](std::span<const uint8_t> b) { return companion_link->send(b); });
    fc_link->set_receive_handler(
        [this](std::span<const uint8_t> b) { fc->on_bytes(b, clock.now_ns()); });
    companion_link->set_receive_handler(
        [this](std::span<const uint8_t> b) { router->on_bytes(b, clock.now_ns()); });
  }
  void start() {
    fc_link->start();
    companion_link->start();
  }
  ~Rig() {
    companion_link->stop();
    fc_link->stop();
  }
};

TEST(SimFcEndToEnd, TelemetryInTimesyncAlignedFlowOutOverUdp) {
  SimFcTruth truth;
  truth.p_world_m = {1.0, 2.0, 2.0};
  truth.q_world_body = Quat(Eigen::AngleAxisd(std::numbers::pi / 6, Vec3::UnitZ()));
  truth.gyro_body_rad_s = {0.1, 0.0, 0.0};
  SimFcOptions fo;
  fo.clock_offset_ns = 7 * kNsPerSec;
  RouterOptions ro;
  ro.timesync_interval_ns = 20 * kNsPerMs;  // converge quickly in a test
  Rig rig(fo, ro, [&](int64_t) { return std::optional<SimFcTruth>(truth); });
  std::atomic<int> imu_count{0};
  std::atomic<int64_t> last_imu_zacc{0};
  std::mutex m;
  std::optional<Attitude> attitude;
  std::optional<RxMeta> imu_meta;
  rig.router->subscribe<RawImu>([&](const RawImu& r, const RxMeta& meta) {
    ++imu_count;
    last_imu_zacc = r.zacc;
    std::lock_guard<std::mutex> lock(m);
    imu_meta = meta;
  });
  rig.router->subscribe<Attitude>([&](const Attitude& a, const RxMeta&) {
    std::lock_guard<std::mutex> lock(m);
    attitude = a;
  });
  rig.start();

  int flows_sent = 0;
  std::vector<int64_t> sent_t;
  for (int i = 0; i < 3000; ++i) {  // hang guard (~30 s), normally a fraction of a second
    const int64_t now = rig.clock.now_ns();
    rig.fc->step(now);
    rig.router->tick(now);
    if (rig.router->time_map().valid && i % 5 == 0) {
      EstimatorOutput out;
      out.t_ns = now;
      out.output_mode = OutputMode::kOpticalFlow;
      out.state = EstimatorState::kConverged;
      FlowOutput f;
      f.integration_time_us = 50'000;
      f.flow_rate_x = 0.25 + 0.01 * flows_sent;
      f.flow_rate_y = -0.5;
      f.flow_quality = 200;
      f.flow_scale_source = ScaleSourceKind::kBaro;
      out.flow = f;
      if (rig.router->publish(out, nullptr, now) == Refusal::kNone) {
        sent_t.push_back(now);
        ++flows_sent;
      }
    }
    // A heartbeat sent before the link opened can be dropped as stale on a loaded machine; the
    // next one comes a second later, so wait for one rather than assume the first arrived.
    const auto hbs = rig.fc->received_of<Heartbeat>();
    const bool hb_seen =
        std::any_of(hbs.begin(), hbs.end(), [](const auto& p) { return p.first.compid == 198; });
    if (flows_sent >= 5 && rig.fc->received_of<OpticalFlow>().size() >= 5 && imu_count > 5 &&
        hb_seen)
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(rig.router->time_map().valid);
  // Loopback round trips are ≤ 20 ms (larger ones are rejected), so the offset is within 10 ms.
  EXPECT_NEAR(static_cast<double>(rig.router->time_map().offset_ns), 7e9, 10e6);
  const auto flows = rig.fc->received_of<OpticalFlow>();
  ASSERT_GE(flows.size(), 5u);
  // Match each received sample to the one published (a loaded machine may drop a stale frame
  // from a queue; what arrives must still be exact).
  for (const auto& [frame, of] : flows) {
    EXPECT_EQ(frame.compid, 198);
    EXPECT_EQ(frame.sysid, 1);
    const auto k =
        static_cast<size_t>(std::lround((static_cast<double>(of.flow_rate_x_rad_s) - 0.25) / 0.01));
    ASSERT_LT(k, sent_t.size());
    EXPECT_NEAR(static_cast<double>(of.flow_rate_x_rad_s), 0.25 + 0.01 * static_cast<double>(k),
                1e-6);
    EXPECT_FLOAT_EQ(of.flow_rate_y_rad_s, -0.5f);
    // Stamped with our clock at the measurement, exactly: ArduPilot maps it itself (jitter
    // correction), so no TIMESYNC offset is applied even though one has converged (+7 s).
    EXPECT_EQ(of.time_usec, static_cast<uint64_t>(sent_t[k] / kNsPerUs));
  }
  bool hb_from_flow = false;
  for (const auto& [f, hb] : rig.fc->received_of<Heartbeat>()) {
    if (f.compid == 198 && hb.autopilot == MAV_AUTOPILOT_INVALID) hb_from_flow = true;
  }
  EXPECT_TRUE(hb_from_flow);
  EXPECT_EQ(last_imu_zacc.load(), -1000);  // at rest: −1 g on FRD z
  std::lock_guard<std::mutex> lock(m);
  ASSERT_TRUE(attitude.has_value());
  EXPECT_NEAR(attitude->yaw_rad, -std::numbers::pi / 6, 1e-6);  // z-up +30° is FRD −30°
  EXPECT_NEAR(attitude->rollspeed_rad_s, 0.1, 1e-6);
  ASSERT_TRUE(imu_meta.has_value());
  ASSERT_TRUE(imu_meta->t_sample_ns.has_value());
  // The IMU stamp maps back to local time shortly before arrival.
  // (mapping error ≤ 10 ms; queueing on a loaded machine can delay arrival, never advance it)
  EXPECT_LE(*imu_meta->t_sample_ns, imu_meta->t_rx_ns + 10 * kNsPerMs);
  EXPECT_GE(*imu_meta->t_sample_ns, imu_meta->t_rx_ns - 500 * kNsPerMs);
}

TEST(SimFcEndToEnd, FcSetupOverTheLinkWritesAndReadsBack) {
  SimFcOptions fo;
  fo.firmware = Firmware::kArduPilot;
  RouterOptions ro;
  Rig rig(fo, ro, nullptr);
  rig.fc->set_param("FLOW_TYPE", 0, MAV_PARAM_TYPE_INT8);
  rig.fc->set_param("EK3_SRC1_VELXY", 3, MAV_PARAM_TYPE_INT8);
  rig.fc->set_param("EK3_SRC1_POSXY", 3, MAV_PARAM_TYPE_INT8);
  rig.fc->set_param("EK3_SRC1_POSZ", 1, MAV_PARAM_TYPE_INT8);
  // The ParamClient's messages go out through the router's link (component 198 header is fine).
  uint8_t seq = 0;
  ParamClient client({.firmware = Firmware::kArduPilot, .timeout_ns = 500 * kNsPerMs},
                     [&](const Message& msg) {
                       rig.companion_link->send(encode(msg, {seq++, 1, 198}));
                     });
  rig.router->subscribe<ParamValue>(
      [&](const ParamValue& pv, const RxMeta&) { client.on_param_value(pv); });
  rig.start();
  // udpin learns its peer from the first datagram: say hello first.
  rig.router->tick(rig.clock.now_ns());
  FcSetupOptions so;
  so.firmware = Firmware::kArduPilot;
  so.mode = "optical_flow";
  so.companion_rangefinder = false;
  auto plan = plan_fc_setup(client, so);
  ASSERT_TRUE(plan) << plan.error().describe();
  auto applied = apply_fc_setup(client, *plan);
  ASSERT_TRUE(applied) << applied.error().describe();
  EXPECT_EQ(applied->size(), 3u);
  EXPECT_EQ(rig.fc->param("FLOW_TYPE"), 5.0);
  EXPECT_EQ(rig.fc->param("EK3_SRC1_VELXY"), 5.0);
  EXPECT_EQ(rig.fc->param("EK3_SRC1_POSXY"), 0.0);
  EXPECT_EQ(rig.fc->param("EK3_SRC1_POSZ"), 1.0);
  // The client dies before the rig: stop the I/O threads that call into it first.
  rig.companion_link->stop();
  rig.fc_link->stop();
}

}  // namespace
}  // namespace vn::mavlink
