#pragma once
// The fault-injection rig (issue 12 §2): the real Service on the small simulated world, with the
// simulated ArduPilot FC over loopback UDP, and sources wrapped so a test can break them while
// the service runs: the camera stalls, unplugs, or stamps frames backwards or twice; the IMU
// drops out or arrives in a burst; the rangefinder reads out of range or noisy. Helpers read what
// the FC received (the only thing an autopilot ever sees) and the API's health report.

#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <string>
#include <thread>
#include <vector>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "capture/base.hpp"
#include "mavlink/generated/messages.hpp"
#include "rangefinder/sim.hpp"
#include "support/small_sim.hpp"

// Last: resolv.h (pulled in by httplib) defines _res, which Eigen uses as a parameter name.
#include <httplib.h>

namespace vn::app::faults {

using namespace std::chrono_literals;
inline constexpr uint8_t kFlowComp = 198;

/// Waits (a hang guard, not a time limit under test) until pred() holds or `limit` passed.
template <class Pred>
bool wait_for(Pred pred, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(20ms);
  }
  return pred();
}

/// GET /api/v1/health, or an empty value when the API does not answer.
inline nlohmann::json get_health(int port) {
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/v1/health");
  if (!r || r->status != 200) return {};
  return nlohmann::json::parse(r->body, nullptr, false);
}

/// {severity, detail} of one pre-arm check ("" when absent).
inline std::pair<std::string, std::string> check_of(const nlohmann::json& h,
                                                    const std::string& id) {
  if (!h.is_object() || !h["preArmReport"].is_object()) return {"", ""};
  for (const auto& c : h["preArmReport"]["checks"]) {
    if (c["id"] == id) return {c["severity"].get<std::string>(), c["detail"].get<std::string>()};
  }
  return {"", ""};
}

/// What the test does to the sources, flipped from the test thread while the service runs.
struct FaultControls {
  enum class Camera { kNormal, kStall, kUnplugged, kBackwards, kDuplicate, kShifted };
  std::atomic<Camera> camera{Camera::kNormal};
  std::atomic<int64_t> camera_shift_ns{0};  ///< kShifted: every stamp moved by this
  std::atomic<bool> imu_dropout{false};     ///< samples discarded
  std::atomic<bool> imu_hold{false};        ///< samples held back, delivered at once on release
  std::atomic<double> range_override_m{std::numeric_limits<double>::quiet_NaN()};
  std::atomic<double> range_noise_m{0.0};  ///< uniform ± this on each reading
  std::atomic<int> camera_errors{0};       ///< errors the camera returned
  std::atomic<int> camera_open_refusals{0};
  bool companion_rangefinder{true};  ///< false: none (the FC's relayed one scales the flow)
};

/// The simulator's camera with faults on demand. The inner source keeps being drained while
/// stalled, so frames after the fault are live ones (a real camera does not queue seconds).
class FaultCamera final : public capture::CameraSource {
 public:
  FaultCamera(std::unique_ptr<capture::CameraSource> inner, FaultControls& f, const Clock& clock)
      : inner_(std::move(inner)), f_(f), clock_(clock) {}
  ~FaultCamera() override { inner_->close(); }
  [[nodiscard]] std::string name() const override { return "fault:" + inner_->name(); }
  Status open() override {
    if (f_.camera == FaultControls::Camera::kUnplugged) {
      ++f_.camera_open_refusals;
      return fail(ErrorCode::kIo, "no such device (unplugged)");
    }
    if (!inner_open_) {
      if (auto r = inner_->open(); !r) return r;
      inner_open_ = true;
    }
    reported_unplug_ = false;
    return ok();
  }
  Result<std::optional<Frame>> next(int timeout_ms) override {
    using C = FaultControls::Camera;
    const C mode = f_.camera.load();
    if (mode == C::kUnplugged) {
      if (!reported_unplug_) {
        reported_unplug_ = true;
        ++f_.camera_errors;
        return fail(ErrorCode::kIo, "VIDIOC_DQBUF: no such device (unplugged)");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms));
      return std::optional<Frame>{};
    }
    if (mode == C::kDuplicate && last_) {
      // Every other call hands out the previous frame again, same stamp and seq.
      if (dup_next_) {
        dup_next_ = false;
        Frame again = *last_;
        again.gray = last_->gray.clone();
        return std::optional<Frame>(std::move(again));
      }
    }
    auto r = inner_->next(timeout_ms);
    if (!r || !*r) return r;
    Frame f = std::move(**r);
    // After an unplug the inner source may still hold frames from before: drop the past.
    if (f.t_exposure_ns < clock_.now_ns() - 200 * kNsPerMs) return std::optional<Frame>{};
    if (mode == C::kStall) return std::optional<Frame>{};
    ++count_;
    if (mode == C::kBackwards && count_ % 3 == 0) f.t_exposure_ns -= 150 * kNsPerMs;
    if (mode == C::kShifted) f.t_exposure_ns += f_.camera_shift_ns.load();
    if (mode == C::kDuplicate) {
      last_ = f;
      last_->gray = f.gray.clone();
      dup_next_ = true;
    } else {
      last_.reset();
    }
    return std::optional<Frame>(std::move(f));
  }
  void close() override {}  // the inner source stays open: a replug continues its timeline
  [[nodiscard]] bool exhausted() const override { return inner_->exhausted(); }
  [[nodiscard]] capture::NegotiatedFormat format() const override { return inner_->format(); }
  [[nodiscard]] capture::CaptureStats stats() const override { return inner_->stats(); }

 private:
  std::unique_ptr<capture::CameraSource> inner_;
  FaultControls& f_;
  const Clock& clock_;
  bool inner_open_{false};
  bool reported_unplug_{false};
  bool dup_next_{false};
  uint64_t count_{0};
  std::optional<Frame> last_;
};

