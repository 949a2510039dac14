// vision-nav record's library: a slow disk drops frames (counted) without ever stalling capture,
// simulator IMU and truth land beside the frames, stop requests and camera errors end a
// recording with everything so far flushed, and FC telemetry is named, converted, stamped with
// the FC's own clock and written in time order.
#include <gtest/gtest.h>

#include <condition_variable>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "app/record.hpp"
#include "capture/dataset_source.hpp"
#include "core/fs.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kT0 = 5 * kNsPerSec;
constexpr int64_t kFramePeriod = 50 * kNsPerMs;
constexpr int kImuPerFrame = 10;

fs::path fresh_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / fmt::format("vn_record_{}_{}_{}", name, ::getpid(),
                                              ::testing::UnitTest::GetInstance()->random_seed());
  fs::remove_all(d);
  return d;
}

// A camera that hands out `frames` frames as fast as asked, then is exhausted (or fails at
// `fail_at`). `on_exhausted` runs on the capture thread when it first reports exhaustion, i.e.
// after the last frame was handed to the recorder.
class ScriptedCamera final : public capture::CameraSource {
 public:
  explicit ScriptedCamera(int frames, int fail_at = -1) : frames_(frames), fail_at_(fail_at) {}
  std::function<void()> on_exhausted;
  std::atomic<int> delivered{0};
  int64_t period_us{0};  ///< pause per frame (an endless camera should not flood the disk)

  [[nodiscard]] std::string name() const override { return "scripted"; }
  Status open() override { return ok(); }
  Result<std::optional<Frame>> next(int /*timeout_ms*/) override {
    const int i = delivered.load();
    if (i == fail_at_) return fail(ErrorCode::kIo, "scripted: cable pulled");
    if (frames_ >= 0 && i >= frames_) return std::optional<Frame>{};
    if (period_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(period_us));
    Frame f;
    f.t_exposure_ns = kT0 + i * kFramePeriod;
    f.seq = static_cast<uint64_t>(i);
    f.gray = cv::Mat(12, 16, CV_8UC1, cv::Scalar(i & 0xFF));
    delivered = i + 1;
    return std::optional<Frame>(std::move(f));
  }
  void close() override {}
  [[nodiscard]] bool exhausted() const override {
    const bool done = frames_ >= 0 && delivered.load() >= frames_;
    if (done && !told_ && on_exhausted) {
      told_ = true;
      on_exhausted();
    }
    return done;
  }
  [[nodiscard]] capture::NegotiatedFormat format() const override {
    capture::NegotiatedFormat f;
    f.width = 16;
    f.height = 12;
    f.fps = 20.0;
    f.timestamp_source = capture::TimestampSource::kSimulated;
    return f;
  }
  [[nodiscard]] capture::CaptureStats stats() const override {
    capture::CaptureStats s;
    s.frames = static_cast<uint64_t>(delivered.load());
    return s;
  }

 private:
  int frames_;
  int fail_at_;
  mutable bool told_{false};
};

// IMU every 5 ms up to the newest frame delivered, as the simulator's pull does.
std::function<std::vector<ImuSample>(int64_t)> imu_pull_for(const ScriptedCamera* cam) {
  auto next_i = std::make_shared<int>(0);
  return [cam, next_i](int64_t) {
    std::vector<ImuSample> out;
    const int until = cam->delivered.load() * kImuPerFrame;
    for (; *next_i < until; ++*next_i) {
      ImuSample m;
      m.t_sample_ns = kT0 + *next_i * (kFramePeriod / kImuPerFrame);
      m.gyro_rad_s = Vec3(0.01 * *next_i, 0.0, -0.5);
      m.accel_m_s2 = Vec3(0.0, 0.1, 9.80665);
      out.push_back(m);
    }
    return out;
  };
}

size_t data_rows(const fs::path& csv) {
  std::ifstream in(csv);
  size_t n = 0;
  std::string line;
  while (std::getline(in, line)) n += (!line.empty() && line[0] != '#') ? 1u : 0u;
  return n;
}

