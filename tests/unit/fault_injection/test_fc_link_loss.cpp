// Fault injection on the simulator: the FC link drops (a UDP proxy between the service and the
// simulated FC discards every datagram both ways for 3 s) and comes back. The service stays up
// and keeps its mode; when the link returns the FC gets flow and ACTIVE heartbeats again without
// being handed anything stale (every OPTICAL_FLOW after the return is stamped within 300 ms of
// its arrival).

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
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

// Forwards UDP between the service (which sends to port()) and the FC at fc_port; drops every
// datagram while `cut` is set.
class LossyProxy {
 public:
  explicit LossyProxy(uint16_t fc_port) {
    front_ = bound_socket();
    back_ = bound_socket();
    fc_.sin_family = AF_INET;
    fc_.sin_port = htons(fc_port);
    fc_.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    thread_ = std::thread([this] { loop(); });
  }
  ~LossyProxy() {
    stop_ = true;
    thread_.join();
    ::close(front_);
    ::close(back_);
  }
  [[nodiscard]] uint16_t port() const {
    sockaddr_in a{};
    socklen_t len = sizeof a;
    ::getsockname(front_, reinterpret_cast<sockaddr*>(&a), &len);
    return ntohs(a.sin_port);
  }
  std::atomic<bool> cut{false};
  std::atomic<int64_t> dropped{0};

 private:
  static int bound_socket() {
    const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a);
    return fd;
  }
  void loop() {
    uint8_t buf[2048];
    sockaddr_in companion{};
    bool have_companion = false;
    while (!stop_) {
      pollfd p[2] = {{front_, POLLIN, 0}, {back_, POLLIN, 0}};
      if (::poll(p, 2, 50) <= 0) continue;
      if ((p[0].revents & POLLIN) != 0) {
        socklen_t len = sizeof companion;
        const ssize_t n =
            ::recvfrom(front_, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&companion), &len);
        have_companion = true;
        if (n > 0 && !cut) {
          ::sendto(back_, buf, static_cast<size_t>(n), 0, reinterpret_cast<const sockaddr*>(&fc_),
                   sizeof fc_);
        } else if (n > 0) {
          ++dropped;
        }
      }
      if ((p[1].revents & POLLIN) != 0) {
        const ssize_t n = ::recv(back_, buf, sizeof buf, 0);
        if (n > 0 && !cut && have_companion) {
          ::sendto(front_, buf, static_cast<size_t>(n), 0,
                   reinterpret_cast<const sockaddr*>(&companion), sizeof companion);
        } else if (n > 0) {
          ++dropped;
        }
      }
    }
  }
  int front_{-1};
  int back_{-1};
  sockaddr_in fc_{};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

nlohmann::json get_health(int port) {
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/v1/health");
  if (!r || r->status != 200) return {};
  return nlohmann::json::parse(r->body, nullptr, false);
}

std::pair<std::string, std::string> fc_link_check(const nlohmann::json& h) {
  if (!h.is_object() || !h["preArmReport"].is_object()) return {"", ""};
  for (const auto& c : h["preArmReport"]["checks"]) {
    if (c["id"] == "fc_link")
      return {c["severity"].get<std::string>(), c["detail"].get<std::string>()};
  }
  return {"", ""};
}