/// The simulated world's sources with FaultCamera, a faulty IMU pull and a rangefinder whose
/// reading can be forced out of range or made noisy.
inline SourcesFactory faulty_sources(SimWorld& world, FaultControls& f, const Clock& clock) {
  return [&world, &f, &clock](const Config& config) -> Result<ServiceSources> {
    auto made = world.sources_factory()(config);
    if (!made) return made;
    ServiceSources s = std::move(*made);
    s.camera = std::make_unique<FaultCamera>(std::move(s.camera), f, clock);
    auto pull = s.imu_pull;
    auto held = std::make_shared<std::vector<ImuSample>>();
    s.imu_pull = [pull, held, &f](int64_t t_ns) {
      auto got = pull(t_ns);
      if (f.imu_dropout) return std::vector<ImuSample>{};
      if (f.imu_hold) {
        held->insert(held->end(), got.begin(), got.end());
        return std::vector<ImuSample>{};
      }
      if (!held->empty()) {
        got.insert(got.begin(), held->begin(), held->end());
        held->clear();
      }
      return got;
    };
    if (!f.companion_rangefinder) {
      s.rangefinder.reset();
      s.detected_rangefinder.clear();
      return s;
    }
    auto lcg = std::make_shared<uint32_t>(12345u);
    s.rangefinder = std::make_unique<rangefinder::SimRangeSensor>(
        [&world, &f, lcg](int64_t t_ns) {
          const double o = f.range_override_m.load();
          if (!std::isnan(o)) return o;
          const auto t = world.truth_at(t_ns);
          const double cos_tilt = t.T_world_body.linear()(2, 2);
          double r = cos_tilt > 0.1 ? t.height_m / cos_tilt : 100.0;
          const double a = f.range_noise_m.load();
          if (a > 0) {
            *lcg = *lcg * 1664525u + 1013904223u;
            r += a * (2.0 * static_cast<double>(*lcg >> 8) / static_cast<double>(1u << 24) - 1.0);
          }
          return r;
        },
        clock);
    return s;
  };
}

/// Sample time of a message the FC received, on our monotonic clock: the rig's firmware is
/// ArduPilot, which takes our stamps as they are.
inline int64_t sample_ns(const mavlink::OpticalFlow& f) {
  return static_cast<int64_t>(f.time_usec) * kNsPerUs;
}
inline int64_t sample_ns(const mavlink::DistanceSensor& d) {
  return static_cast<int64_t>(d.time_boot_ms) * kNsPerMs;
}

/// Service + simulated FC + faults, started and healthy.
struct Rig {
  const Clock& clock = MonotonicClock::instance();
  std::filesystem::path dir;
  std::unique_ptr<SimWorld> world;
  std::unique_ptr<SimFcRig> fc_rig;
  FaultControls faults;
  std::unique_ptr<Service> service;
  int port{0};

