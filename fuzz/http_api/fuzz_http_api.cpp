// libFuzzer target: arbitrary bytes as one TCP connection's worth of HTTP to the real HttpApi on
// a loopback port (httplib has no socket-free seam). The backend runs the real mode, camchain and
// bundle parsers. Invariant: no mutating backend call happens unless the input carries the token.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>

#include "app/event_bus.hpp"
#include "app/http_api.hpp"
#include "calibration/camchain.hpp"
#include "calibration/runner.hpp"
#include "core/config.hpp"

namespace {

constexpr const char* kToken = "fuzz-token-0123456789abcdef";

class ParsingBackend : public vn::app::ApiBackend {
 public:
  nlohmann::json health() override { return {{"mode", "optical_flow"}, {"flowQuality", 200}}; }
  std::string config_yaml() override { return vn::to_yaml(vn::Config{}); }
  vn::Status set_mode(const std::string& mode) override {
    mutations.fetch_add(1);
    auto m = vn::parse_mode(mode);
    if (!m) return tl::unexpected(m.error());
    return vn::ok();
  }
  vn::Status upload_camchain(const std::string& yaml) override {
    mutations.fetch_add(1);
    auto chain = vn::calibration::parse_camchain(yaml, nullptr);
    if (!chain) return tl::unexpected(chain.error());
    return vn::ok();
  }
  vn::Result<nlohmann::json> start_calibration(const std::string& bundle_json) override {
    mutations.fetch_add(1);
    auto bundle = vn::calibration::parse_bundle_json(bundle_json);
    if (!bundle) return tl::unexpected(bundle.error());
    return nlohmann::json{{"job", 1}, {"frames", bundle->frames.size()}};
  }
  std::atomic<int64_t> mutations{0};
};

struct Server {
  ParsingBackend backend;
  vn::app::EventBus bus;
  std::unique_ptr<vn::app::HttpApi> api;
};

Server& server() {
  static Server* s = [] {
    auto* srv = new Server();  // lives for the whole process (threads keep serving)
    vn::app::HttpApiOptions o;
    o.port = 0;
    o.token = kToken;
    o.max_small_body = 1024;
    o.max_camchain_body = 64 * 1024;
    o.max_bundle_body = 256 * 1024;
    o.sse_keepalive_ms = 20;
    srv->api = std::make_unique<vn::app::HttpApi>(o, srv->backend, srv->bus);
    if (!srv->api->start()) std::abort();
    return srv;
  }();
  return *s;
}

// Sends the input, half-closes, reads until the server closes; false if it stayed open (an
// event stream, or a slow server) past the idle timeout.
bool exchange(int port, const uint8_t* data, size_t size, std::string& response) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) std::abort();
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) std::abort();
  timeval tv{};
  tv.tv_usec = 300 * 1000;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  size_t sent = 0;
  while (sent < size) {
    const ssize_t n = ::send(fd, data + sent, size - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the server may close early (e.g. a refused oversized body)
    sent += static_cast<size_t>(n);
  }
  ::shutdown(fd, SHUT_WR);
  bool closed = false;
  char buf[4096];
  while (response.size() < (1u << 20)) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n == 0) {
      closed = true;
      break;
    }
    if (n < 0) break;
    response.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  return closed;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Server& s = server();
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const bool has_token = input.find(kToken) != std::string_view::npos;
  const int64_t before = s.backend.mutations.load();
  std::string response;
  const bool closed = exchange(s.api->port(), data, size, response);
  // Once the server has closed the connection every request on it has been handled.
  if (closed && !has_token && s.backend.mutations.load() != before) std::abort();
  if (!response.empty() && response.rfind("HTTP/1.", 0) != 0) std::abort();
  return 0;
}