TEST(Record, SlowDiskDropsFramesAndCountsThemButCaptureNeverWaits) {
  constexpr int kFrames = 40;
  constexpr size_t kQueue = 4;
  auto cam = std::make_unique<ScriptedCamera>(kFrames);
  ScriptedCamera* cam_ptr = cam.get();
  // The writer is held on its first frame until the camera has handed over every frame: if a
  // full queue made add_frame wait, capture could never get there and this test would hang.
  std::mutex m;
  std::condition_variable cv;
  bool released = false;
  cam->on_exhausted = [&] {
    std::lock_guard lock(m);
    released = true;
    cv.notify_all();
  };
  RecordOptions o;
  o.recorder.dir = fresh_dir("slow");
  o.recorder.image_format = capture::RecordImageFormat::kPgm;
  o.recorder.frame_queue = kQueue;
  o.recorder.before_frame_write = [&] {
    std::unique_lock lock(m);
    cv.wait(lock, [&] { return released; });
  };
  RecordInputs in;
  in.sources.camera = std::move(cam);
  in.sources.imu_pull = imu_pull_for(cam_ptr);
  in.truth = [](int64_t t) -> std::optional<capture::GroundTruthSample> {
    capture::GroundTruthSample g;
    g.t_ns = t;
    g.T_world_body.translation() = Vec3(ns_to_s(t - kT0), 0.0, 1.0);
    g.v_world_m_s = Vec3(1.0, 0.0, 0.0);
    return g;
  };
  CameraCalibration cal;
  cal.width = 16;
  cal.height = 12;
  in.calibration = cal;

  auto r = run_record(o, std::move(in), {}, {});
  ASSERT_TRUE(r) << r.error().describe();
  const RecordStats& s = r->stats;
  EXPECT_EQ(r->stop_reason, "camera exhausted");
  EXPECT_EQ(s.frames_captured, static_cast<uint64_t>(kFrames));
  // In flight while the writer was held: the frame it holds (maybe) + a full queue.
  EXPECT_GE(s.recorder.frames_written, kQueue);
  EXPECT_LE(s.recorder.frames_written, kQueue + 1);
  EXPECT_EQ(s.recorder.frames_written + s.recorder.frames_dropped, static_cast<uint64_t>(kFrames));
  EXPECT_EQ(s.recorder.write_errors, 0u);
  ASSERT_FALSE(r->warnings.empty());
  EXPECT_NE(r->warnings.front().find(std::to_string(s.recorder.frames_dropped) + " frames dropped"),
            std::string::npos)
      << r->warnings.front();

  // What is on disk is a dataset: the written frames, every IMU sample and its truth.
  const capture::DatasetLayout layout{o.recorder.dir};
  EXPECT_EQ(data_rows(layout.cam_dir(0) / "data.csv"), s.recorder.frames_written);
  EXPECT_EQ(s.imu_samples, static_cast<uint64_t>(kFrames * kImuPerFrame));
  EXPECT_EQ(s.truth_samples, s.imu_samples);
  capture::DatasetSource src(capture::DatasetSourceOptions{o.recorder.dir});
  ASSERT_TRUE(src.open());
  EXPECT_EQ(src.info().frames, s.recorder.frames_written);
  EXPECT_EQ(src.info().imu_samples, s.imu_samples);
  EXPECT_EQ(src.info().rows_rejected, 0u);  // strictly increasing stamps everywhere
  EXPECT_EQ(src.ground_truth().size(), s.truth_samples);
  ASSERT_TRUE(src.camera_calibration());
  EXPECT_DOUBLE_EQ(src.camera_calibration()->fx, cal.fx);

  // The summary file says the same.
  auto text = read_file(o.recorder.dir / "record.json");
  ASSERT_TRUE(text);
  const auto j = nlohmann::json::parse(*text);
  EXPECT_EQ(j["framesCaptured"].get<uint64_t>(), s.frames_captured);
  EXPECT_EQ(j["framesDroppedQueue"].get<uint64_t>(), s.recorder.frames_dropped);
  EXPECT_EQ(j["framesWritten"].get<uint64_t>(), s.recorder.frames_written);
  fs::remove_all(o.recorder.dir);
}

