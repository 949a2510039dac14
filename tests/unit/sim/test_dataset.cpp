// Dataset writer: writes a short EuRoC folder and reads it back.
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "sim/simulator.hpp"
#include "sim_test_util.hpp"

namespace vn::sim {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> read_csv(const fs::path& path, std::string* header) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') {
      if (header) *header = line;
      continue;
    }
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

TEST(SimDataset, WritesAnEurocFolderThatReadsBack) {
  test::TempDir dir("dataset");
  SimOptions o;
  o.trajectory = "figure8";
  o.duration_s = 0.5;
  o.camera_fps = 20.0;
  o.imu_rate_hz = 200.0;
  o.seed = 42;
  ASSERT_TRUE(write_dataset(o, dir.path()));
  const fs::path mav0 = dir.path() / "mav0";

  std::string header;
  const auto cam = read_csv(mav0 / "cam0" / "data.csv", &header);
  EXPECT_EQ(header, "#timestamp [ns],filename");
  ASSERT_EQ(cam.size(), 11U);
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  int64_t prev = -1;
  for (const auto& row : cam) {
    ASSERT_EQ(row.size(), 2U);
    const int64_t t = std::stoll(row[0]);
    EXPECT_GT(t, prev);
    prev = t;
    EXPECT_EQ(row[1], row[0] + ".png");
    const cv::Mat img =
        cv::imread((mav0 / "cam0" / "data" / row[1]).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(img.empty()) << row[1];
    EXPECT_EQ(img.type(), CV_8UC1);
    EXPECT_EQ(img.cols, 640);
    EXPECT_EQ(img.rows, 480);
    // PNG is lossless: the image is the simulator's frame, byte for byte.
    const auto f = sim->next_frame();
    ASSERT_TRUE(f);
    EXPECT_EQ(f->frame.t_exposure_ns, t);
    EXPECT_EQ(cv::countNonZero(img != f->frame.gray), 0);
  }
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(mav0 / "cam0" / "data")) {
    EXPECT_EQ(e.path().extension(), ".png");
    EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos);
    ++files;
  }
  EXPECT_EQ(files, 11U);

  const auto imu = read_csv(mav0 / "imu0" / "data.csv", &header);
  EXPECT_EQ(header,
            "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
            "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]");
  ASSERT_EQ(imu.size(), 101U);
  const auto samples = sim->imu_until(sim->end_ns());
  ASSERT_EQ(samples.size(), imu.size());
  for (size_t i = 0; i < imu.size(); ++i) {
    ASSERT_EQ(imu[i].size(), 7U);
    EXPECT_EQ(std::stoll(imu[i][0]), samples[i].t_sample_ns);
    EXPECT_EQ(std::stod(imu[i][3]), samples[i].gyro_rad_s.z());  // %.17g round-trips exactly
    EXPECT_EQ(std::stod(imu[i][6]), samples[i].accel_m_s2.z());
  }

  const auto gt = read_csv(mav0 / "state_groundtruth_estimate0" / "data.csv", &header);
  EXPECT_EQ(header.substr(0, 40), "#timestamp, p_RS_R_x [m], p_RS_R_y [m], ");
  ASSERT_EQ(gt.size(), imu.size());
  for (size_t i = 0; i < gt.size(); i += 10) {
    ASSERT_EQ(gt[i].size(), 17U);
    const int64_t t = std::stoll(gt[i][0]);
    const GroundTruth truth = sim->truth_at(t);
    const Vec3 p(std::stod(gt[i][1]), std::stod(gt[i][2]), std::stod(gt[i][3]));
    const Quat q(std::stod(gt[i][4]), std::stod(gt[i][5]), std::stod(gt[i][6]),
                 std::stod(gt[i][7]));
    const Vec3 v(std::stod(gt[i][8]), std::stod(gt[i][9]), std::stod(gt[i][10]));
    EXPECT_LT((p - truth.T_world_body.translation()).norm(), 1e-12);
    EXPECT_LT(q.angularDistance(Quat(truth.T_world_body.linear())), 1e-9);
    EXPECT_GE(q.w(), 0.0);
    EXPECT_LT((v - truth.v_world_m_s).norm(), 1e-12);
    // Bias columns: the first row holds the configured initial bias.
    if (i == 0) {
      EXPECT_EQ(std::stod(gt[i][11]), o.imu.gyro_bias_initial.x());
      EXPECT_EQ(std::stod(gt[i][16]), o.imu.accel_bias_initial.z());
    }
  }

  const auto range = read_csv(mav0 / "range0" / "data.csv", &header);
  EXPECT_EQ(header, "#timestamp [ns],range [m],valid");
  EXPECT_EQ(range.size(), 26U);
  for (const auto& row : range) {
    ASSERT_EQ(row.size(), 3U);
    if (row[2] == "1") {
      EXPECT_NEAR(std::stod(row[1]), 1.5, 0.2);
    }
  }

  std::ifstream cam_yaml(mav0 / "cam0" / "sensor.yaml");
  std::stringstream cam_text;
  cam_text << cam_yaml.rdbuf();
  EXPECT_NE(cam_text.str().find("camera_model: pinhole"), std::string::npos);
  EXPECT_NE(cam_text.str().find("distortion_model: radial-tangential"), std::string::npos);
  EXPECT_NE(cam_text.str().find("resolution: [640, 480]"), std::string::npos);
  EXPECT_NE(cam_text.str().find("rate_hz: 20"), std::string::npos);
  EXPECT_TRUE(fs::exists(mav0 / "imu0" / "sensor.yaml"));
  std::ifstream sim_yaml(dir.path() / "sim.yaml");
  std::stringstream sim_text;
  sim_text << sim_yaml.rdbuf();
  EXPECT_NE(sim_text.str().find("seed: 42"), std::string::npos);
  EXPECT_NE(sim_text.str().find("trajectory: figure8"), std::string::npos);
}

TEST(SimDataset, BadOptionsWriteNothing) {
  test::TempDir dir("dataset_bad");
  SimOptions o;
  o.height_m = -1;
  const auto s = write_dataset(o, dir.path() / "out");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("height_m"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir.path() / "out"));
}

}  // namespace
}  // namespace vn::sim
