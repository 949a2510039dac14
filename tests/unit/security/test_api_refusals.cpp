// The HTTP API's refusals over real loopback sockets: where it listens by default, which calls
// need the bearer token (every mutating one, with every way of getting the header wrong), and the
// per-route body caps. A counting backend proves a refused call never reaches the service.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <string>
#include <vector>

#include "app/http_api.hpp"
#include "core/config.hpp"

namespace vn::app {
namespace {

constexpr const char* kToken = "security-test-token-0123456789";

class CountingBackend : public ApiBackend {
 public:
  nlohmann::json health() override { return {{"mode", "off"}}; }
  std::string config_yaml() override { return "mode: off\n"; }
  Status set_mode(const std::string&) override {
    ++mutations;
    return ok();
  }
  Status upload_camchain(const std::string&) override {
    ++mutations;
    return ok();
  }
  Result<nlohmann::json> start_calibration(const std::string&) override {
    ++mutations;
    return nlohmann::json{{"job", 1}};
  }
  std::atomic<int> mutations{0};
};

struct Route {
  const char* method;
  const char* path;
  const char* body;
};
const std::vector<Route> kMutatingRoutes = {
    {"POST", "/api/v1/mode", R"({"mode":"off"})"},
    {"PUT", "/api/v1/calibration/camchain", "cam0: {}\n"},
    {"POST", "/api/v1/calibration", R"({"frames":[]})"},
};

httplib::Result send(httplib::Client& c, const Route& r, const httplib::Headers& h,
                     const std::string& body) {
  if (std::string(r.method) == "PUT") return c.Put(r.path, h, body, "application/octet-stream");
  return c.Post(r.path, h, body, "application/json");
}

// True when a TCP connect to addr:port succeeds.
bool connects(const char* addr, int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(static_cast<uint16_t>(port));
  ::inet_pton(AF_INET, addr, &sa.sin_addr);
  const bool ok = ::connect(fd, reinterpret_cast<const sockaddr*>(&sa), sizeof sa) == 0;
  ::close(fd);
  return ok;
}

class ApiSecurity : public ::testing::Test {
 protected:
  void start(HttpApiOptions o) {
    o.port = 0;
    api_ = std::make_unique<HttpApi>(o, backend_, bus_);
    ASSERT_TRUE(api_->start());
    client_ = std::make_unique<httplib::Client>("127.0.0.1", api_->port());
    client_->set_read_timeout(5, 0);
  }
  void TearDown() override {
    if (api_) api_->stop();
  }
  CountingBackend backend_;
  EventBus bus_;
  std::unique_ptr<HttpApi> api_;
  std::unique_ptr<httplib::Client> client_;
};

TEST_F(ApiSecurity, DefaultsListenOnLoopbackOnly) {
  EXPECT_EQ(HttpApiOptions{}.bind, "127.0.0.1");
  EXPECT_EQ(Config{}.http.bind, "127.0.0.1");
  start(HttpApiOptions{});
  EXPECT_TRUE(connects("127.0.0.1", api_->port()));
  // 127.0.0.2 is another address on lo: a wildcard or any-address bind would accept it.
  EXPECT_FALSE(connects("127.0.0.2", api_->port()));
}

TEST_F(ApiSecurity, WildcardBindOnlyWhenConfigured) {
  HttpApiOptions o;
  o.bind = "0.0.0.0";
  start(o);
  EXPECT_TRUE(connects("127.0.0.2", api_->port()));
}

TEST_F(ApiSecurity, EveryMutatingRouteRefusesAMissingOrWrongToken) {
  HttpApiOptions o;
  o.token = kToken;
  start(o);
  const std::string t = kToken;
  std::string flipped = t;
  flipped.back() = flipped.back() == '9' ? '8' : '9';
  const std::vector<httplib::Headers> wrong = {
      {},                                                // no header
      {{"Authorization", "Bearer"}},                     // scheme only
      {{"Authorization", "Bearer "}},                    // empty token
      {{"Authorization", t}},                            // token without the scheme
      {{"Authorization", "Basic " + t}},                 // another scheme
      {{"Authorization", "bearer " + t + "x"}},          // token plus one character
      {{"Authorization", "Bearer " + t.substr(0, 10)}},  // a prefix of the token
      {{"Authorization", "Bearer " + flipped}},          // same length, last byte differs
      {{"X-Api-Token", t}},                              // the right token in another header
  };
  for (const auto& r : kMutatingRoutes) {
    for (size_t i = 0; i < wrong.size(); ++i) {
      auto res = send(*client_, r, wrong[i], r.body);
      ASSERT_TRUE(res) << r.path;
      EXPECT_EQ(res->status, 401) << r.method << " " << r.path << " header set " << i;
    }
  }
  EXPECT_EQ(backend_.mutations.load(), 0);
  for (const auto& r : kMutatingRoutes) {
    auto res = send(*client_, r, {{"Authorization", "Bearer " + t}}, r.body);
    ASSERT_TRUE(res) << r.path;
    EXPECT_TRUE(res->status == 200 || res->status == 202) << r.path << " " << res->status;
  }
  EXPECT_EQ(backend_.mutations.load(), 3);
}

TEST_F(ApiSecurity, WithoutAConfiguredTokenEveryMutationIsRefused) {
  start(HttpApiOptions{});  // token empty
  for (const auto& r : kMutatingRoutes) {
    // Even an empty bearer value must not match the empty configured token.
    for (const httplib::Headers& h :
         {httplib::Headers{}, httplib::Headers{{"Authorization", "Bearer "}}}) {
      auto res = send(*client_, r, h, r.body);
      ASSERT_TRUE(res);
      EXPECT_EQ(res->status, 403) << r.path;
    }
  }
  EXPECT_EQ(backend_.mutations.load(), 0);
  // Reads stay open.
  auto res = client_->Get("/api/v1/health");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(ApiSecurity, EveryRouteCapsItsBody) {
  HttpApiOptions o;
  o.token = kToken;
  o.max_small_body = 100;
  o.max_camchain_body = 1000;
  o.max_bundle_body = 5000;
  start(o);
  const httplib::Headers auth = {{"Authorization", std::string("Bearer ") + kToken}};
  const std::vector<size_t> caps = {o.max_small_body, o.max_camchain_body, o.max_bundle_body};
  for (size_t i = 0; i < kMutatingRoutes.size(); ++i) {
    const auto& r = kMutatingRoutes[i];
    const int before = backend_.mutations.load();
    auto over = send(*client_, r, auth, std::string(caps[i] + 1, ' '));
    ASSERT_TRUE(over) << r.path;
    EXPECT_EQ(over->status, 413) << r.path;
    EXPECT_EQ(backend_.mutations.load(), before)
        << r.path << ": an oversized body reached the backend";
    // A body of exactly the cap passes the size check (the backend sees it).
    std::string at_cap = r.body;
    at_cap.resize(caps[i], ' ');
    auto at = send(*client_, r, auth, at_cap);
    ASSERT_TRUE(at) << r.path;
    EXPECT_NE(at->status, 413) << r.path;
    EXPECT_EQ(backend_.mutations.load(), before + 1) << r.path;
  }
  // Above the largest cap httplib refuses before any route runs.
  auto huge = client_->Post("/api/v1/calibration", auth, std::string(o.max_bundle_body + 1, ' '),
                            "application/json");
  ASSERT_TRUE(huge);
  EXPECT_EQ(huge->status, 413);
  EXPECT_EQ(backend_.mutations.load(), 3);
}

TEST_F(ApiSecurity, ReadRoutesDoNotAcceptMutatingMethods) {
  HttpApiOptions o;
  o.token = kToken;
  start(o);
  const httplib::Headers auth = {{"Authorization", std::string("Bearer ") + kToken}};
  for (const char* path : {"/api/v1/health", "/api/v1/config"}) {
    auto res = client_->Post(path, auth, "{}", "application/json");
    ASSERT_TRUE(res);
    EXPECT_GE(res->status, 400) << path;
  }
  auto get_mode = client_->Get("/api/v1/mode?mode=off", auth);
  ASSERT_TRUE(get_mode);
  EXPECT_GE(get_mode->status, 400);
  EXPECT_EQ(backend_.mutations.load(), 0);
}

// Found by fuzz_http_api: a path that is not UTF-8 made the 404 reason throw inside json::dump on
// a server thread, which terminated the whole service. It must answer and keep serving.
TEST_F(ApiSecurity, NonUtf8InputIsAnsweredAndTheServerKeepsServing) {
  HttpApiOptions o;
  o.token = kToken;
  start(o);
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(static_cast<uint16_t>(api_->port()));
  ::inet_pton(AF_INET, "127.0.0.1", &sa.sin_addr);
  ASSERT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&sa), sizeof sa), 0);
  const std::string req =
      "GET /api/v\xc3\x31/nope HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  ASSERT_EQ(::send(fd, req.data(), req.size(), MSG_NOSIGNAL), static_cast<ssize_t>(req.size()));
  std::string resp;
  char buf[1024];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;)
    resp.append(buf, static_cast<size_t>(n));
  ::close(fd);
  EXPECT_EQ(resp.rfind("HTTP/1.1 404", 0), 0u) << resp;
  EXPECT_NE(resp.find("no such endpoint"), std::string::npos) << resp;
  auto res = client_->Get("/api/v1/health");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

}  // namespace
}  // namespace vn::app
