// The vision-nav binary end to end: exit codes, messages, the sim summary and dataset output.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/fs.hpp"
#include "support/run_cli.hpp"

namespace {

namespace fs = std::filesystem;

using vn::testing::run_cli;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vn_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path write(const std::string& name, const std::string& text) {
    const auto p = dir_ / name;
    EXPECT_TRUE(vn::write_file_atomic(p, text));
    return p;
  }
  fs::path dir_;
};

TEST_F(Cli, CheckConfigPrintsEffectiveConfig) {
  const auto p = write("good.yaml", "mode: optical_flow\nfirmware: {type: px4}\n");
  const auto r = run_cli("check-config " + p.string());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("mode: optical_flow"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("type: px4"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("flow_quality_min: 50"), std::string::npos)
      << r.output;  // default filled in
}

TEST_F(Cli, CheckConfigFailsWithNamedFields) {
  const auto p = write("bad.yaml", "mode: vio\nfirmware: {type: inav}\ncamera: {fps: 999}\n");
  const auto r = run_cli("check-config " + p.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("camera.fps: must be in [1, 240], got 999"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("mode: 'vio' is not possible with firmware.type inav"), std::string::npos)
      << r.output;
  const auto missing = run_cli("check-config " + (dir_ / "nope.yaml").string());
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("cannot open config file"), std::string::npos) << missing.output;
}

TEST_F(Cli, SimRunsAndSummarises) {
  const auto json_path = dir_ / "summary.json";
  const auto r = run_cli("sim --fast --duration 2 --fps 30 --seed 7 --json " + json_path.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("summary: mode="), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("t="), std::string::npos) << "no status line: " << r.output;
  auto text = vn::read_file(json_path);
  ASSERT_TRUE(text);
  const auto j = nlohmann::json::parse(*text);
  // 2 s at 30 fps: 60 frames (±1 for the boundary frame), IMU at the default 400 Hz.
  EXPECT_NEAR(j["frames"].get<double>(), 60.0, 1.0);
  EXPECT_NEAR(j["imuSamples"].get<double>(), 800.0, 8.0);
  EXPECT_GT(j["rangeReadings"].get<int>(), 0);
  EXPECT_GE(j["outputs"].get<int>(), 1);
  EXPECT_LE(j["outputs"].get<int>(), j["frames"].get<int>());
  EXPECT_GT(j["meanRenderMs"].get<double>(), 0.0);
}

TEST_F(Cli, SimIsDeterministicFromTheSeed) {
  const auto a = dir_ / "a.json";
  const auto b = dir_ / "b.json";
  ASSERT_EQ(run_cli("sim --fast --quiet --duration 1 --seed 3 --json " + a.string()).exit_code, 0);
  ASSERT_EQ(run_cli("sim --fast --quiet --duration 1 --seed 3 --json " + b.string()).exit_code, 0);
  auto ja = nlohmann::json::parse(*vn::read_file(a));
  auto jb = nlohmann::json::parse(*vn::read_file(b));
  for (const char* key :
       {"frames", "imuSamples", "rangeReadings", "outputs", "validFlowOutputs", "velocityRmsMS"}) {
    EXPECT_EQ(ja[key], jb[key]) << key;
  }
}

TEST_F(Cli, SimRejectsBadOptions) {
  auto r = run_cli("sim --fast --mode warp");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("must be one of"), std::string::npos) << r.output;
  r = run_cli("sim --fast --trajectory loop-the-loop --duration 1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("loop-the-loop"), std::string::npos) << r.output;
}

TEST_F(Cli, SimWritesEurocDataset) {
  const auto out = dir_ / "ds";
  const auto r = run_cli("sim --duration 1 --fps 20 --seed 5 --write-dataset " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out / "mav0/cam0/data.csv"));
  EXPECT_TRUE(fs::exists(out / "mav0/imu0/data.csv"));
  EXPECT_TRUE(fs::exists(out / "mav0/state_groundtruth_estimate0/data.csv"));
  int pngs = 0;
  for (const auto& e : fs::directory_iterator(out / "mav0/cam0/data"))
    pngs += e.path().extension() == ".png" ? 1 : 0;
  EXPECT_NEAR(pngs, 20, 1);
}

}  // namespace
