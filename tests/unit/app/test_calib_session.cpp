// The calibration wizard's endpoints and the live-view endpoints over real loopback sockets:
// the real HttpApi in front of a backend holding the real CalibrationSession, fed with frames
// the calibration simulator rendered of a board with known intrinsics.
#include <gtest/gtest.h>

#include <chrono>
#include <deque>
#include <mutex>
#include <opencv2/core.hpp>
#include <thread>

#include "app/calib_session.hpp"
#include "app/http_api.hpp"
#include "calibration/camchain.hpp"
#include "calibration/testing/board_view.hpp"

// After Eigen: httplib pulls in system headers whose macros break Eigen's declarations.
#include <httplib.h>

namespace vn::app {
namespace {

constexpr const char* kToken = "0123456789abcdef-test-token";

// TBB's pool is invisible to ThreadSanitizer: render and detect serially.
const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);
  return true;
}();

// Simulated board views (the true camera is sim::CameraIntrinsics' default: fx = fy = 400).
const calibration::testing::Session& views() {
  static const calibration::testing::Session s = [] {
    calibration::testing::SessionOptions o;
    o.frames = 8;
    o.frame_interval_s = 0.45;  // spread over the sweep: different places and tilts
    auto r = calibration::testing::simulate_session(o, 7);
    return r ? *r : calibration::testing::Session{};
  }();
  return s;
}

class SessionBackend : public ApiBackend {
 public:
  nlohmann::json health() override { return {{"cameraIntrinsicsLoaded", applied.load()}}; }
  std::string config_yaml() override { return ""; }
  Status set_mode(const std::string&) override { return ok(); }
  Status upload_camchain(const std::string& yaml) override {
    calibration::CamchainWarnings w;
    auto c = calibration::parse_camchain(yaml, &w);
    if (!c) return tl::unexpected(c.error());
    std::lock_guard lock(mutex);
    camchain = yaml;
    applied = true;
    return ok();
  }
  Result<nlohmann::json> start_calibration(const std::string&) override {
    return fail(ErrorCode::kUnavailable, "not here");
  }
  Result<LiveFrame> live_frame(std::optional<int64_t> t_ns) override {
    std::lock_guard lock(mutex);
    if (live.empty()) return fail(ErrorCode::kNotFound, "no camera frame yet");
    if (!t_ns) return live.back();
    for (const auto& f : live) {
      if (f.t_ns == *t_ns) return f;
    }
    return fail(ErrorCode::kNotFound, "frame t_ns={} is no longer kept", *t_ns);
  }
  Result<nlohmann::json> calibration_session_start(const std::string& body) override {
    auto grid = parse_session_start(body);
    if (!grid) return tl::unexpected(grid.error());
    CameraCalibration current;  // placeholder-like, with a mount the apply must keep
    current.T_body_cam.translation() = Vec3(0.01, 0.02, 0.03);
    current.timeshift_cam_imu_s = -0.025;
    return session.start(*grid, current);
  }
  Result<nlohmann::json> calibration_session_capture() override {
    if (session.current() == CalibSessionState::kIdle)
      return fail(ErrorCode::kUnavailable, "calibration session: not started");
    const auto& v = views();
    if (next >= v.images.size()) return fail(ErrorCode::kTimeout, "no more frames");
    Frame f;
    f.t_exposure_ns = v.t_cam_ns[next];
    f.gray = blank ? cv::Mat(v.images[next].size(), CV_8UC1, cv::Scalar(128)) : v.images[next];
    ++next;
    return session.capture(f);
  }
  Result<nlohmann::json> calibration_session_state() override { return session.state(); }
  Result<nlohmann::json> calibration_session_solve() override {
    auto st = session.solve(nullptr, [this](const nlohmann::json&) { solved = true; });
    if (!st) return tl::unexpected(st.error());
    return session.state();
  }
  Result<nlohmann::json> calibration_session_apply() override {
    auto yaml = session.camchain_for_apply();
    if (!yaml) return tl::unexpected(yaml.error());
    if (auto st = upload_camchain(*yaml); !st) return tl::unexpected(st.error());
    session.mark_applied();
    return nlohmann::json{{"ok", true}};
  }
  Status calibration_session_cancel() override { return session.cancel(); }

