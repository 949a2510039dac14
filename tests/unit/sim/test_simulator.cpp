// Simulator: option validation, stream timing, camera-IMU time offset semantics.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sim/simulator.hpp"
#include "sim_test_util.hpp"

namespace vn::sim {
namespace {

void expect_rejected(const SimOptions& o, const std::string& field) {
  auto sim = Simulator::create(o);
  ASSERT_FALSE(sim) << field;
  EXPECT_NE(sim.error().message.find(field), std::string::npos) << sim.error().message;
}

TEST(Simulator, CreateRejectsBadOptionsNamingTheField) {
  SimOptions o;
  o.height_m = 20.0;
  expect_rejected(o, "height_m");
  o = SimOptions{};
  o.speed_m_s = 6.0;
  expect_rejected(o, "speed_m_s");
  o = SimOptions{};
  o.imu_rate_hz = 100.0;
  expect_rejected(o, "imu_rate_hz");
  o = SimOptions{};
  o.camera_fps = 0.0;
  expect_rejected(o, "camera_fps");
  o = SimOptions{};
  o.trajectory = "barrel_roll";
  expect_rejected(o, "trajectory");
  o = SimOptions{};
  o.trajectory = "file:/nonexistent/vn_sim_traj.txt";
  expect_rejected(o, "/nonexistent/vn_sim_traj.txt");
  o = SimOptions{};
  o.camera.cx = 900;
  expect_rejected(o, "camera.cx");
  o = SimOptions{};
  o.imu.gyro_noise_density = -1;
  expect_rejected(o, "imu.gyro_noise_density");
  o = SimOptions{};
  o.render.exposure_s = 0.5;
  expect_rejected(o, "render.exposure_s");
  o = SimOptions{};
  o.texture.path = "/nonexistent/texture.png";
  expect_rejected(o, "texture.path");
  o = SimOptions{};
  o.timeshift_cam_imu_s = 2.0;
  expect_rejected(o, "timeshift_cam_imu_s");
  EXPECT_TRUE(Simulator::create(SimOptions{}));
}

TEST(Simulator, StreamsStartAtStartNsAndKeepTheirRates) {
  SimOptions o;
  o.duration_s = 1.0;
  o.camera_fps = 20.0;
  o.imu_rate_hz = 250.0;
  o.range.rate_hz = 40.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  EXPECT_EQ(sim->start_ns(), 1'000'000'000);
  EXPECT_EQ(sim->end_ns(), 2'000'000'000);
  std::vector<int64_t> stamps;
  while (auto f = sim->next_frame()) {
    EXPECT_EQ(f->frame.seq, stamps.size());
    EXPECT_EQ(f->frame.gray.type(), CV_8UC1);
    EXPECT_EQ(f->frame.gray.cols, 640);
    EXPECT_EQ(f->frame.gray.rows, 480);
    stamps.push_back(f->frame.t_exposure_ns);
  }
  ASSERT_EQ(stamps.size(), 21U);
  EXPECT_EQ(stamps.front(), 1'000'000'000);
  for (size_t i = 1; i < stamps.size(); ++i) EXPECT_EQ(stamps[i] - stamps[i - 1], 50'000'000);
  // IMU delivered in pieces: each sample once, in order, nothing past the asked time.
  const auto a = sim->imu_until(1'500'000'000);
  const auto b = sim->imu_until(1'500'000'000);
  const auto c = sim->imu_until(9'000'000'000);
  EXPECT_EQ(a.size(), 126U);
  EXPECT_TRUE(b.empty());
  EXPECT_EQ(c.size(), 125U);
  EXPECT_EQ(a.back().t_sample_ns, 1'500'000'000);
  EXPECT_EQ(c.front().t_sample_ns, 1'504'000'000);
  EXPECT_EQ(c.back().t_sample_ns, 2'000'000'000);
  EXPECT_EQ(sim->range_until(9'000'000'000).size(), 41U);
}

TEST(Simulator, FrameTruthMatchesTheTrajectory) {
  SimOptions o;
  o.trajectory = "figure8";
  o.speed_m_s = 2.0;
  o.height_m = 2.0;
  o.duration_s = 0.5;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const auto f = sim->next_frame();
  ASSERT_TRUE(f);
  EXPECT_EQ(f->truth.t_ns, f->frame.t_exposure_ns);  // no time offset
  const Pva s = sim->trajectory().pva(0.0);
  EXPECT_LT((f->truth.T_world_body.translation() - s.p).norm(), 1e-12);
  EXPECT_LT((f->truth.v_world_m_s - s.v).norm(), 1e-12);
  EXPECT_NEAR(f->truth.height_m, s.p.z(), 1e-12);
  EXPECT_NEAR(f->truth.v_world_m_s.head<2>().norm(), 2.0, 1e-6);  // figure 8 peaks at t = 0
  // The camera pose is the body pose times the mount.
  const Iso3 T = sim->T_world_cam_at(f->frame.t_exposure_ns);
  EXPECT_LT((T.matrix() - (f->truth.T_world_body * sim->T_body_cam()).matrix()).norm(), 1e-12);
  // The image centre looks at the ground under the (level-ish) body.
  const auto g =
      sim->ground_point(Vec2(sim->camera().cx, sim->camera().cy), f->frame.t_exposure_ns);
  ASSERT_TRUE(g);
  EXPECT_NEAR(g->z(), 0.0, 1e-12);
  EXPECT_LT((g->head<2>() - s.p.head<2>()).norm(), 0.5);
}

TEST(Simulator, TimeshiftMeansAFrameShowsTheWorldAtTCamPlusShift) {
  SimOptions o;
  o.trajectory = "straight";
  o.speed_m_s = 2.0;
  o.duration_s = 1.0;
  o.render.image_noise_std = 0.0;
  auto reference = Simulator::create(o);
  o.timeshift_cam_imu_s = 0.05;  // Kalibr: t_imu = t_cam + 0.05 s
  auto shifted = Simulator::create(o);
  ASSERT_TRUE(reference && shifted);
  for (int i = 0; i < 5; ++i) shifted->next_frame();
  const auto f = shifted->next_frame();
  ASSERT_TRUE(f);
  const int64_t t_cam = f->frame.t_exposure_ns;
  EXPECT_EQ(t_cam, shifted->frame_stamp_ns(5));  // stamps stay on the camera grid
  EXPECT_EQ(f->truth.t_ns, t_cam + 50'000'000);
  // The shifted frame is the reference's image of IMU time t_cam + 50 ms, byte for byte ...
  const cv::Mat later = reference->render_clean(t_cam + 50'000'000);
  EXPECT_EQ(cv::countNonZero(f->frame.gray != later), 0);
  // ... and not the one of t_cam (the vehicle moved 10 cm in between).
  const cv::Mat same_stamp = reference->render_clean(t_cam);
  EXPECT_GT(cv::countNonZero(f->frame.gray != same_stamp), 1000);
  // The truth carried by the frame is the pose at the IMU time it shows.
  const GroundTruth truth = reference->truth_at(t_cam + 50'000'000);
  EXPECT_LT((f->truth.T_world_body.translation() - truth.T_world_body.translation()).norm(), 1e-12);
  // IMU and range are on the IMU clock and do not move with the shift.
  const auto ia = reference->imu_until(reference->end_ns());
  const auto ib = shifted->imu_until(shifted->end_ns());
  ASSERT_EQ(ia.size(), ib.size());
  EXPECT_EQ(ia[7].accel_m_s2, ib[7].accel_m_s2);
  EXPECT_EQ(ia[7].t_sample_ns, ib[7].t_sample_ns);
}

TEST(Simulator, TextureFromAnImageFileIsUsed) {
  test::TempDir dir("texture_file");
  cv::Mat img(300, 500, CV_8U, cv::Scalar(30));
  for (int y = 0; y < img.rows; y += 20) {
    for (int x = (y / 20) % 2 * 20; x < img.cols; x += 40) {
      img(cv::Rect(x, y, 20, std::min(20, img.rows - y))).setTo(220);
    }
  }
  const auto path = dir.path() / "checker.png";
  ASSERT_TRUE(cv::imwrite(path.string(), img));
  SimOptions o;
  o.trajectory = "hover";
  o.duration_s = 0.1;
  o.texture.path = path.string();
  o.texture.file_m_per_texel = 0.01;
  o.render.image_noise_std = 0.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim) << sim.error().describe();
  const auto f = sim->next_frame();
  // A two-level checker: most pixels are close to 30 or 220 (edges blend over a few pixels),
  // about half of them dark.
  int extreme = 0;
  int dark = 0;
  for (int y = 0; y < f->frame.gray.rows; ++y) {
    for (int x = 0; x < f->frame.gray.cols; ++x) {
      const int g = f->frame.gray.at<uint8_t>(y, x);
      if (g < 45 || g > 205) ++extreme;
      if (g < 125) ++dark;
    }
  }
  const auto total = static_cast<double>(f->frame.gray.total());
  EXPECT_GT(extreme, 0.7 * total);
  EXPECT_NEAR(dark / total, 0.5, 0.1);
}

}  // namespace
}  // namespace vn::sim
