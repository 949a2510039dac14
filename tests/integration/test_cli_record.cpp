// vision-nav record end to end through the built binary: --sim records the simulator's camera,
// IMU, rangefinder and ground truth plus a simulated FC's telemetry over a real loopback UDP
// link; the folder plays back with monotonic stamps in every stream, replay scores it, and
// SIGINT ends an open-ended recording cleanly.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "capture/dataset_source.hpp"
#include "core/fs.hpp"
#include "support/run_cli.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;

using vn::testing::CliRun;
using vn::testing::run_cli;

nlohmann::json read_json(const fs::path& p) {
  auto text = vn::read_file(p);
  EXPECT_TRUE(text) << p;
  return text ? nlohmann::json::parse(*text) : nlohmann::json{};
}

class Record : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vn_record_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(Record, SimRecordingPlaysBackInOrderAndReplayScoresIt) {
  const fs::path ds = dir_ / "flight";
  const CliRun rec = run_cli("record " + ds.string() + " --sim --duration 2");
  ASSERT_EQ(rec.exit_code, 0) << rec.output;
  EXPECT_NE(rec.output.find("recorded"), std::string::npos) << rec.output;

  const auto summary = read_json(ds / "record.json");
  ASSERT_TRUE(summary.is_object());
  EXPECT_EQ(summary["stopReason"], "duration");
  const auto captured = summary["framesCaptured"].get<uint64_t>();
  const auto written = summary["framesWritten"].get<uint64_t>();
  EXPECT_EQ(written + summary["framesDroppedQueue"].get<uint64_t>(), captured);
  EXPECT_EQ(summary["writeErrors"].get<uint64_t>(), 0u);
  EXPECT_TRUE(summary["fcTimeSynced"].get<bool>()) << summary.dump(2);

  vn::capture::DatasetSource src(vn::capture::DatasetSourceOptions{ds});
  auto opened = src.open();
  ASSERT_TRUE(opened) << opened.error().describe();
  const auto& info = src.info();
  // At most 2 s at 15 Hz with both ends included = 31 frames (CI once recorded exactly 31); a
  // loaded machine renders slower but the stamps stay honest.
  EXPECT_GE(info.frames, 10u);
  EXPECT_LE(info.frames, 31u);
  EXPECT_EQ(info.frames, written);
  EXPECT_EQ(info.imu_samples, summary["imuSamples"].get<uint64_t>());
  EXPECT_GE(info.imu_samples, 8 * info.frames);  // the simulator's IMU runs far above 15 Hz
  EXPECT_GT(info.range_readings, 0u);
  EXPECT_GT(info.telemetry_samples, 0u);
  EXPECT_EQ(info.rows_rejected, 0u);  // nothing out of order in any CSV
  EXPECT_TRUE(info.has_groundtruth);
  ASSERT_TRUE(src.camera_calibration());
  EXPECT_EQ(src.camera_calibration()->width, 320);

  // Every stream strictly increasing (telemetry: several fields share a stamp).
  int64_t last_frame = 0, last_imu = 0, last_range = 0, last_tel = 0;
  size_t attitude_rows = 0;
  for (;;) {
    auto e = src.next_event();
    ASSERT_TRUE(e) << e.error().describe();
    if (!e->has_value()) break;
    if (auto* f = std::get_if<vn::Frame>(&**e)) {
      EXPECT_GT(f->t_exposure_ns, last_frame);
      last_frame = f->t_exposure_ns;
      EXPECT_EQ(f->gray.cols, 320);
    } else if (auto* m = std::get_if<vn::ImuSample>(&**e)) {
      EXPECT_GT(m->t_sample_ns, last_imu);
      last_imu = m->t_sample_ns;
    } else if (auto* r = std::get_if<vn::RangeReading>(&**e)) {
      EXPECT_GT(r->t_sample_ns, last_range);
      last_range = r->t_sample_ns;
    } else if (auto* t = std::get_if<vn::capture::TelemetrySample>(&**e)) {
      EXPECT_GE(t->t_ns, last_tel);
      last_tel = t->t_ns;
      if (t->field == "attitude.roll_rad") ++attitude_rows;
    }
  }
  EXPECT_GT(attitude_rows, 10u);  // ATTITUDE at 50 Hz from the simulated FC
  // FC telemetry sits on our clock (TIMESYNC), inside the span of the camera and IMU.
  EXPECT_LT(std::abs(last_tel - last_imu), 500'000'000) << last_tel << " vs " << last_imu;

  const fs::path json = dir_ / "replay.json";
  const CliRun rep =
      run_cli("replay " + ds.string() + " --mode optical_flow --json " + json.string());
  ASSERT_EQ(rep.exit_code, 0) << rep.output;
  const auto j = read_json(json);
  EXPECT_TRUE(j["hasGroundTruth"].get<bool>());
  EXPECT_EQ(j["frames"].get<int64_t>(), static_cast<int64_t>(info.frames));
  EXPECT_GT(j["velocityPairs"].get<int64_t>(), 5) << j.dump(2);
  ASSERT_FALSE(j["velocityRmsMS"].is_null()) << j.dump(2);
  // The figure-8 flies at about 1 m/s: an estimate from the recording must be far better than
  // "no idea" (a wrong sign, scale or time base gives errors around the speed itself).
  EXPECT_LT(j["velocityRmsMS"].get<double>(), 0.25) << j.dump(2);
}

TEST_F(Record, SigintEndsAnOpenEndedRecordingCleanly) {
  const fs::path ds = dir_ / "interrupted";
  const std::string out = (dir_ / "out.txt").string();
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
  std::string exe = VN_CLI_PATH;
  std::string a1 = "record", a2 = ds.string(), a3 = "--sim", a4 = "--format", a5 = "raw";
  char* argv[] = {exe.data(), a1.data(), a2.data(), a3.data(), a4.data(), a5.data(), nullptr};
  pid_t pid = 0;
  ASSERT_EQ(posix_spawn(&pid, exe.c_str(), &fa, nullptr, argv, environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  // Wait until frames are on disk, then interrupt.
  const fs::path cam_csv = ds / "mav0/cam0/data.csv";
  for (int i = 0; i < 600; ++i) {
    std::error_code ec;
    if (fs::exists(cam_csv, ec) && fs::file_size(cam_csv, ec) > 200) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_EQ(::kill(pid, SIGINT), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  auto text = vn::read_file(out);
  ASSERT_TRUE(WIFEXITED(status)) << (text ? *text : "");
  EXPECT_EQ(WEXITSTATUS(status), 0) << (text ? *text : "");
  const auto summary = read_json(ds / "record.json");
  EXPECT_EQ(summary["stopReason"], "signal");
  vn::capture::DatasetSource src(vn::capture::DatasetSourceOptions{ds});
  ASSERT_TRUE(src.open());
  EXPECT_GT(src.info().frames, 0u);
  EXPECT_EQ(src.info().frames, summary["framesWritten"].get<uint64_t>());
  EXPECT_EQ(src.info().rows_rejected, 0u);
}

}  // namespace