  std::mutex mutex;
  std::deque<LiveFrame> live;
  std::string camchain;
  std::atomic<bool> applied{false};
  std::atomic<bool> solved{false};
  CalibrationSession session;
  size_t next{0};
  bool blank{false};  // capture a frame with no board in it
};

class WizardApiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(views().images.size(), 8U) << "board simulation failed";
    HttpApiOptions o;
    o.port = 0;
    o.token = kToken;
    o.max_small_body = 256;
    api_ = std::make_unique<HttpApi>(o, backend_, bus_);
    ASSERT_TRUE(api_->start());
    client_ = std::make_unique<httplib::Client>("127.0.0.1", api_->port());
    client_->set_read_timeout(30, 0);
  }
  void TearDown() override { api_->stop(); }
  httplib::Headers auth() const { return {{"Authorization", std::string("Bearer ") + kToken}}; }
  httplib::Result post(const std::string& path, const std::string& body = "{}") {
    return client_->Post(path, auth(), body, "application/json");
  }
  static std::string reason(const httplib::Result& r) {
    return nlohmann::json::parse(r->body, nullptr, false).value("reason", std::string());
  }

  SessionBackend backend_;
  EventBus bus_;
  std::unique_ptr<HttpApi> api_;
  std::unique_ptr<httplib::Client> client_;
};

TEST_F(WizardApiTest, LiveViewIs404JsonBeforeAFrameThenJpegAndFeatures) {
  auto r = client_->Get("/api/v1/frame");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(reason(r), "no camera frame yet");
  r = client_->Get("/api/v1/features");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);

  LiveFrame a;
  a.t_ns = 1000;
  a.width = 320;
  a.height = 240;
  a.jpeg = "\xff\xd8jpeg-a";
  a.points = {{10.5, 20.25}, {300.0, 200.0}};
  a.features_available = true;
  LiveFrame b = a;
  b.t_ns = 2000;
  b.jpeg = "\xff\xd8jpeg-b";
  b.points = {{1.0, 2.0}};
  backend_.live = {a, b};

  r = client_->Get("/api/v1/frame");  // no token needed for the GETs
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("Content-Type"), "image/jpeg");
  EXPECT_EQ(r->get_header_value("X-Frame-T-Ns"), "2000");
  EXPECT_EQ(r->body, b.jpeg);
  r = client_->Get("/api/v1/features?t_ns=1000");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200);
  const auto j = nlohmann::json::parse(r->body);
  EXPECT_EQ(j["t_ns"], 1000);
  EXPECT_EQ(j["width"], 320);
  EXPECT_EQ(j["height"], 240);
  ASSERT_EQ(j["points"].size(), 2U);
  EXPECT_DOUBLE_EQ(j["points"][0][0].get<double>(), 10.5);
  EXPECT_DOUBLE_EQ(j["points"][0][1].get<double>(), 20.25);
  r = client_->Get("/api/v1/frame?t_ns=1000");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body, a.jpeg);
  r = client_->Get("/api/v1/frame?t_ns=3000");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(reason(r), "frame t_ns=3000 is no longer kept");
  r = client_->Get("/api/v1/features?t_ns=12abc");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(reason(r), "t_ns must be an integer (ns)");
}

