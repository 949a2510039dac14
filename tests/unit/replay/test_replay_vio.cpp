// `replay --mode vio`: the built-in engine in-process on a recorded simulator dataset, scored
// against the dataset's ground truth (position+yaw ATE and RPE).

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "app/replay.hpp"
#include "sim/calibration.hpp"
#include "sim/simulator.hpp"
#include "vio/engine.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;

sim::SimOptions vio_flight() {
  sim::SimOptions o;
  o.seed = 5;
  o.trajectory = "figure8";
  o.duration_s = 8.0;
  o.speed_m_s = 1.0;
  o.height_m = 1.5;
  o.camera_fps = 20.0;
  o.imu_rate_hz = 200.0;
  o.timeshift_cam_imu_s = 0.003;  // so a double-applied or forgotten shift would show
  o.camera.width = 320;
  o.camera.height = 240;
  o.camera.fx = 200.0;
  o.camera.fy = 200.0;
  o.camera.cx = 159.5;
  o.camera.cy = 119.5;
  return o;
}

TEST(ReplayVio, RunsTheBuiltInEngineAndScoresItAgainstGroundTruth) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("vn_replay_vio_{}", ::getpid());
  fs::remove_all(dir);
  ASSERT_TRUE(sim::write_dataset(vio_flight(), dir));
  ReplayOptions o;
  o.dir = dir;
  o.config.mode = Mode::kVio;
  o.rpe_segments_m = {1.0, 2.0};
  auto r = run_replay(o, {});
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->estimator_id, "vio");
  EXPECT_TRUE(r->calibration_from_dataset);
  EXPECT_EQ(r->frames, 161);  // 8 s at 20 Hz, both ends
  EXPECT_EQ(r->flow_outputs, 0);
  // Every frame answers; once initialised every answer carries the VIO half.
  EXPECT_EQ(r->outputs, r->frames);
  EXPECT_GT(r->vio_outputs, r->frames / 2);
  ASSERT_TRUE(r->ate) << format_replay(*r);
  EXPECT_EQ(r->alignment, "position+yaw");
  EXPECT_DOUBLE_EQ(r->ate->alignment.scale, 1.0);
  // The last frames' truth (stamp + shift) can fall past the ground-truth file's end.
  EXPECT_GE(static_cast<int64_t>(r->ate->pairs), r->vio_outputs - 2);
  EXPECT_LE(static_cast<int64_t>(r->ate->pairs), r->vio_outputs);

  // Replay must score what the engine does on this data: the same engine run directly on the
  // simulator (same frames and IMU, truth from the simulator itself) gives the same ATE. This
  // checks the wiring (stamps, shift, frame order, alignment), whatever the filter's accuracy
  // is (bench/vio_accuracy measures that).
  auto sim = sim::Simulator::create(vio_flight());
  ASSERT_TRUE(sim);
  auto engine = vio::VioEngine::create(vio::VioOptions{}, sim::calibration_of(vio_flight()));
  ASSERT_TRUE(engine) << engine.error().message;
  std::vector<StampedPose> est;
  std::vector<StampedPose> truth;
  while (auto f = sim->next_frame()) {
    // IMU through the frame's own IMU time plus two samples, as replay holds frames back.
    for (const auto& s : sim->imu_until(f->frame.t_exposure_ns + 3'000'000 + 10'000'000)) {
      engine->add_imu(s);
    }
    for (const auto& rr : sim->range_until(f->frame.t_exposure_ns + 3'000'000 + 10'000'000)) {
      engine->add_range(rr);
    }
    const auto e = engine->add_frame(f->frame);
    if (!e) continue;
    est.push_back(StampedPose{e->t_ns, e->T_world_body});
    truth.push_back(StampedPose{e->t_ns, sim->truth_at(e->t_ns).T_world_body});
  }
  auto direct = compute_ate_yaw(est, truth);
  ASSERT_TRUE(direct);
  std::printf("replay ATE %.4f m over %zu poses; the engine run directly %.4f m over %zu\n",
              r->ate->rmse_m, r->ate->pairs, direct->rmse_m, direct->pairs);
  EXPECT_NEAR(static_cast<double>(r->ate->pairs), static_cast<double>(direct->pairs), 2.0);
  EXPECT_NEAR(r->ate->rmse_m, direct->rmse_m, 0.1 * direct->rmse_m + 0.01);
  ASSERT_EQ(r->rpe.size(), 2u);
  EXPECT_GT(r->rpe[0].segments, 0u);
  const std::string text = format_replay(*r);
  std::printf("%s", text.c_str());
  EXPECT_NE(text.find("VIO ATE"), std::string::npos);
  EXPECT_NE(text.find("position+yaw"), std::string::npos);
  EXPECT_NE(text.find("VIO RPE"), std::string::npos);
  const auto j = nlohmann::json::parse(replay_json(*r));
  EXPECT_EQ(j["ate"]["alignment"], "posyaw");
  EXPECT_DOUBLE_EQ(j["ate"]["rmseM"].get<double>(), r->ate->rmse_m);
  fs::remove_all(dir);
}

TEST(ReplayVio, PlaceholderIntrinsicsAreRefused) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("vn_replay_vio_ph_{}", ::getpid());
  fs::remove_all(dir);
  sim::SimOptions so = vio_flight();
  so.duration_s = 1.0;
  ASSERT_TRUE(sim::write_dataset(so, dir));
  ReplayOptions o;
  o.dir = dir;
  o.config.mode = Mode::kVio;
  CameraCalibration placeholder;  // placeholder = true
  o.camera = placeholder;
  auto r = run_replay(o, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("placeholder"), std::string::npos) << r.error().message;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace vn::app