TEST(Record, StopRequestEndsAnEndlessCameraAndEverythingIsFlushed) {
  auto cam = std::make_unique<ScriptedCamera>(-1);  // never exhausted
  cam->period_us = 1000;
  ScriptedCamera* cam_ptr = cam.get();
  RecordOptions o;
  o.recorder.dir = fresh_dir("stop");
  o.recorder.image_format = capture::RecordImageFormat::kPgm;
  o.recorder.frame_queue = 100'000;  // nothing dropped: every captured frame must be on disk
  o.progress_interval_s = 1e-3;
  RecordInputs in;
  in.sources.camera = std::move(cam);
  in.sources.imu_pull = imu_pull_for(cam_ptr);
  auto r = run_record(
      o, std::move(in), [&] { return cam_ptr->delivered.load() >= 25; },
      [&](const RecordStats& s) { EXPECT_LE(s.recorder.frames_written, s.frames_captured); });
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->stop_reason, "signal");
  EXPECT_GE(r->stats.frames_captured, 25u);
  EXPECT_EQ(r->stats.recorder.frames_written, r->stats.frames_captured);
  EXPECT_EQ(r->stats.recorder.frames_dropped, 0u);
  const capture::DatasetLayout layout{o.recorder.dir};
  EXPECT_EQ(data_rows(layout.cam_dir(0) / "data.csv"), r->stats.frames_captured);
  EXPECT_EQ(data_rows(layout.imu_csv()), r->stats.imu_samples);
  EXPECT_EQ(r->stats.imu_samples, r->stats.frames_captured * kImuPerFrame);
  EXPECT_FALSE(fs::exists(layout.groundtruth_csv()));  // no truth given, no file
  // No calibration was given: said so, and no sensor.yaml pretends otherwise.
  EXPECT_FALSE(fs::exists(layout.cam_dir(0) / "sensor.yaml"));
  bool warned = false;
  for (const auto& w : r->warnings) warned |= w.find("no camera calibration") != std::string::npos;
  EXPECT_TRUE(warned);
  fs::remove_all(o.recorder.dir);
}

TEST(Record, CameraErrorEndsTheRecordingWithTheErrorAfterFlushing) {
  RecordOptions o;
  o.recorder.dir = fresh_dir("error");
  o.recorder.image_format = capture::RecordImageFormat::kPgm;
  o.recorder.frame_queue = 64;
  RecordInputs in;
  in.sources.camera = std::make_unique<ScriptedCamera>(-1, 7);
  auto r = run_record(o, std::move(in), {}, {});
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("cable pulled"), std::string::npos) << r.error().message;
  const capture::DatasetLayout layout{o.recorder.dir};
  EXPECT_EQ(data_rows(layout.cam_dir(0) / "data.csv"), 7u);
  auto text = read_file(o.recorder.dir / "record.json");
  ASSERT_TRUE(text);
  EXPECT_EQ(nlohmann::json::parse(*text)["stopReason"].get<std::string>(), "camera error");
  fs::remove_all(o.recorder.dir);
}