TEST_F(WizardApiTest, SessionCallsNeedTheTokenAndAreSizeCapped) {
  for (const char* path :
       {"/api/v1/calibration/session", "/api/v1/calibration/session/capture",
        "/api/v1/calibration/session/solve", "/api/v1/calibration/session/apply"}) {
    auto r = client_->Post(path, "{}", "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << path;
    EXPECT_EQ(reason(r), "missing or wrong bearer token") << path;
  }
  auto r = client_->Delete("/api/v1/calibration/session");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_EQ(backend_.session.current(), CalibSessionState::kIdle);

  r = post("/api/v1/calibration/session", std::string(300, ' '));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413);
  EXPECT_EQ(backend_.session.current(), CalibSessionState::kIdle);

  r = post("/api/v1/calibration/session",
           R"({"target": {"tagCols": 6, "tagRows": 0, "tagSize": 0.05, "tagSpacing": 0.3}})");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(reason(r).find("target"), std::string::npos) << reason(r);
  r = post("/api/v1/calibration/session", R"({"target": {"tagCols": 6}})");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(reason(r), "target.tagRows: missing or not an integer");
  r = post("/api/v1/calibration/session", "not json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  // The state GET is read-only: no token.
  r = client_->Get("/api/v1/calibration/session");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(nlohmann::json::parse(r->body)["state"], "idle");
}

TEST_F(WizardApiTest, StateMachineRefusesOutOfOrderCallsWithTheReason) {
  auto r = post("/api/v1/calibration/session/capture");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(reason(r), "calibration session: not started");
  r = post("/api/v1/calibration/session/solve");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_NE(reason(r).find("not started"), std::string::npos);
  r = post("/api/v1/calibration/session/apply");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(reason(r), "calibration session: nothing to apply (state idle)");
  r = client_->Delete("/api/v1/calibration/session", auth());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(reason(r), "calibration session: none open");

  r = post("/api/v1/calibration/session",
           R"({"target": {"tagCols": 6, "tagRows": 6, "tagSize": 0.05, "tagSpacing": 0.3}})");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(nlohmann::json::parse(r->body)["state"], "capturing");
  // An empty view is captured but does not count.
  backend_.blank = true;
  r = post("/api/v1/calibration/session/capture");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  auto j = nlohmann::json::parse(r->body);
  EXPECT_EQ(j["tagCount"], 0);
  EXPECT_EQ(j["accepted"], false);
  EXPECT_TRUE(j["reason"].is_string());
  EXPECT_EQ(j["session"]["acceptedFrames"], 0);
  backend_.blank = false;
  for (int i = 0; i < 3; ++i) {
    r = post("/api/v1/calibration/session/capture");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
  }
  // 3 good frames of the 5 the runner needs: refused, naming the counts.
  r = post("/api/v1/calibration/session/solve");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(
      reason(r),
      "calibration session: only 3 of 4 captured frames show >= 8 board tags; need 5 to solve");
  j = nlohmann::json::parse(client_->Get("/api/v1/calibration/session")->body);
  EXPECT_EQ(j["state"], "capturing");
  EXPECT_EQ(j["frameCount"], 4);
  ASSERT_FALSE(j["guidance"].empty());
  EXPECT_EQ(j["guidance"][0], "Capture 2 more frame(s) with the board in view (3 of 5).");
  // Cancel drops everything.
  r = client_->Delete("/api/v1/calibration/session", auth());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  j = nlohmann::json::parse(client_->Get("/api/v1/calibration/session")->body);
  EXPECT_EQ(j["state"], "idle");
  EXPECT_EQ(j["frameCount"], 0);
}

TEST_F(WizardApiTest, CapturesSolvesAndAppliesTheTrueIntrinsics) {
  auto r = post("/api/v1/calibration/session",
                R"({"target": {"tagCols": 6, "tagRows": 6, "tagSize": 0.05, "tagSpacing": 0.3}})");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  nlohmann::json j;
  std::vector<double> covered;
  for (int i = 0; i < 8; ++i) {
    r = post("/api/v1/calibration/session/capture");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    j = nlohmann::json::parse(r->body);
    // Detections carry ids and 4 corners on the image (a corner may sit a pixel past the edge).
    for (const auto& t : j["tags"]) {
      ASSERT_EQ(t["corners"].size(), 4U);
      EXPECT_GE(t["id"].get<int>(), 0);
      EXPECT_LT(t["id"].get<int>(), 36);
      for (const auto& c : t["corners"]) {
        EXPECT_GT(c[0].get<double>(), -2.0);
        EXPECT_LT(c[0].get<double>(), 642.0);
        EXPECT_GT(c[1].get<double>(), -2.0);
        EXPECT_LT(c[1].get<double>(), 482.0);
      }
    }
    EXPECT_EQ(j["tagCount"].get<size_t>(), j["tags"].size());
    covered.push_back(j["session"]["coverage"]["coveredFraction"].get<double>());
  }
  // Coverage only grows, and the session counted what each capture said.
  for (size_t i = 1; i < covered.size(); ++i) EXPECT_GE(covered[i], covered[i - 1]);
  EXPECT_GT(covered.back(), 0.3);
  const int accepted = j["session"]["acceptedFrames"].get<int>();
  ASSERT_GE(accepted, 5) << j.dump();

  r = post("/api/v1/calibration/session/solve");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  // A second solve while one runs (or right after: then it is solved) is not a new job.
  for (int i = 0; i < 600 && !backend_.solved; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(backend_.solved.load());
  j = nlohmann::json::parse(client_->Get("/api/v1/calibration/session")->body);
  ASSERT_EQ(j["state"], "solved") << j.dump();
  EXPECT_EQ(j["progress"]["stage"], "done");
  const auto& res = j["result"];
  EXPECT_NEAR(res["fx"].get<double>(), 400.0, 4.0);
  EXPECT_NEAR(res["fy"].get<double>(), 400.0, 4.0);
  EXPECT_NEAR(res["cx"].get<double>(), 319.5, 4.0);
  EXPECT_NEAR(res["cy"].get<double>(), 239.5, 4.0);
  EXPECT_LT(res["reprojectionRmsPx"].get<double>(), 0.5);
  EXPECT_TRUE(res["timeshiftCamImuS"].is_null());  // not observable from stills
  EXPECT_FALSE(backend_.applied.load());           // solving writes nothing

  r = post("/api/v1/calibration/session/apply");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_TRUE(backend_.applied.load());
  calibration::CamchainWarnings w;
  auto chain = calibration::parse_camchain(backend_.camchain, &w);
  ASSERT_TRUE(chain) << chain.error().message;
  const auto& c = chain->cameras.front().calibration;
  EXPECT_NEAR(c.fx, res["fx"].get<double>(), 1e-9);
  // The mount and time offset in use are kept.
  EXPECT_NEAR(c.timeshift_cam_imu_s, -0.025, 1e-12);
  EXPECT_NEAR(c.T_body_cam.translation().z(), 0.03, 1e-12);
  EXPECT_EQ(backend_.session.current(), CalibSessionState::kIdle);
}

TEST(CalibSession, CaptureRefusesAFrameOfAnotherSizeAndAStaleFrame) {
  CalibrationSession s;
  ASSERT_TRUE(s.start(std::nullopt, CameraCalibration{}));
  Frame f;
  f.t_exposure_ns = 10;
  f.gray = cv::Mat(480, 640, CV_8UC1, cv::Scalar(100));
  ASSERT_TRUE(s.capture(f));
  auto r = s.capture(f);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "calibration session: no new camera frame since the last capture");
  f.t_exposure_ns = 20;
  f.gray = cv::Mat(240, 320, CV_8UC1, cv::Scalar(100));
  r = s.capture(f);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message,
            "calibration session: frame is 320x240 px but the session's frames are 640x480");
  f.gray = cv::Mat(480, 640, CV_8UC3);
  r = s.capture(f);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message, "calibration session: the camera frame is not 8-bit gray");
}

}  // namespace
}  // namespace vn::app