  /// `tweak` adjusts the config, `so_tweak` the service options, `fc_tweak` the simulated FC
  /// (and the fault controls) before start.
  explicit Rig(const std::function<void(Config&)>& tweak = {},
               const std::function<void(ServiceOptions&)>& so_tweak = {},
               const std::function<void(mavlink::SimFcOptions&, FaultControls&)>& fc_tweak = {}) {
    std::string tmpl = (std::filesystem::temp_directory_path() / "vn_faults_XXXXXX").string();
    if (::mkdtemp(tmpl.data()) == nullptr) return;
    dir = tmpl;
    auto w = SimWorld::create(vn::testing::small_world_options(120.0));
    if (!w) return;
    world = std::move(*w);
    mavlink::SimFcOptions fo;
    fo.firmware = mavlink::Firmware::kArduPilot;
    if (fc_tweak) fc_tweak(fo, faults);
    auto r = SimFcRig::start(fo, *world);
    if (!r) return;
    fc_rig = std::move(*r);
    Config config = vn::testing::small_flow_config(fc_rig->companion_url(), dir);
    if (tweak) tweak(config);
    ServiceOptions so = vn::testing::sim_service_options(config, *world, "test-token");
    so.sources = faulty_sources(*world, faults, clock);
    if (so_tweak) so_tweak(so);
    service = std::make_unique<Service>(so);
    if (!service->start()) {
      service.reset();
      return;
    }
    port = service->http_port();
  }
  ~Rig() {
    if (service) service->stop();
    if (fc_rig) fc_rig->stop();
    if (!dir.empty()) std::filesystem::remove_all(dir);
  }
  [[nodiscard]] bool up() const { return service != nullptr; }
  [[nodiscard]] const mavlink::SimFc& fc() const { return fc_rig->fc(); }

  /// The flow component's heartbeat statuses received since t_ns.
  [[nodiscard]] std::vector<uint8_t> heartbeats_since(int64_t t_ns) const {
    std::vector<uint8_t> out;
    for (const auto& r : fc().received()) {
      if (r.t_rx_ns < t_ns || r.frame.compid != kFlowComp) continue;
      if (const auto* hb = std::get_if<mavlink::Heartbeat>(&r.msg))
        out.push_back(hb->system_status);
    }
    return out;
  }
  [[nodiscard]] bool heartbeat_active_now() const {
    const auto hbs = heartbeats_since(clock.now_ns() - 1100 * kNsPerMs);
    return !hbs.empty() && hbs.back() == mavlink::MAV_STATE_ACTIVE;
  }
  [[nodiscard]] int flows_since(int64_t t_ns) const {
    int n = 0;
    for (const auto& r : fc().received()) {
      if (r.t_rx_ns >= t_ns && std::get_if<mavlink::OpticalFlow>(&r.msg)) ++n;
    }
    return n;
  }
  /// Healthy: optical_flow scaled by the rangefinder, armable, ACTIVE heartbeat.
  bool healthy(nlohmann::json* last = nullptr) const {
    const auto h = get_health(port);
    if (last) *last = h;
    return h.is_object() && h["mode"] == "optical_flow" && h["flowScaleSource"] == "rangefinder" &&
           h["preArmReport"]["armable"] == true && heartbeat_active_now();
  }
  bool wait_healthy(std::chrono::milliseconds limit, nlohmann::json* last = nullptr) const {
    return wait_for([&] { return healthy(last); }, limit);
  }

  /// Recovery after the fault cleared at t_clear: seconds until the check that named it is ok
  /// again with flow reaching the FC in optical_flow mode, then until fully healthy (armable,
  /// ACTIVE: that also waits for flow quality, which the world's texture varies). Prints both.
  /// Returns false when either never happened (30 s hang guard each).
  bool recover(int64_t t_clear, const std::string& id, const char* label) const {
    nlohmann::json h;
    double t_check = -1;
    const bool back = wait_for(
        [&] {
          h = get_health(port);
          if (h.is_object() && h["mode"] == "optical_flow" && check_of(h, id).first == "ok" &&
              flows_since(clock.now_ns() - 500 * kNsPerMs) >= 3) {
            t_check = ns_to_s(clock.now_ns() - t_clear);
            return true;
          }
          return false;
        },
        30s);
    EXPECT_TRUE(back) << label << ": " << id << " never ok again: " << h.dump(2);
    const bool healthy_again = wait_healthy(30s, &h);
    EXPECT_TRUE(healthy_again) << label << ": never healthy again: " << h.dump(2);
    std::printf("[figure] %s: %s ok and flow at the FC after %.2f s, fully healthy after %.2f s\n",
                label, id.c_str(), t_check, ns_to_s(clock.now_ns() - t_clear));
    return back && healthy_again;
  }