TEST(Record, SkipBeforeStartLeavesOutTheBacklogWithoutCountingItAsDrops) {
  // The recording starts at frame 10's stamp; a paced source hands out the 10 older frames (and
  // their IMU) at once, as the simulator does when it was built before the recording began.
  const FakeClock clock(kT0 + 10 * kFramePeriod);
  auto cam = std::make_unique<ScriptedCamera>(20);
  ScriptedCamera* cam_ptr = cam.get();
  RecordOptions o;
  o.recorder.dir = fresh_dir("skip");
  o.recorder.image_format = capture::RecordImageFormat::kPgm;
  o.recorder.frame_queue = 64;
  o.skip_before_start = true;
  RecordInputs in;
  in.sources.camera = std::move(cam);
  in.sources.imu_pull = imu_pull_for(cam_ptr);
  auto r = run_record(o, std::move(in), {}, {}, clock);
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_EQ(r->stats.frames_captured, 10u);
  EXPECT_EQ(r->stats.recorder.frames_written, 10u);
  EXPECT_EQ(r->stats.recorder.frames_dropped, 0u);
  EXPECT_EQ(r->stats.imu_samples, 100u);
  EXPECT_EQ(r->stats.skipped_before_start, 10u + 100u);
  capture::DatasetSource src(capture::DatasetSourceOptions{o.recorder.dir});
  ASSERT_TRUE(src.open());
  EXPECT_EQ(src.info().t_first_ns, kT0 + 10 * kFramePeriod);  // nothing older on disk
  fs::remove_all(o.recorder.dir);
}

TEST(Record, BadOptionsAreRefusedBeforeAnythingStarts) {
  RecordOptions o;
  o.recorder.dir = fresh_dir("bad");
  RecordInputs none;
  EXPECT_EQ(run_record(o, std::move(none), {}, {}).error().code, ErrorCode::kInvalidArgument);
  o.duration_s = -1.0;
  RecordInputs in;
  in.sources.camera = std::make_unique<ScriptedCamera>(3);
  EXPECT_EQ(run_record(o, std::move(in), {}, {}).error().code, ErrorCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(o.recorder.dir));
}

const TelemetryRow* find(const std::vector<TelemetryRow>& rows, const std::string& field) {
  for (const auto& r : rows) {
    if (r.field == field) return &r;
  }
  return nullptr;
}

