#include "shim/engine_sdk.hpp"

#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cstdio>
#include <string_view>

namespace vn::shim {
namespace {

Result<uint32_t> parse_u32(std::string_view flag, std::string_view text) {
  uint32_t v = 0;
  const auto* end = text.data() + text.size();
  auto [p, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || p != end) {
    return fail(ErrorCode::kInvalidArgument, "{}: '{}' is not an unsigned 32-bit integer", flag,
                text);
  }
  return v;
}

}  // namespace

Result<EngineArgs> parse_engine_args(int argc, const char* const* argv) {
  EngineArgs a;
  bool have_socket = false, have_shm = false, have_count = false, have_size = false;
  for (int i = 1; i < argc; ++i) {
    const std::string_view flag = argv[i];
    if (flag == "--") {
      for (++i; i < argc; ++i) a.extra.emplace_back(argv[i]);
      break;
    }
    if (i + 1 >= argc) return fail(ErrorCode::kInvalidArgument, "{}: missing value", flag);
    const std::string_view value = argv[++i];
    if (flag == "--socket") {
      a.socket_path = value;
      have_socket = true;
    } else if (flag == "--shm") {
      a.shm_name = value;
      have_shm = true;
    } else if (flag == "--slot-count") {
      auto v = parse_u32(flag, value);
      if (!v) return tl::unexpected(v.error());
      a.slot_count = *v;
      have_count = true;
    } else if (flag == "--slot-size") {
      auto v = parse_u32(flag, value);
      if (!v) return tl::unexpected(v.error());
      a.slot_size = *v;
      have_size = true;
    } else {
      return fail(ErrorCode::kInvalidArgument, "{}: unknown argument", flag);
    }
  }
  if (!have_socket) return fail(ErrorCode::kInvalidArgument, "--socket: required");
  if (!have_shm) return fail(ErrorCode::kInvalidArgument, "--shm: required");
  if (!have_count) return fail(ErrorCode::kInvalidArgument, "--slot-count: required");
  if (!have_size) return fail(ErrorCode::kInvalidArgument, "--slot-size: required");
  return a;
}

Result<EngineClient> EngineClient::connect(const EngineArgs& args, const std::string& engine_name,
                                           int handshake_timeout_ms) {
  auto ring = FrameRingReader::open(args.shm_name, args.slot_count, args.slot_size);
  if (!ring) return tl::unexpected(ring.error());
  auto ch = Channel::connect(args.socket_path);
  if (!ch) return tl::unexpected(ch.error());
  auto s = ch->send(Hello{kProtocolVersion, engine_name});
  if (!s) return tl::unexpected(s.error());
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(handshake_timeout_ms);
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      return fail(ErrorCode::kTimeout, "handshake: no hello_ack within {} ms",
                  handshake_timeout_ms);
    }
    auto m = ch->receive(static_cast<int>(left.count()));
    if (!m) return tl::unexpected(m.error());
    if (!*m) continue;
    if (std::holds_alternative<HelloAck>(**m)) break;
    return fail(ErrorCode::kParse, "handshake: expected hello_ack, got {}", type_name(**m));
  }
  return EngineClient(std::move(*ch), std::move(*ring));
}

Result<std::optional<Message>> EngineClient::poll(int timeout_ms) {
  return channel_.receive(timeout_ms);
}

Result<RingFrameInfo> EngineClient::read_frame(const FrameReady& ready,
                                               std::vector<uint8_t>& pixels) const {
  return ring_.read_slot(ready.slot, ready.seq, pixels);
}

Status EngineClient::send_pose(const Pose& pose) {
  return channel_.send(pose);
}

Status EngineClient::send_alive(int64_t ts_us, uint64_t rss_kb) {
  return channel_.send(Alive{ts_us, rss_kb});
}

Status EngineClient::send_log(const std::string& level, const std::string& msg) {
  return channel_.send(Log{level, msg});
}

uint64_t current_rss_kb() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return 0;
  char line[128] = {};
  const bool got = std::fgets(line, sizeof line, f) != nullptr;
  std::fclose(f);
  if (!got) return 0;
  // statm: "size resident shared ..." in pages.
  const std::string_view text(line);
  const auto space = text.find(' ');
  if (space == std::string_view::npos) return 0;
  const std::string_view rest = text.substr(space + 1);
  uint64_t resident = 0;
  auto [p, ec] = std::from_chars(rest.data(), rest.data() + rest.size(), resident);
  if (ec != std::errc()) return 0;
  const long page = ::sysconf(_SC_PAGESIZE);
  return resident * static_cast<uint64_t>(page > 0 ? page : 4096) / 1024u;
}

}  // namespace vn::shim
