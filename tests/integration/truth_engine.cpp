// A test VIO engine built on the SDK that answers every frame with the simulator's ground truth
// (plus a little deterministic noise) instead of estimating anything (the real engine is
// apps/vision-nav-vio), so the service tests know exactly which pose should reach the FC.
// It rebuilds the service's simulator from the same options (VN_TRUTH_* environment), so its
// truth is the world the service's camera renders. VN_TRUTH_MODE makes it misbehave:
//   good | crash (exit after VN_TRUTH_N frames) | hang (total silence after VN_TRUTH_N frames)
//   | garbage (malformed messages between good ones) | bad_version (hello with protocol 2)
//   | flood (stale poses as fast as the socket takes them).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <optional>
#include <random>
#include <string>
#include <thread>

#include "shim/engine_sdk.hpp"
#include "sim/simulator.hpp"

namespace {

int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string env_or(const char* name, const char* fallback) {
  // NOLINTNEXTLINE(concurrency-mt-unsafe): all are read before the simulator's build thread
  const char* v = std::getenv(name);
  return v != nullptr ? v : fallback;
}

double env_d(const char* name, double fallback) {
  // NOLINTNEXTLINE(concurrency-mt-unsafe): all are read before the simulator's build thread
  const char* v = std::getenv(name);
  return v != nullptr ? std::strtod(v, nullptr) : fallback;
}

[[noreturn]] void sleep_forever() {
  for (;;) std::this_thread::sleep_for(std::chrono::seconds(1));
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = env_or("VN_TRUTH_MODE", "good");
  const long n_frames = std::strtol(env_or("VN_TRUTH_N", "1").c_str(), nullptr, 10);
  auto args = vn::shim::parse_engine_args(argc, argv);
  if (!args) {
    std::fprintf(stderr, "truth engine: %s\n", args.error().message.c_str());
    return 2;
  }
  if (mode == "bad_version") {
    auto ch = vn::shim::Channel::connect(args->socket_path);
    if (!ch) return 2;
    (void)ch->send(vn::shim::Hello{2, "truth-v2"});
    sleep_forever();
  }
  vn::sim::SimOptions so;
  so.trajectory = env_or("VN_TRUTH_TRAJECTORY", "figure8");
  so.duration_s = env_d("VN_TRUTH_DURATION_S", 20.0);
  so.speed_m_s = env_d("VN_TRUTH_SPEED", 1.0);
  so.height_m = env_d("VN_TRUTH_HEIGHT", 1.5);
  so.camera_fps = env_d("VN_TRUTH_FPS", 30.0);
  so.imu_rate_hz = env_d("VN_TRUTH_IMU_HZ", 400.0);
  so.seed = static_cast<uint64_t>(env_d("VN_TRUTH_SEED", 1.0));
  so.start_ns = static_cast<int64_t>(
      std::strtoll(env_or("VN_TRUTH_START_NS", "1000000000").c_str(), nullptr, 10));
  so.camera.width = 64;  // the engine never renders: a small camera keeps create() cheap
  so.camera.height = 48;
  so.camera.fx = so.camera.fy = 40.0;
  so.camera.cx = 31.5;
  so.camera.cy = 23.5;
  so.texture.detail_weight = 0.0;  // the truth never looks at the texture: skip its fine layer
  const double noise_m = env_d("VN_TRUTH_NOISE_M", 0.002);
  // The hello goes first and the simulator (its procedural ground texture: seconds under TSan on
  // a loaded machine) is built beside the IPC loop, so a slow build never misses the service's
  // 5 s handshake timeout: frames that come before it is ready get no pose.
  auto client = vn::shim::EngineClient::connect(*args, "truth-engine");
  if (!client) {
    std::fprintf(stderr, "truth engine: %s\n", client.error().message.c_str());
    return 2;
  }
  auto sim_build = std::async(std::launch::async, [so] { return vn::sim::Simulator::create(so); });
  std::optional<vn::sim::Simulator> sim;
  if (mode == "hang" && n_frames <= 0) sleep_forever();
  if (mode == "flood") {
    vn::shim::Pose p;
    p.state = "converged";
    for (int64_t i = 1;; ++i) {
      p.ts_us = i;  // ancient: the service must never pass one on
      (void)client->send_pose(p);
      if (i % 256 == 0) (void)client->send_alive(now_us(), 0);
    }
  }
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, noise_m);
  long frames = 0;
  int64_t last_alive_us = 0;
  std::vector<uint8_t> px;
  for (;;) {
    if (now_us() - last_alive_us > 100'000) {
      if (mode == "garbage") (void)client->channel().send_raw({0xc1, 0x00});
      (void)client->send_alive(now_us(), vn::shim::current_rss_kb());
      last_alive_us = now_us();
    }
    auto m = client->poll(20);
    if (!m) {
      if (m.error().code == vn::ErrorCode::kIo) return 1;  // service gone
      continue;
    }
    if (!*m) continue;
    if (auto* f = std::get_if<vn::shim::FrameReady>(&**m)) {
      if (!sim) {
        if (sim_build.wait_for(std::chrono::seconds(0)) != std::future_status::ready) continue;
        auto built = sim_build.get();
        if (!built) {
          std::fprintf(stderr, "truth engine: %s\n", built.error().message.c_str());
          return 2;
        }
        sim.emplace(std::move(*built));
      }
      if (!client->read_frame(*f, px)) continue;  // slot reused: a newer frame is coming
      // The frame shows the world at IMU time t_cam + shift (shift 0 in these tests).
      const auto t = sim->truth_at(f->ts_us * 1000);
      const vn::Quat q(t.T_world_body.linear());
      vn::shim::Pose p;
      p.ts_us = f->ts_us;
      const vn::Vec3 pos = t.T_world_body.translation();
      p.position = {pos.x() + noise(rng), pos.y() + noise(rng), pos.z() + noise(rng)};
      p.orientation_quat = {q.w(), q.x(), q.y(), q.z()};
      p.velocity = {t.v_world_m_s.x(), t.v_world_m_s.y(), t.v_world_m_s.z()};
      const double var = noise_m * noise_m;
      p.covariance = {};
      p.covariance[0] = p.covariance[6] = p.covariance[11] = var;
      p.covariance[15] = p.covariance[18] = p.covariance[20] = 1e-6;
      p.velocity_covariance = std::array<double, 6>{1e-4, 0.0, 0.0, 1e-4, 0.0, 1e-4};
      p.feature_count = 120;
      p.state = "converged";
      if (mode == "garbage")
        (void)client->channel().send_raw({0x81, 0xa4, 't', 'y', 'p', 'e', 0x07});
      (void)client->send_pose(p);
      ++frames;
      if (mode == "crash" && frames >= n_frames) _exit(3);
      if (mode == "hang" && frames >= n_frames) sleep_forever();
    } else if (std::holds_alternative<vn::shim::Shutdown>(**m)) {
      return 0;
    }
  }
}
