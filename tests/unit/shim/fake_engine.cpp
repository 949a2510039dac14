// A test engine built on the SDK that the supervisor tests spawn. VN_FAKE_ENGINE_MODE picks its
// behaviour: good | crash (exit after VN_FAKE_ENGINE_N frames) | hang (handshake, then silence)
// | silent (connect, never say hello) | bad_version (hello with protocol 2) | garbage (valid
// handshake, then malformed messages between alives) | flood (poses as fast as the socket takes).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "shim/engine_sdk.hpp"

namespace {

using vn::shim::Message;

int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

[[noreturn]] void sleep_forever() {
  for (;;) std::this_thread::sleep_for(std::chrono::seconds(1));
}

}  // namespace

int main(int argc, char** argv) {
  const char* mode_env = std::getenv("VN_FAKE_ENGINE_MODE");
  const std::string mode = mode_env != nullptr ? mode_env : "good";
  const char* n_env = std::getenv("VN_FAKE_ENGINE_N");
  const long crash_after = n_env != nullptr ? std::strtol(n_env, nullptr, 10) : 1;
  auto args = vn::shim::parse_engine_args(argc, argv);
  if (!args) {
    std::fprintf(stderr, "fake engine: %s\n", args.error().message.c_str());
    return 2;
  }
  if (mode == "silent" || mode == "bad_version") {
    auto ch = vn::shim::Channel::connect(args->socket_path);
    if (!ch) return 2;
    if (mode == "bad_version") (void)ch->send(vn::shim::Hello{2, "fake-v2"});
    sleep_forever();
  }
  auto client = vn::shim::EngineClient::connect(*args, "fake-engine");
  if (!client) {
    std::fprintf(stderr, "fake engine: %s\n", client.error().message.c_str());
    return 2;
  }
  if (mode == "hang") sleep_forever();
  if (mode == "flood") {
    vn::shim::Pose p;
    p.state = "converging";
    for (int64_t i = 0;; ++i) {
      p.ts_us = i;
      (void)client->send_pose(p);  // socket-full errors ignored: keep pushing
      if (i % 256 == 0) (void)client->send_alive(now_us(), 0);
    }
  }
  uint32_t imu_count = 0;
  long frames = 0;
  int64_t last_alive_us = 0;
  std::vector<uint8_t> px;
  for (;;) {
    if (now_us() - last_alive_us > 50'000) {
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
    if (auto* c = std::get_if<vn::shim::Config>(&**m)) {
      (void)client->send_log("info", fmt::format("config fx={} width={} model={}", c->intrinsics.fx,
                                                 c->intrinsics.width, c->intrinsics.model));
    } else if (std::holds_alternative<vn::shim::Imu>(**m)) {
      ++imu_count;
    } else if (auto* f = std::get_if<vn::shim::FrameReady>(&**m)) {
      auto info = client->read_frame(*f, px);
      if (!info) {
        (void)client->send_log("warn", info.error().message);
        continue;
      }
      vn::shim::Pose p;
      p.ts_us = f->ts_us;
      p.position = {static_cast<double>(px.empty() ? 0 : px[0]), static_cast<double>(info->seq),
                    static_cast<double>(px.size())};
      p.feature_count = imu_count;
      p.state = "converged";
      (void)client->send_pose(p);
      if (mode == "crash" && ++frames >= crash_after) _exit(3);
    } else if (std::holds_alternative<vn::shim::Shutdown>(**m)) {
      return 0;
    }
  }
}