TEST(Telemetry, MessagesBecomeNamedRowsInTheUnitsTheNamesSay) {
  mavlink::GlobalPositionInt g;
  g.time_boot_ms = 12'345;
  g.lat_degE7 = 473'977'420;
  g.lon_degE7 = 85'455'940;
  g.alt_mm = 488'250;
  g.relative_alt_mm = -1'500;
  g.vx_cm_s = 150;
  g.vy_cm_s = -20;
  g.vz_cm_s = 5;
  g.hdg_cdeg = 9000;
  auto rows = telemetry_rows(mavlink::Message{g}, 777);
  ASSERT_EQ(rows.size(), 8u);
  for (const auto& r : rows) {
    ASSERT_TRUE(r.t_fc_ns);
    EXPECT_EQ(*r.t_fc_ns, 12'345 * kNsPerMs);
    EXPECT_EQ(r.t_rx_ns, 777);
  }
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.lat_deg")->value, 47.397742);
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.alt_msl_m")->value, 488.25);
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.relative_alt_m")->value, -1.5);
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.vn_m_s")->value, 1.5);
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.ve_m_s")->value, -0.2);
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.vd_m_s")->value, 0.05);
  EXPECT_DOUBLE_EQ(find(rows, "global_position_int.hdg_deg")->value, 90.0);
  g.hdg_cdeg = UINT16_MAX;  // unknown heading: no row rather than 655.35 deg
  EXPECT_EQ(find(telemetry_rows(mavlink::Message{g}, 0), "global_position_int.hdg_deg"), nullptr);

  mavlink::Attitude a;
  a.time_boot_ms = 1;
  a.roll_rad = 0.25f;
  a.yawspeed_rad_s = -0.5f;
  rows = telemetry_rows(mavlink::Message{a}, 0);
  ASSERT_EQ(rows.size(), 6u);
  EXPECT_DOUBLE_EQ(find(rows, "attitude.roll_rad")->value, 0.25);
  EXPECT_DOUBLE_EQ(find(rows, "attitude.yawspeed_rad_s")->value, -0.5);

  mavlink::DistanceSensor d;
  d.time_boot_ms = 2;
  d.current_distance_cm = 123;
  d.orientation = 25;  // MAV_SENSOR_ROTATION_PITCH_270: down
  rows = telemetry_rows(mavlink::Message{d}, 0);
  EXPECT_DOUBLE_EQ(find(rows, "distance_sensor.current_distance_m")->value, 1.23);
  EXPECT_DOUBLE_EQ(find(rows, "distance_sensor.orientation")->value, 25.0);
  EXPECT_EQ(find(rows, "distance_sensor.signal_quality_pct"), nullptr);  // 0 = unknown

  mavlink::VfrHud hud;
  hud.groundspeed_m_s = 3.5f;
  rows = telemetry_rows(mavlink::Message{hud}, 99);
  ASSERT_FALSE(rows.empty());
  EXPECT_FALSE(rows.front().t_fc_ns);  // VFR_HUD has no time field: arrival stamp
  EXPECT_DOUBLE_EQ(find(rows, "vfr_hud.groundspeed_m_s")->value, 3.5);

  mavlink::GpsRawInt gps;
  gps.time_usec = 1'700'000'000'000'000ULL;  // UNIX time, not FC boot time: not mappable
  EXPECT_FALSE(telemetry_rows(mavlink::Message{gps}, 0).front().t_fc_ns);

  EXPECT_TRUE(telemetry_rows(mavlink::Message{mavlink::Timesync{}}, 0).empty());
}

TelemetryRow row(std::optional<int64_t> t_fc, int64_t t_rx, const std::string& field, double v) {
  return TelemetryRow{t_fc, t_rx, field, v};
}

TEST(Telemetry, StamperWaitsForTimesyncThenMapsSortsAndKeepsTimeOrder) {
  TelemetryStamperOptions so;
  so.reorder_ns = 100;
  TelemetryStamper st(so);
  const int64_t offset = 7 * kNsPerSec;  // fc = local + 7 s
  st.add(row(offset + 1000, 1010, "b", 2.0));
  st.add(row(offset + 900, 1020, "a", 1.0));  // measured earlier, arrived later
  st.add(row(std::nullopt, 1030, "hud", 3.0));
  EXPECT_TRUE(st.release(5000, std::nullopt, false).empty());  // no TIMESYNC yet: hold
  EXPECT_EQ(st.held(), 3u);

  auto out = st.release(1100, offset, false);  // cutoff 1000: the 1030 arrival waits
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].field, "a");
  EXPECT_EQ(out[0].t_ns, 900);
  EXPECT_EQ(out[1].field, "b");
  EXPECT_EQ(out[1].t_ns, 1000);
  EXPECT_EQ(st.held(), 1u);

  st.add(row(offset + 950, 1200, "late", 4.0));  // older than something already written
  out = st.release(2000, offset, false);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].field, "hud");
  EXPECT_EQ(out[0].t_ns, 1030);
  EXPECT_EQ(st.stats().out_of_order, 1u);
  EXPECT_EQ(st.stats().rx_stamped, 0u);
  EXPECT_EQ(st.stats().released, 3u);
}

TEST(Telemetry, StamperGivesUpOnTimesyncAtTheEndAndSaysHowManyRowsArrivalStamped) {
  TelemetryStamper st;
  st.add(row(123 * kNsPerMs, 2000, "x", 1.0));
  st.add(row(std::nullopt, 1000, "hud", 2.0));
  auto out = st.release(3000, std::nullopt, true);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].field, "hud");  // sorted on the arrival stamps
  EXPECT_EQ(out[1].t_ns, 2000);
  EXPECT_EQ(st.stats().rx_stamped, 1u);  // only the row that had an FC time to lose

  TelemetryStamperOptions small;
  small.max_held = 2;
  TelemetryStamper overflow(small);
  for (int i = 0; i < 3; ++i) overflow.add(row(int64_t{i}, 10 + i, "y", 0.0));
  EXPECT_EQ(overflow.release(100, std::nullopt, false).size(), 3u);  // bounded memory
  EXPECT_EQ(overflow.stats().rx_stamped, 3u);
}

}  // namespace
}  // namespace vn::app
