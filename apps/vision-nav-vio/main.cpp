// vision-nav-vio: the built-in VIO engine binary (issue 11). Spawned by the service's engine
// supervisor with `--socket P --shm N --slot-count N --slot-size B`; speaks IPC v1 through the
// engine SDK (DESIGN §10): config → a VioEngine on a worker thread, imu → add_imu, frame_ready →
// the ring frame → add_frame → pose (one per processed frame, "init" until the filter has an
// estimate), alive every 200 ms from this I/O thread whatever the engine is doing, shutdown →
// exit 0. Exit codes: 0 shutdown, 1 the service went away, 2 bad arguments/config/handshake.

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "shim/engine_sdk.hpp"
#include "vision-nav-vio/engine_ipc.hpp"

namespace {

using vn::ErrorCode;

constexpr int64_t kAlivePeriodUs = 200'000;  // the service restarts an engine silent for 2 s
constexpr int64_t kStatsPeriodUs = 10'000'000;
constexpr int kPollTimeoutMs = 5;  // bounds the latency of a finished pose

int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

/// True when a send failed because the service is gone (then the engine exits).
bool gone(const vn::Status& s) {
  return !s && s.error().code == ErrorCode::kIo;
}

}  // namespace

int main(int argc, char** argv) {
  auto args = vn::shim::parse_engine_args(argc, argv);
  if (!args) {
    std::fprintf(stderr, "vision-nav-vio: %s\n", args.error().describe().c_str());
    std::fprintf(stderr,
                 "usage: vision-nav-vio --socket PATH --shm NAME --slot-count N --slot-size B\n");
    return 2;
  }
  auto client = vn::shim::EngineClient::connect(*args, "vision-nav-vio");
  if (!client) {
    std::fprintf(stderr, "vision-nav-vio: %s\n", client.error().describe().c_str());
    return 2;
  }
  if (!args->extra.empty()) {
    (void)client->send_log("warn", "vision-nav-vio: ignoring " +
                                       std::to_string(args->extra.size()) + " extra argument(s)");
  }
  (void)client->send_log("info", "vision-nav-vio: connected, waiting for config");

  std::unique_ptr<vn::vio_engine::Worker> worker;
  std::vector<uint8_t> pixels;
  int64_t last_alive_us = 0;
  int64_t last_stats_us = now_us();
  uint64_t frames_overwritten = 0;
  uint64_t frames_before_config = 0;
  uint64_t bad_frames = 0;

  for (;;) {
    const int64_t t_us = now_us();
    if (t_us - last_alive_us >= kAlivePeriodUs) {
      if (gone(client->send_alive(t_us, vn::shim::current_rss_kb()))) return 1;
      last_alive_us = t_us;
    }
    if (worker) {
      for (const auto& pose : worker->drain_poses()) {
        if (gone(client->send_pose(pose))) return 1;
      }
      if (t_us - last_stats_us >= kStatsPeriodUs) {
        (void)client->send_log(
            "info", "vision-nav-vio: frames processed " +
                        std::to_string(worker->processed_frames()) + ", dropped behind " +
                        std::to_string(worker->dropped_frames()) + ", overwritten in the ring " +
                        std::to_string(frames_overwritten) + ", unreadable " +
                        std::to_string(bad_frames));
        last_stats_us = t_us;
      }
    }

    auto m = client->poll(kPollTimeoutMs);
    if (!m) {
      if (m.error().code == ErrorCode::kIo) return 1;  // the service went away
      (void)client->send_log("warn", "vision-nav-vio: " + m.error().describe());
      continue;
    }
    if (!*m) continue;
    vn::shim::Message& msg = **m;

    if (const auto* config = std::get_if<vn::shim::Config>(&msg)) {
      auto camera = vn::vio_engine::calibration_from_config(*config);
      if (!camera) {
        (void)client->send_log("error",
                               "vision-nav-vio: config refused: " + camera.error().describe());
        return 2;
      }
      worker.reset();  // a second config restarts the engine with the new calibration
      auto started = vn::vio_engine::Worker::start(vn::vio::VioOptions{}, *camera);
      if (!started) {
        (void)client->send_log("error", "vision-nav-vio: engine refused the calibration: " +
                                            started.error().describe());
        return 2;
      }
      worker = std::move(*started);
      (void)client->send_log(
          "info", "vision-nav-vio: config " + std::to_string(camera->width) + "x" +
                      std::to_string(camera->height) + " " + config->intrinsics.model + ", fx " +
                      std::to_string(camera->fx) + ", timeshift " +
                      std::to_string(camera->timeshift_cam_imu_s) + " s; engine started");
    } else if (const auto* imu = std::get_if<vn::shim::Imu>(&msg)) {
      if (!worker) continue;
      vn::ImuSample s;
      s.t_sample_ns = imu->ts_us * vn::kNsPerUs;
      s.gyro_rad_s = vn::Vec3(imu->gyro[0], imu->gyro[1], imu->gyro[2]);
      s.accel_m_s2 = vn::Vec3(imu->accel[0], imu->accel[1], imu->accel[2]);
      worker->push_imu(s);
    } else if (const auto* ready = std::get_if<vn::shim::FrameReady>(&msg)) {
      if (!worker) {
        if (frames_before_config++ == 0) {
          (void)client->send_log("warn", "vision-nav-vio: frames before config are ignored");
        }
        continue;
      }
      auto info = client->read_frame(*ready, pixels);
      if (!info) {
        ++frames_overwritten;  // the service already reused the slot: newer frames are coming
        continue;
      }
      auto gray = vn::vio_engine::gray_from_ring(*info, pixels);
      if (!gray) {
        if (bad_frames++ == 0) (void)client->send_log("warn", gray.error().describe());
        continue;
      }
      vn::Frame frame;
      frame.t_exposure_ns = info->ts_ns;
      frame.seq = info->seq;
      frame.gray = std::move(*gray);
      worker->push_frame(std::move(frame));
    } else if (std::holds_alternative<vn::shim::Shutdown>(msg)) {
      worker.reset();
      (void)client->send_log("info", "vision-nav-vio: shutdown");
      return 0;
    } else {
      (void)client->send_log("warn", "vision-nav-vio: unexpected message '" +
                                         std::string(vn::shim::type_name(msg)) + "' ignored");
    }
  }
}
