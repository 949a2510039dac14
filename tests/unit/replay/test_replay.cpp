// Replay of a simulator-written dataset through the optical-flow estimator: counts, error
// figures against the dataset's ground truth, progress, JSON and SVG output.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "app/replay.hpp"
#include "app/sim_run.hpp"
#include "sim/simulator.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;

sim::SimOptions flight() {
  sim::SimOptions o;
  o.seed = 11;
  o.trajectory = "straight";
  o.duration_s = 3.0;
  o.speed_m_s = 1.0;
  o.height_m = 1.5;
  o.camera_fps = 30.0;
  o.camera.width = 320;
  o.camera.height = 240;
  o.camera.fx = 200.0;
  o.camera.fy = 200.0;
  o.camera.cx = 159.5;
  o.camera.cy = 119.5;
  return o;
}

class ReplayOnSimDataset : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / fmt::format("vn_replay_{}", ::getpid()));
    fs::remove_all(*dir_);
    ASSERT_TRUE(sim::write_dataset(flight(), *dir_));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static fs::path* dir_;
};
fs::path* ReplayOnSimDataset::dir_ = nullptr;

TEST_F(ReplayOnSimDataset, FlowReplayScoresAgainstGroundTruthLikeTheLiveSimulator) {
  ReplayOptions o;
  o.dir = *dir_;
  o.config.mode = Mode::kOpticalFlow;
  std::vector<ReplayProgress> progress;
  auto r = run_replay(o, [&](const ReplayProgress& p) { progress.push_back(p); });
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->estimator_id, "optical_flow");
  EXPECT_TRUE(r->has_ground_truth);
  EXPECT_TRUE(r->calibration_from_dataset);
  EXPECT_EQ(r->frames, 91);  // 3 s at 30 Hz, both ends
  EXPECT_GT(r->imu_samples, 1000);
  EXPECT_GT(r->range_readings, 0);
  EXPECT_GT(r->flow_outputs, 30);
  ASSERT_TRUE(r->valid_fraction);
  EXPECT_GT(*r->valid_fraction, 0.5);
  EXPECT_LE(*r->valid_fraction, 1.0);
  ASSERT_TRUE(r->velocity_rms_m_s);
  EXPECT_GT(r->velocity_pairs, 30);

  // The same flight run live through the simulator: replay must score it the same way (the
  // dataset holds the same frames and IMU; truth is interpolated from the 400 Hz file).
  SimRunOptions live;
  live.sim = flight();
  live.config.mode = Mode::kOpticalFlow;
  live.realtime = false;
  auto s = run_sim(live, {});
  ASSERT_TRUE(s) << s.error().describe();
  ASSERT_TRUE(s->velocity_rms_m_s);
  EXPECT_EQ(r->flow_outputs, s->flow_outputs);
  EXPECT_EQ(r->valid_flow_outputs, s->valid_flow_outputs);
  std::printf("replay velocity RMS %.6f m/s (live %.6f), valid %.3f, %lld/%lld flow outputs\n",
              *r->velocity_rms_m_s, *s->velocity_rms_m_s, *r->valid_fraction,
              static_cast<long long>(r->valid_flow_outputs),
              static_cast<long long>(r->flow_outputs));
  // Measured equal to 6 digits; the margin covers truth interpolation between 400 Hz rows.
  EXPECT_NEAR(*r->velocity_rms_m_s, *s->velocity_rms_m_s, 1e-4)
      << "replay " << *r->velocity_rms_m_s << " vs live " << *s->velocity_rms_m_s;

  ASSERT_GE(progress.size(), 3u);  // every simulated second, plus the end
  for (size_t i = 1; i < progress.size(); ++i) EXPECT_GE(progress[i].t_s, progress[i - 1].t_s);
  EXPECT_EQ(progress.back().frames, 91);
  EXPECT_EQ(progress.back().total_frames, 91);

  const auto j = nlohmann::json::parse(replay_json(*r));
  EXPECT_EQ(j["estimator"], "optical_flow");
  EXPECT_DOUBLE_EQ(j["velocityRmsMS"].get<double>(), *r->velocity_rms_m_s);
  EXPECT_TRUE(j["ate"].is_null());  // no VIO in a flow replay

  const std::string svg = replay_svg(*r);
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("forward velocity"), std::string::npos);
  // Two panels × (truth + estimate) lines with real points in them.
  size_t paths = 0;
  for (size_t p = svg.find("<path d=\"M"); p != std::string::npos;
       p = svg.find("<path d=\"M", p + 1))
    ++paths;
  EXPECT_EQ(paths, 4u);
  EXPECT_NE(format_replay(*r).find("velocity RMS"), std::string::npos);
}

TEST_F(ReplayOnSimDataset, WithoutGroundTruthThereAreNoErrorFigures) {
  const fs::path copy = fs::temp_directory_path() / fmt::format("vn_replay_nogt_{}", ::getpid());
  fs::remove_all(copy);
  fs::copy(*dir_, copy, fs::copy_options::recursive);
  fs::remove_all(copy / "mav0" / "state_groundtruth_estimate0");
  ReplayOptions o;
  o.dir = copy;
  auto r = run_replay(o, {});
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_FALSE(r->has_ground_truth);
  EXPECT_FALSE(r->velocity_rms_m_s);
  EXPECT_GT(r->flow_outputs, 0);
  EXPECT_TRUE(nlohmann::json::parse(replay_json(*r))["velocityRmsMS"].is_null());
  EXPECT_NE(format_replay(*r).find("no ground truth"), std::string::npos);
  fs::remove_all(copy);
}

TEST(Replay, MissingDatasetIsNotFound) {
  ReplayOptions o;
  o.dir = "/nonexistent/dataset";
  auto r = run_replay(o, {});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
}

TEST_F(ReplayOnSimDataset, ModeWhoseEngineIsNotBuiltIsAnError) {
  ReplayOptions o;
  o.dir = *dir_;
  o.config.mode = Mode::kVioOpenvins;  // an engine wrapper this build does not have in-process
  auto r = run_replay(o, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("vio_openvins"), std::string::npos) << r.error().message;
}

TEST(ReplaySvg, VioPlotHasTrajectoryAndErrorPanels) {
  ReplayReport r;
  r.mode = "vio";
  r.estimator_id = "vio";
  AteResult ate;
  ate.rmse_m = 0.123;
  r.ate = ate;
  for (int i = 0; i < 20; ++i) {
    r.vio_plot.push_back(
        VioPlotSample{0.1 * i, Vec3(i, 0.5 * i, 1), Vec3(i, 0.4 * i, 1), 0.01 * i});
  }
  const std::string svg = replay_svg(r);
  EXPECT_NE(svg.find("trajectory from above"), std::string::npos);
  EXPECT_NE(svg.find("ATE RMSE 0.123 m"), std::string::npos);
  size_t paths = 0;
  for (size_t p = svg.find("<path d=\"M"); p != std::string::npos;
       p = svg.find("<path d=\"M", p + 1))
    ++paths;
  EXPECT_EQ(paths, 3u);
}

}  // namespace
}  // namespace vn::app
