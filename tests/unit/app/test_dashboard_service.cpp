// The dashboard's live view and calibration wizard through the real service on the simulator
// (real estimator, real HTTP API on loopback): the points /api/v1/features serves are the flow
// estimator's tracked features on the very frame /api/v1/frame serves, and a wizard run on the
// simulator's board ends with the calibration applied (cameraIntrinsicsLoaded true).
#include <gtest/gtest.h>
#include <turbojpeg.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <thread>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "support/small_sim.hpp"

// After Eigen: httplib pulls in system headers whose macros break Eigen's declarations.
#include <httplib.h>

namespace vn::app {
namespace {

using namespace std::chrono_literals;
constexpr const char* kToken = "dashboard-service-test-token";

// TBB's pool is invisible to ThreadSanitizer: render and detect serially.
const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);
  return true;
}();

// Polls `fn` until true; the bound only keeps a broken build from hanging (not a speed check).
template <typename Fn>
bool wait_for(Fn fn, std::chrono::seconds bound) {
  const auto end = std::chrono::steady_clock::now() + bound;
  while (std::chrono::steady_clock::now() < end) {
    if (fn()) return true;
    std::this_thread::sleep_for(50ms);
  }
  return fn();
}

struct Rig {
  std::filesystem::path dir;
  std::unique_ptr<SimWorld> world;
  std::unique_ptr<SimFcRig> fc;
  std::unique_ptr<Service> service;
  std::unique_ptr<httplib::Client> client;
};

// The small world, at 320×240 for the wizard (board tags need ~4 px per bit).
// camera_stills: drop the simulator's board view, so captures take the camera's own frames
// (the path real hardware takes: a still handed over by the capture thread).
void make_rig(Rig& rig, bool wizard_size, bool camera_stills = false) {
  std::string tmpl = (std::filesystem::temp_directory_path() / "vn_dash_XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  rig.dir = tmpl;
  auto wo = vn::testing::small_world_options(120.0);
  if (wizard_size) {
    wo.sim.camera.width = 320;
    wo.sim.camera.height = 240;
    wo.sim.camera.fx = wo.sim.camera.fy = 200.0;
    wo.sim.camera.cx = 159.5;
    wo.sim.camera.cy = 119.5;
  }
  auto world = SimWorld::create(wo);
  ASSERT_TRUE(world) << world.error().message;
  rig.world = std::move(*world);
  mavlink::SimFcOptions fo;
  fo.firmware = mavlink::Firmware::kArduPilot;
  auto fc = SimFcRig::start(fo, *rig.world);
  ASSERT_TRUE(fc) << fc.error().message;
  rig.fc = std::move(*fc);
  Config config = vn::testing::small_flow_config(rig.fc->companion_url(), rig.dir);
  config.camera.width = wo.sim.camera.width;
  config.camera.height = wo.sim.camera.height;
  auto so = vn::testing::sim_service_options(config, *rig.world, kToken);
  if (camera_stills) {
    so.sources = [factory = so.sources](const Config& c) -> Result<ServiceSources> {
      auto made = factory(c);
      if (made) made->calibration_frame = nullptr;
      return made;
    };
  }
  rig.service = std::make_unique<Service>(std::move(so));
  ASSERT_TRUE(rig.service->start());
  rig.client = std::make_unique<httplib::Client>("127.0.0.1", rig.service->http_port());
  rig.client->set_read_timeout(30, 0);
}

void drop_rig(Rig& rig) {
  if (rig.service) rig.service->stop();
  if (rig.fc) rig.fc->stop();
  std::filesystem::remove_all(rig.dir);
}

TEST(DashboardService, LiveViewServesTheTrackedFeaturesOfTheServedFrame) {
  Rig rig;
  make_rig(rig, false);
  // Nobody asked yet: nothing was encoded, however long the pipeline has run.
  ASSERT_TRUE(wait_for([&] { return rig.service->pipeline_stats().outputs > 20; }, 60s));
  auto r = rig.client->Get("/api/v1/frame");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_EQ(nlohmann::json::parse(r->body)["reason"],
            "no camera frame yet: the live view starts with the next estimated frame");

  nlohmann::json f;
  ASSERT_TRUE(wait_for(
      [&] {
        auto g = rig.client->Get("/api/v1/features");
        if (!g || g->status != 200) return false;
        f = nlohmann::json::parse(g->body);
        return f["points"].size() >= 20;
      },
      30s))
      << f.dump();
  EXPECT_EQ(f["width"], vn::testing::kSmallWidth);  // already ≤ 320 px: not scaled
  EXPECT_EQ(f["height"], vn::testing::kSmallHeight);
  EXPECT_EQ(f["featuresAvailable"], true);
  for (const auto& p : f["points"]) {
    EXPECT_GE(p[0].get<double>(), 0.0);
    EXPECT_LT(p[0].get<double>(), vn::testing::kSmallWidth);
    EXPECT_GE(p[1].get<double>(), 0.0);
    EXPECT_LT(p[1].get<double>(), vn::testing::kSmallHeight);
  }
  // The image of that very frame (kept for a few frames) is a JPEG of that size.
  const std::string t = std::to_string(f["t_ns"].get<int64_t>());
  r = rig.client->Get("/api/v1/frame?t_ns=" + t);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("X-Frame-T-Ns"), t);
  // Decoded with libturbojpeg (cv::imdecode initialises GDAL, whose own locks TSan flags).
  tjhandle tj = tjInitDecompress();
  ASSERT_NE(tj, nullptr);
  int w = 0, h = 0, sub = 0, space = 0;
  auto* bytes = reinterpret_cast<unsigned char*>(r->body.data());
  const auto size = static_cast<unsigned long>(r->body.size());  // NOLINT(google-runtime-int)
  ASSERT_EQ(tjDecompressHeader3(tj, bytes, size, &w, &h, &sub, &space), 0);
  EXPECT_EQ(w, vn::testing::kSmallWidth);
  EXPECT_EQ(h, vn::testing::kSmallHeight);
  cv::Mat img(h, w, CV_8UC1);
  ASSERT_EQ(tjDecompress2(tj, bytes, size, img.data, w, 0, h, TJPF_GRAY, 0), 0);
  tjDestroy(tj);
  // Tracked features sit on texture: the image has contrast around them.
  cv::Scalar mean, stddev;
  cv::meanStdDev(img, mean, stddev);
  EXPECT_GT(stddev[0], 5.0);
  drop_rig(rig);
}

