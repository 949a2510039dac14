// The simulator behind CameraSource, and the dataset reader against the simulator's writer:
// a dataset written by vn::sim::write_dataset plays back the very frames, stamps and IMU samples
// the simulator produces live.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/core.hpp>

#include "capture/dataset_source.hpp"
#include "capture_sim/sim_source.hpp"

namespace vn::capture {
namespace {

sim::SimOptions short_run() {
  sim::SimOptions o;
  o.seed = 7;
  o.trajectory = "figure8";
  o.duration_s = 1.0;
  o.camera_fps = 10.0;
  o.camera.width = 160;
  o.camera.height = 120;
  o.camera.fx = 100.0;
  o.camera.fy = 100.0;
  o.camera.cx = 79.5;
  o.camera.cy = 59.5;
  o.imu_rate_hz = 200.0;
  o.timeshift_cam_imu_s = 0.004;
  return o;
}

TEST(SimSource, FramesAtTheSimulatedRateWithTruthAndImu) {
  SimSource src(SimSourceOptions{short_run(), 2});
  ASSERT_TRUE(src.open());
  EXPECT_EQ(src.format().timestamp_source, TimestampSource::kSimulated);
  EXPECT_EQ(src.format().width, 160);
  int64_t last_t = 0;
  uint64_t n = 0;
  size_t imu = 0;
  while (true) {
    auto f = src.next(0);
    ASSERT_TRUE(f) << f.error().describe();
    if (!f->has_value()) break;
    const Frame& fr = **f;
    EXPECT_EQ(fr.camera_id, 2);
    EXPECT_EQ(fr.seq, n);
    EXPECT_EQ(fr.gray.type(), CV_8UC1);
    EXPECT_EQ(fr.gray.cols, 160);
    if (n > 0) {
      EXPECT_EQ(fr.t_exposure_ns - last_t, 100'000'000);
    }
    last_t = fr.t_exposure_ns;
    ASSERT_TRUE(src.last_truth());
    // Truth is on the IMU clock: frame stamp + timeshift.
    EXPECT_EQ(src.last_truth()->t_ns, fr.t_exposure_ns + 4'000'000);
    for (const ImuSample& s : src.imu_until(fr.t_exposure_ns)) {
      EXPECT_LE(s.t_sample_ns, fr.t_exposure_ns);
      ++imu;
    }
    ++n;
  }
  EXPECT_GE(n, 10u);
  EXPECT_TRUE(src.exhausted());
  EXPECT_GT(imu, 150u);
  const CameraCalibration cal = src.calibration();
  EXPECT_DOUBLE_EQ(cal.fx, 100.0);
  EXPECT_DOUBLE_EQ(cal.timeshift_cam_imu_s, 0.004);
  EXPECT_FALSE(cal.placeholder);
}

TEST(SimSource, BadOptionsNameTheField) {
  sim::SimOptions o = short_run();
  o.camera_fps = -1.0;
  SimSource src(SimSourceOptions{o});
  auto s = src.open();
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("camera_fps"), std::string::npos) << s.error().message;
}

TEST(SimDataset, DatasetSourcePlaysBackWhatTheSimulatorWrote) {
  const auto dir =
      std::filesystem::temp_directory_path() / fmt::format("vn_capture_simds_{}", ::getpid());
  std::filesystem::remove_all(dir);
  const sim::SimOptions o = short_run();
  ASSERT_TRUE(sim::write_dataset(o, dir));

  SimSource live(SimSourceOptions{o});
  ASSERT_TRUE(live.open());
  DatasetSource played(DatasetSourceOptions{dir});
  ASSERT_TRUE(played.open());
  EXPECT_TRUE(played.info().has_groundtruth);
  EXPECT_GT(played.info().range_readings, 0u);
  ASSERT_TRUE(played.camera_calibration());
  EXPECT_DOUBLE_EQ(played.camera_calibration()->fx, 100.0);
  EXPECT_DOUBLE_EQ(played.camera_calibration()->distortion[0], o.camera.radtan[0]);
  EXPECT_DOUBLE_EQ(played.camera_calibration()->timeshift_cam_imu_s, 0.004);
  EXPECT_TRUE(played.camera_calibration()->T_body_cam.isApprox(o.T_body_cam, 1e-15));

  std::vector<ImuSample> live_imu;
  std::vector<ImuSample> played_imu;
  size_t frames = 0;
  while (true) {
    auto lf = live.next(0);
    ASSERT_TRUE(lf);
    if (!lf->has_value()) break;
    for (const auto& s : live.imu_until((*lf)->t_exposure_ns)) live_imu.push_back(s);
    // Dataset: everything up to and including the matching frame.
    std::optional<Frame> pf;
    while (!pf) {
      auto e = played.next_event();
      ASSERT_TRUE(e) << e.error().describe();
      ASSERT_TRUE(e->has_value()) << "dataset ended before the live run";
      if (auto* f = std::get_if<Frame>(&**e)) pf = std::move(*f);
      if (auto* m = std::get_if<ImuSample>(&**e)) played_imu.push_back(*m);
    }
    EXPECT_EQ(pf->t_exposure_ns, (*lf)->t_exposure_ns);
    EXPECT_EQ(pf->seq, (*lf)->seq);
    EXPECT_EQ(cv::countNonZero(pf->gray != (*lf)->gray), 0) << "frame " << frames;  // PNG lossless
    ++frames;
  }
  EXPECT_GE(frames, 10u);
  ASSERT_EQ(played_imu.size(), live_imu.size());
  for (size_t i = 0; i < live_imu.size(); ++i) {
    EXPECT_EQ(played_imu[i].t_sample_ns, live_imu[i].t_sample_ns);
    EXPECT_EQ(played_imu[i].gyro_rad_s, live_imu[i].gyro_rad_s);
    EXPECT_EQ(played_imu[i].accel_m_s2, live_imu[i].accel_m_s2);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vn::capture