  /// Detection after a fault injected at t_fault: seconds until the API's pre-arm check `id`
  /// blocks with a detail containing `needle`, and until a heartbeat leaves ACTIVE (-1: never,
  /// within `limit`).
  struct Detection {
    double prearm_s{-1};
    double heartbeat_s{-1};
    std::string detail;
  };
  Detection detect(int64_t t_fault, const std::string& id, const std::string& needle,
                   std::chrono::milliseconds limit = 5s) const {
    Detection d;
    wait_for(
        [&] {
          const int64_t now = clock.now_ns();
          if (d.prearm_s < 0) {
            const auto h = get_health(port);
            const auto [sev, detail] = check_of(h, id);
            if (sev == "blocking" && detail.find(needle) != std::string::npos &&
                h["preArmReport"]["armable"] == false) {
              d.prearm_s = ns_to_s(now - t_fault);
              d.detail = detail;
            }
          }
          if (d.heartbeat_s < 0) {
            const auto hbs = heartbeats_since(t_fault);
            if (std::any_of(hbs.begin(), hbs.end(),
                            [](uint8_t s) { return s != mavlink::MAV_STATE_ACTIVE; }))
              d.heartbeat_s = ns_to_s(now - t_fault);
          }
          return d.prearm_s >= 0 && d.heartbeat_s >= 0;
        },
        limit);
    return d;
  }

  /// Prints the `fault`'s detection figures and checks that both the pre-arm report and the
  /// heartbeat said so, each within limit_s.
  static ::testing::AssertionResult reported_within(const Detection& d, const char* fault,
                                                    double limit_s) {
    std::printf(
        "[figure] %s: pre-arm blocked after %.2f s (%s), heartbeat left ACTIVE after %.2f s\n",
        fault, d.prearm_s, d.detail.c_str(), d.heartbeat_s);
    if (d.prearm_s < 0) return ::testing::AssertionFailure() << fault << ": pre-arm never blocked";
    if (d.heartbeat_s < 0) {
      return ::testing::AssertionFailure() << fault << ": heartbeat stayed ACTIVE";
    }
    if (!(d.prearm_s < limit_s) || !(d.heartbeat_s < limit_s)) {
      return ::testing::AssertionFailure()
             << fault << ": reported after " << d.prearm_s << " s (pre-arm) / " << d.heartbeat_s
             << " s (heartbeat), limit " << limit_s << " s";
    }
    return ::testing::AssertionSuccess();
  }

  /// Everything the FC got in [t0, t1]: no OPTICAL_FLOW or DISTANCE_SENSOR older on arrival than
  /// `max_age_ns` (by `sample_ns`), flow stamps strictly increasing.
  struct Audit {
    int flows{0};
    int distances{0};
    double max_flow_age_ms{0};
    double max_distance_age_ms{0};
    int non_increasing{0};
  };
  Audit audit(int64_t t0, int64_t t1, int64_t max_age_ns = 250 * kNsPerMs) const {
    Audit a;
    uint64_t last_us = 0;
    for (const auto& r : fc().received()) {
      if (r.frame.compid != kFlowComp) continue;
      if (const auto* f = std::get_if<mavlink::OpticalFlow>(&r.msg)) {
        if (f->time_usec <= last_us) ++a.non_increasing;
        last_us = f->time_usec;
        if (r.t_rx_ns < t0 || r.t_rx_ns > t1) continue;
        ++a.flows;
        const double age = static_cast<double>(r.t_rx_ns - sample_ns(*f));
        a.max_flow_age_ms = std::max(a.max_flow_age_ms, age / 1e6);
        EXPECT_LE(age, static_cast<double>(max_age_ns))
            << "OPTICAL_FLOW " << age / 1e6 << " ms old on arrival";
      } else if (const auto* d = std::get_if<mavlink::DistanceSensor>(&r.msg)) {
        if (r.t_rx_ns < t0 || r.t_rx_ns > t1) continue;
        ++a.distances;
        const double age = static_cast<double>(r.t_rx_ns - sample_ns(*d));
        a.max_distance_age_ms = std::max(a.max_distance_age_ms, age / 1e6);
        EXPECT_LE(age, static_cast<double>(max_age_ns))
            << "DISTANCE_SENSOR " << age / 1e6 << " ms old on arrival";
      }
    }
    EXPECT_EQ(a.non_increasing, 0) << "OPTICAL_FLOW stamps went backwards at the FC";
    return a;
  }
};

}  // namespace vn::app::faults