TEST(DashboardService, WithoutABoardViewCaptureTakesTheCamerasOwnFrame) {
  Rig rig;
  make_rig(rig, false, true);
  const httplib::Headers auth = {{"Authorization", std::string("Bearer ") + kToken}};
  ASSERT_TRUE(wait_for([&] { return rig.service->pipeline_stats().frames_captured > 5; }, 60s));
  auto r = rig.client->Post("/api/v1/calibration/session", auth, "{}", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  int64_t last_t = 0;
  for (int i = 0; i < 2; ++i) {
    r = rig.client->Post("/api/v1/calibration/session/capture", auth, "", "application/json");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    const auto j = nlohmann::json::parse(r->body);
    // The simulated ground has no board: captured, not accepted, with the detector's reason.
    EXPECT_EQ(j["width"], vn::testing::kSmallWidth);
    EXPECT_EQ(j["height"], vn::testing::kSmallHeight);
    EXPECT_EQ(j["accepted"], false);
    EXPECT_TRUE(j["reason"].is_string());
    EXPECT_GT(j["tNs"].get<int64_t>(), last_t);  // a fresh frame each time
    last_t = j["tNs"].get<int64_t>();
  }
  r = rig.client->Post("/api/v1/calibration/session/solve", auth, "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(
      nlohmann::json::parse(r->body)["reason"],
      "calibration session: only 0 of 2 captured frames show >= 8 board tags; need 5 to solve");
  drop_rig(rig);
}

TEST(DashboardService, WizardOnTheSimulatedBoardAppliesTheCalibration) {
  Rig rig;
  make_rig(rig, true);
  const httplib::Headers auth = {{"Authorization", std::string("Bearer ") + kToken}};
  ASSERT_TRUE(wait_for(
      [&] {
        auto h = rig.client->Get("/api/v1/health");
        return h && h->status == 200 &&
               nlohmann::json::parse(h->body)["cameraIntrinsicsLoaded"] == false;
      },
      30s));
  // Capture before start: refused with the reason.
  auto r = rig.client->Post("/api/v1/calibration/session/capture", auth, "", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(nlohmann::json::parse(r->body)["reason"],
            "calibration session: not started (POST /api/v1/calibration/session first)");
  r = rig.client->Post("/api/v1/calibration/session", auth, "{}", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  int accepted = 0;
  for (int i = 0; i < 8; ++i) {
    r = rig.client->Post("/api/v1/calibration/session/capture", auth, "", "application/json");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    const auto j = nlohmann::json::parse(r->body);
    EXPECT_EQ(j["width"], 320);
    accepted = j["session"]["acceptedFrames"].get<int>();
  }
  ASSERT_GE(accepted, 5);
  r = rig.client->Post("/api/v1/calibration/session/solve", auth, "", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 202) << r->body;
  nlohmann::json s;
  ASSERT_TRUE(wait_for(
      [&] {
        s = nlohmann::json::parse(rig.client->Get("/api/v1/calibration/session")->body);
        return s["state"] != "solving";
      },
      120s));
  ASSERT_EQ(s["state"], "solved") << s.dump();
  EXPECT_NEAR(s["result"]["fx"].get<double>(), 200.0, 3.0);
  EXPECT_NEAR(s["result"]["fy"].get<double>(), 200.0, 3.0);
  EXPECT_FALSE(std::filesystem::exists(rig.service->camchain_path()));  // nothing written yet
  r = rig.client->Post("/api/v1/calibration/session/apply", auth, "", "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_TRUE(std::filesystem::exists(rig.service->camchain_path()));
  EXPECT_NEAR(rig.service->calibration().fx, s["result"]["fx"].get<double>(), 1e-9);
  EXPECT_FALSE(rig.service->calibration().placeholder);
  ASSERT_TRUE(wait_for(
      [&] {
        auto h = rig.client->Get("/api/v1/health");
        return h && h->status == 200 &&
               nlohmann::json::parse(h->body)["cameraIntrinsicsLoaded"] == true;
      },
      30s));
  drop_rig(rig);
}

}  // namespace
}  // namespace vn::app
