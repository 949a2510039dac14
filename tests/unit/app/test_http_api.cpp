// The HTTP API over real loopback sockets with cpp-httplib's client.
#include <gtest/gtest.h>
#include <httplib.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "app/http_api.hpp"
#include "core/fs.hpp"

namespace vn::app {
namespace {

constexpr const char* kToken = "0123456789abcdef-test-token";

class FakeBackend : public ApiBackend {
 public:
  nlohmann::json health() override { return {{"flowQuality", 123}, {"mode", mode}}; }
  std::string config_yaml() override { return "mode: " + mode + "\n"; }
  Status set_mode(const std::string& m) override {
    std::lock_guard lock(mutex);
    if (m == "vio") return fail(ErrorCode::kUnavailable, "mode 'vio': the built-in VIO engine is not built yet");
    if (m != "off" && m != "optical_flow") return fail(ErrorCode::kInvalidArgument, "unknown mode '{}'", m);
    mode = m;
    return ok();
  }
  Status upload_camchain(const std::string& yaml) override {
    if (yaml.find("cam0") == std::string::npos) return fail(ErrorCode::kParse, "camchain: no cam0");
    last_camchain = yaml;
    return ok();
  }
  Result<nlohmann::json> start_calibration(const std::string& bundle) override {
    if (bundle.empty()) return fail(ErrorCode::kInvalidArgument, "empty bundle");
    return nlohmann::json{{"job", 1}};
  }
  std::mutex mutex;
  std::string mode{"off"};
  std::string last_camchain;
};

class HttpApiTest : public ::testing::Test {
 protected:
  void SetUp() override { start(kToken); }
  void TearDown() override { api_->stop(); }
  void start(const std::string& token, const std::string& web_root = "") {
    if (api_) api_->stop();
    HttpApiOptions o;
    o.port = 0;
    o.token = token;
    o.web_root = web_root;
    o.max_small_body = 256;
    o.sse_keepalive_ms = 50;
    api_ = std::make_unique<HttpApi>(o, backend_, bus_);
    ASSERT_TRUE(api_->start());
    client_ = std::make_unique<httplib::Client>("127.0.0.1", api_->port());
    client_->set_read_timeout(5, 0);
  }
  httplib::Headers auth() const { return {{"Authorization", std::string("Bearer ") + kToken}}; }

  FakeBackend backend_;
  EventBus bus_;
  std::unique_ptr<HttpApi> api_;
  std::unique_ptr<httplib::Client> client_;
};

TEST_F(HttpApiTest, HealthAndConfigNeedNoToken) {
  auto r = client_->Get("/api/v1/health");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(nlohmann::json::parse(r->body)["flowQuality"], 123);
  r = client_->Get("/api/v1/config");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body, "mode: off\n");
}

TEST_F(HttpApiTest, MutatingCallsNeedTheBearerToken) {
  auto r = client_->Post("/api/v1/mode", R"({"mode":"optical_flow"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_EQ(backend_.mode, "off");
  r = client_->Post("/api/v1/mode", {{"Authorization", "Bearer wrong-token-wrong-token"}}, R"({"mode":"optical_flow"})",
                    "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = client_->Post("/api/v1/mode", auth(), R"({"mode":"optical_flow"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(backend_.mode, "optical_flow");
}

TEST_F(HttpApiTest, RefusedCallsCarryTheReason) {
  auto r = client_->Post("/api/v1/mode", auth(), R"({"mode":"vio"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  const auto j = nlohmann::json::parse(r->body);
  EXPECT_EQ(j["error"], true);
  EXPECT_EQ(j["reason"], "mode 'vio': the built-in VIO engine is not built yet");
  EXPECT_EQ(backend_.mode, "off");

  r = client_->Post("/api/v1/mode", auth(), R"({"mood":"off"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  r = client_->Post("/api/v1/mode", auth(), "not json", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  r = client_->Put("/api/v1/calibration/camchain", auth(), "garbage: 1", "application/yaml");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(nlohmann::json::parse(r->body)["reason"], "camchain: no cam0");
}

TEST_F(HttpApiTest, BodiesAreSizeCapped) {
  const std::string big(300, 'x');
  auto r = client_->Post("/api/v1/mode", auth(), R"({"mode":")" + big + R"("})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413);
  EXPECT_NE(nlohmann::json::parse(r->body)["reason"].get<std::string>().find("limit"), std::string::npos);
}

TEST_F(HttpApiTest, CalibrationAndCamchainRoutes) {
  auto r = client_->Put("/api/v1/calibration/camchain", auth(), "cam0:\n  camera_model: pinhole\n", "application/yaml");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_NE(backend_.last_camchain.find("pinhole"), std::string::npos);
  r = client_->Post("/api/v1/calibration", auth(), R"({"frames":[]})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202);
  EXPECT_EQ(nlohmann::json::parse(r->body)["job"], 1);
}

TEST_F(HttpApiTest, UnknownApiPathIsJson404) {
  auto r = client_->Get("/api/v1/nope");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(nlohmann::json::parse(r->body)["reason"], "no such endpoint: /api/v1/nope");
}

TEST_F(HttpApiTest, NoTokenConfiguredRefusesMutations) {
  start("");
  auto r = client_->Post("/api/v1/mode", auth(), R"({"mode":"optical_flow"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  EXPECT_EQ(backend_.mode, "off");
}

TEST_F(HttpApiTest, EventStreamDeliversPublishedEvents) {
  std::string received;
  std::atomic<bool> got{false};
  std::thread reader([&] {
    httplib::Client c("127.0.0.1", api_->port());
    c.set_read_timeout(5, 0);
    c.Get("/api/v1/events", [&](const char* data, size_t len) {
      received.append(data, len);
      if (received.find("event: calibration_progress") != std::string::npos &&
          received.find("\n\n", received.find("event: calibration_progress")) != std::string::npos) {
        got = true;
        return false;  // close the stream
      }
      return true;
    });
  });
  // Publish until the reader has connected and seen one (it may subscribe after the first).
  for (int i = 0; i < 200 && !got; ++i) {
    bus_.publish({Topic::kCalibrationProgress, {{"stage", "detect"}, {"percent", 40}}, i});
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  reader.join();
  ASSERT_TRUE(got.load()) << received;
  EXPECT_NE(received.find(R"(data: {"percent":40,"stage":"detect"})"), std::string::npos) << received;
}

TEST_F(HttpApiTest, ServesStaticFiles) {
  const auto dir = std::filesystem::temp_directory_path() / ("vn_web_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_file_atomic(dir / "index.html", "<h1>vision-nav</h1>"));
  start(kToken, dir.string());
  auto r = client_->Get("/index.html");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body, "<h1>vision-nav</h1>");
  std::filesystem::remove_all(dir);
}

TEST(TokenFile, RefusesWorldReadableAndShortTokens) {
  const auto dir = std::filesystem::temp_directory_path() / ("vn_tok_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = (dir / "token").string();
  ASSERT_TRUE(write_file_atomic(path, std::string(kToken) + "\n"));
  ::chmod(path.c_str(), 0644);
  auto t = load_token_file(path);
  ASSERT_FALSE(t);
  EXPECT_NE(t.error().message.find("chmod 600"), std::string::npos);
  ::chmod(path.c_str(), 0600);
  t = load_token_file(path);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(*t, kToken);
  ASSERT_TRUE(write_file_atomic(path, "short\n"));
  ::chmod(path.c_str(), 0600);
  EXPECT_FALSE(load_token_file(path));
  EXPECT_FALSE(load_token_file((dir / "missing").string()));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vn::app