TEST(FaultInjection, FcLinkLossAndReturn) {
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
  const std::string url = (*rig)->companion_url();
  const auto fc_port = static_cast<uint16_t>(std::stoi(url.substr(url.rfind(':') + 1)));
  LossyProxy proxy(fc_port);

  const Config config =
      vn::testing::small_flow_config("udp://127.0.0.1:" + std::to_string(proxy.port()), dir);
  Service service(vn::testing::sim_service_options(config, **world));
  ASSERT_TRUE(service.start());
  const int port = service.http_port();

  const auto flows_since = [&](int64_t t_ns) {
    int n = 0;
    for (const auto& r : (*rig)->fc().received()) {
      if (r.t_rx_ns >= t_ns && r.frame.compid == kFlowComp &&
          std::get_if<mavlink::OpticalFlow>(&r.msg))
        ++n;
    }
    return n;
  };
  const auto active_since = [&](int64_t t_ns) {
    uint8_t last = 0;
    for (const auto& r : (*rig)->fc().received()) {
      if (r.t_rx_ns < t_ns || r.frame.compid != kFlowComp) continue;
      if (const auto* hb = std::get_if<mavlink::Heartbeat>(&r.msg)) last = hb->system_status;
    }
    return last == mavlink::MAV_STATE_ACTIVE;
  };
  nlohmann::json h;
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h.is_object() && h["estimatorState"] == "converged" && h["fcLinkAlive"] == true &&
               flows_since(clock.now_ns() - kNsPerSec) > 5;
      },
      30s))
      << h.dump(2);

  EXPECT_EQ(h["fcLinkAlive"], true) << h.dump(2);
  EXPECT_TRUE(h["fcHeartbeatAgeMs"].is_number());
  EXPECT_EQ(fc_link_check(h).first, "ok");

  // Link down for 3 s: the snapshot and the pre-arm report say so.
  const int64_t t_cut = clock.now_ns();
  proxy.cut = true;
  double t_detect = -1;
  std::string detail;
  wait_for(
      [&] {
        const auto j = get_health(port);
        const auto [sev, d] = fc_link_check(j);
        if (sev == "blocking" && j["fcLinkAlive"] == false &&
            j["preArmReport"]["armable"] == false) {
          t_detect = ns_to_s(clock.now_ns() - t_cut);
          detail = d;
          return true;
        }
        return false;
      },
      2500ms);
  std::printf("[figure] FC link lost: pre-arm fc_link blocked after %.2f s (%s)\n", t_detect,
              detail.c_str());
  ASSERT_GE(t_detect, 0) << "nothing in the health report says the FC went quiet";
  EXPECT_LT(t_detect, 1.5);
  EXPECT_NE(detail.find("flight controller"), std::string::npos) << detail;
  std::this_thread::sleep_until(std::chrono::steady_clock::now() +
                                std::chrono::nanoseconds(t_cut + 3 * kNsPerSec - clock.now_ns()));
  h = get_health(port);
  EXPECT_GT(h["fcHeartbeatAgeMs"].get<double>(), 2000.0) << h.dump(2);
  ASSERT_TRUE(h.is_object()) << "the API stopped answering during the link loss";
  EXPECT_EQ(h["mode"], "optical_flow");
  std::printf(
      "during link loss: companionState=%s estimatorState=%s armable=%s, %lld datagrams dropped\n",
      h["companionState"].dump().c_str(), h["estimatorState"].dump().c_str(),
      h["preArmReport"]["armable"].dump().c_str(), static_cast<long long>(proxy.dropped.load()));
  EXPECT_GT(proxy.dropped.load(), 40);
  EXPECT_EQ(flows_since(t_cut + 100 * kNsPerMs), 0) << "the proxy let flow through while cut";

  // Link back: flow and ACTIVE heartbeats resume by themselves, and nothing stale is delivered.
  const int64_t t_back = clock.now_ns();
  proxy.cut = false;
  ASSERT_TRUE(wait_for(
      [&] {
        h = get_health(port);
        return h["fcLinkAlive"] == true && fc_link_check(h).first == "ok";
      },
      5s))
      << h.dump(2);
  std::printf("[figure] FC link back: fc_link ok after %.2f s\n", ns_to_s(clock.now_ns() - t_back));
  ASSERT_TRUE(wait_for([&] { return flows_since(t_back) >= 20 && active_since(t_back); }, 10s))
      << "flow/heartbeat did not resume after the link came back";
  std::printf("link back: %d OPTICAL_FLOW in the first %.2f s\n", flows_since(t_back),
              ns_to_s(clock.now_ns() - t_back));
  int checked = 0;
  for (const auto& r : (*rig)->fc().received()) {
    if (r.t_rx_ns < t_back || r.frame.compid != kFlowComp) continue;
    const auto* f = std::get_if<mavlink::OpticalFlow>(&r.msg);
    if (!f) continue;
    // FC boot time until TIMESYNC converges the router may send local time: accept either.
    const int64_t t = static_cast<int64_t>(f->time_usec) * 1000;
    const int64_t age = std::min(std::llabs(r.t_rx_ns - t),
                                 std::llabs(r.t_rx_ns - (t - (*rig)->clock_offset_ns())));
    EXPECT_LT(age, 300 * kNsPerMs) << "flow delivered " << ns_to_s(age) << " s after its sample";
    ++checked;
  }
  EXPECT_GE(checked, 20);
  EXPECT_EQ(service.running_mode(), Mode::kOpticalFlow);

  service.stop();
  (*rig)->stop();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vn::app
