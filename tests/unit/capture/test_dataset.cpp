// Dataset source and recorder: round trip, EuRoC parsing, time-ordered merge, pacing, drops.
// Built twice: VN_DATASET_TESTS_IMGCODECS=0 (THREADED, also run under TSan) holds the tests that
// never touch OpenCV imgcodecs, whose first use initialises GDAL with a lock-order inversion
// TSan reports; =1 holds the PNG tests.
#include <gtest/gtest.h>

#include <fstream>
#include <future>
#include <opencv2/imgcodecs.hpp>

#include "capture/dataset_recorder.hpp"
#include "capture/dataset_source.hpp"

namespace vn::capture {
namespace {

namespace fs = std::filesystem;

[[maybe_unused]] fs::path fresh_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / fmt::format("vn_capture_{}_{}_{}", name, ::getpid(),
                                              ::testing::UnitTest::GetInstance()->random_seed());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

[[maybe_unused]] cv::Mat pattern(int w, int h, int salt) {
  cv::Mat m(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x)
      m.at<uint8_t>(y, x) = static_cast<uint8_t>((x * 5 + y * 3 + salt * 17) & 0xFF);
  }
  return m;
}

[[maybe_unused]] void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

constexpr int64_t kT0 = 1403636579763555584;  // a EuRoC-sized stamp: precision matters
constexpr int64_t kFramePeriod = 50'000'000;  // 20 Hz
constexpr int64_t kImuPeriod = 5'000'000;     // 200 Hz

struct Recorded {
  std::vector<Frame> frames;
  std::vector<ImuSample> imu;
  std::vector<RangeReading> range;
  std::vector<TelemetrySample> telemetry;
  std::vector<GroundTruthSample> truth;
};

[[maybe_unused]] Recorded make_streams(int n_frames) {
  Recorded r;
  for (int i = 0; i < n_frames; ++i) {
    Frame f;
    f.t_exposure_ns = kT0 + i * kFramePeriod;
    f.seq = static_cast<uint64_t>(i);
    f.gray = pattern(40, 30, i);
    r.frames.push_back(f);
  }
  for (int i = 0; i <= n_frames * 10; ++i) {
    ImuSample m;
    m.t_sample_ns = kT0 + i * kImuPeriod;  // every 10th shares a stamp with a frame
    m.gyro_rad_s = Vec3(0.1 * i, -1.0 / 3.0, 1e-9 * i);
    m.accel_m_s2 = Vec3(0.01, std::sqrt(2.0) * i, 9.80665);
    r.imu.push_back(m);
  }
  for (int i = 0; i < n_frames; ++i) {
    RangeReading rr;
    rr.t_sample_ns = kT0 + i * kFramePeriod + 1'000'000;
    rr.range_m = 1.5 + 0.001 * i;
    rr.valid = i % 3 != 0;
    r.range.push_back(rr);
    r.telemetry.push_back(
        TelemetrySample{kT0 + i * kFramePeriod + 2'000'000, "relative_alt_m", 1.25 + i});
    GroundTruthSample g;
    g.t_ns = kT0 + i * kFramePeriod;
    g.T_world_body.linear() =
        Quat(Eigen::AngleAxisd(0.1 * i - 0.5, Vec3(0.2, -0.3, 1.0).normalized()))
            .toRotationMatrix();
    g.T_world_body.translation() = Vec3(0.5 * i, -1.0 / 7.0, 1.5);
    g.v_world_m_s = Vec3(0.5 / 0.05, 0.0, -1.0 / 3.0);
    r.truth.push_back(g);
  }
  return r;
}

[[maybe_unused]] void record(const Recorded& r, const RecorderOptions& o) {
  auto rec = DatasetRecorder::start(o);
  ASSERT_TRUE(rec) << rec.error().describe();
  for (const auto& m : r.imu) ASSERT_TRUE((*rec)->add_imu(m));
  for (const auto& x : r.range) ASSERT_TRUE((*rec)->add_range(x));
  for (const auto& t : r.telemetry) ASSERT_TRUE((*rec)->add_telemetry(t));
  for (const auto& g : r.truth) ASSERT_TRUE((*rec)->add_groundtruth(g));
  for (const auto& f : r.frames) ASSERT_TRUE((*rec)->add_frame(f));
  ASSERT_TRUE((*rec)->stop());
  const RecorderStats s = (*rec)->stats();
  EXPECT_EQ(s.frames_written, r.frames.size());
  EXPECT_EQ(s.frames_dropped, 0u);
  EXPECT_EQ(s.samples_written, r.imu.size() + r.range.size() + r.telemetry.size() + r.truth.size());
  EXPECT_EQ(s.write_errors, 0u);
}

[[maybe_unused]] void expect_round_trip(RecordImageFormat format) {
  const fs::path dir = fresh_dir(format == RecordImageFormat::kPng ? "rt_png" : "rt_pgm");
  const Recorded in = make_streams(12);
  RecorderOptions o;
  o.dir = dir;
  o.image_format = format;
  o.frame_queue = 64;
  o.sample_queue = 1024;
  CameraCalibration cal;
  cal.width = 40;
  cal.height = 30;
  cal.fx = 123.25;
  o.camera = cal;
  record(in, o);

  DatasetSource src(DatasetSourceOptions{dir});
  ASSERT_TRUE(src.open());
  EXPECT_EQ(src.info().frames, 12u);
  EXPECT_EQ(src.info().imu_samples, in.imu.size());
  EXPECT_EQ(src.info().range_readings, in.range.size());
  EXPECT_EQ(src.info().telemetry_samples, in.telemetry.size());
  EXPECT_EQ(src.info().frame_period_ns, kFramePeriod);
  ASSERT_TRUE(src.camera_calibration());
  EXPECT_DOUBLE_EQ(src.camera_calibration()->fx, 123.25);
  EXPECT_EQ(src.format().width, 40);

  Recorded out;
  int64_t last_t = 0;
  std::string order;  // event kinds at the first frame's stamp
  for (;;) {
    auto e = src.next_event();
    ASSERT_TRUE(e) << e.error().describe();
    if (!e->has_value()) break;
    int64_t t = 0;
    std::visit(
        [&](auto& v) {
          using T = std::decay_t<decltype(v)>;
          if constexpr (std::is_same_v<T, Frame>) {
            t = v.t_exposure_ns;
            out.frames.push_back(v);
          } else if constexpr (std::is_same_v<T, ImuSample>) {
            t = v.t_sample_ns;
            out.imu.push_back(v);
          } else if constexpr (std::is_same_v<T, RangeReading>) {
            t = v.t_sample_ns;
            out.range.push_back(v);
          } else {
            t = v.t_ns;
            out.telemetry.push_back(v);
          }
          if (t == kT0) order += std::is_same_v<T, Frame> ? 'F' : 'I';
        },
        **e);
    EXPECT_GE(t, last_t) << "events out of time order";
    last_t = t;
  }
  EXPECT_TRUE(src.exhausted());
  EXPECT_EQ(order, "IF");  // the IMU sample at the frame's stamp comes first

  ASSERT_EQ(out.frames.size(), in.frames.size());
  for (size_t i = 0; i < in.frames.size(); ++i) {
    EXPECT_EQ(out.frames[i].t_exposure_ns, in.frames[i].t_exposure_ns);
    EXPECT_EQ(out.frames[i].seq, i);
    EXPECT_EQ(cv::countNonZero(out.frames[i].gray != in.frames[i].gray), 0) << "frame " << i;
  }
  ASSERT_EQ(out.imu.size(), in.imu.size());
  for (size_t i = 0; i < in.imu.size(); ++i) {
    EXPECT_EQ(out.imu[i].t_sample_ns, in.imu[i].t_sample_ns);
    EXPECT_EQ(out.imu[i].gyro_rad_s, in.imu[i].gyro_rad_s);  // %.17g: exact doubles
    EXPECT_EQ(out.imu[i].accel_m_s2, in.imu[i].accel_m_s2);
  }
  ASSERT_EQ(out.range.size(), in.range.size());
  for (size_t i = 0; i < in.range.size(); ++i) {
    EXPECT_EQ(out.range[i].t_sample_ns, in.range[i].t_sample_ns);
    EXPECT_EQ(out.range[i].range_m, in.range[i].range_m);
    EXPECT_EQ(out.range[i].valid, in.range[i].valid);
  }
  ASSERT_EQ(out.telemetry.size(), in.telemetry.size());
  EXPECT_EQ(out.telemetry[3].field, "relative_alt_m");
  EXPECT_EQ(out.telemetry[3].value, 4.25);
  // Ground truth: EuRoC columns, read back by the same parser replay uses.
  EXPECT_TRUE(src.info().has_groundtruth);
  ASSERT_EQ(src.ground_truth().size(), in.truth.size());
  for (size_t i = 0; i < in.truth.size(); ++i) {
    const GroundTruthSample& a = in.truth[i];
    const GroundTruthSample& b = src.ground_truth()[i];
    EXPECT_EQ(b.t_ns, a.t_ns);
    EXPECT_EQ(b.T_world_body.translation(), a.T_world_body.translation());
    EXPECT_LT((b.T_world_body.linear() - a.T_world_body.linear()).norm(), 1e-12) << i;
    ASSERT_TRUE(b.v_world_m_s);
    EXPECT_EQ(*b.v_world_m_s, *a.v_world_m_s);
  }
  fs::remove_all(dir);
}

#if VN_DATASET_TESTS_IMGCODECS
TEST(DatasetRoundTrip, PngFramesTimestampsImuRangeTelemetry) {
  expect_round_trip(RecordImageFormat::kPng);
}
#else
TEST(DatasetRoundTrip, RawPgmFrames) {
  expect_round_trip(RecordImageFormat::kPgm);
}
#endif

#if !VN_DATASET_TESTS_IMGCODECS
TEST(DatasetRecorder, FullQueueDropsFramesWithoutBlockingTheProducer) {
  const fs::path dir = fresh_dir("drops");
  std::promise<void> entered;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> hook_calls{0};
  RecorderOptions o;
  o.dir = dir;
  o.image_format = RecordImageFormat::kPgm;
  o.frame_queue = 3;
  o.sample_queue = 5;
  o.before_frame_write = [&] {
    if (hook_calls.fetch_add(1) == 0) {
      entered.set_value();
      released.wait();  // the "disk" stalls on the first frame
    }
  };
  auto rec = DatasetRecorder::start(o);
  ASSERT_TRUE(rec) << rec.error().describe();
  const Recorded in = make_streams(10);
  ASSERT_TRUE((*rec)->add_frame(in.frames[0]));
  entered.get_future().wait();  // the writer holds frame 0 and is stuck
  int accepted = 0;
  for (size_t i = 1; i < 10; ++i) accepted += (*rec)->add_frame(in.frames[i]) ? 1 : 0;
  int samples = 0;
  for (size_t i = 0; i < 8; ++i) samples += (*rec)->add_imu(in.imu[i]) ? 1 : 0;
  EXPECT_EQ(accepted, 3);
  EXPECT_EQ(samples, 5);
  RecorderStats s = (*rec)->stats();
  EXPECT_EQ(s.frames_dropped, 6u);
  EXPECT_EQ(s.samples_dropped, 3u);
  release.set_value();
  ASSERT_TRUE((*rec)->stop());
  s = (*rec)->stats();
  EXPECT_EQ(s.frames_written, 4u);
  EXPECT_EQ(s.samples_written, 5u);
  // After stop, nothing more is accepted, and that is counted too.
  EXPECT_FALSE((*rec)->add_frame(in.frames[0]));
  EXPECT_EQ((*rec)->stats().frames_dropped, 7u);

  DatasetSource src(DatasetSourceOptions{dir});
  ASSERT_TRUE(src.open());
  ASSERT_EQ(src.info().frames, 4u);  // frames 0..3: the ones accepted
  EXPECT_EQ(src.info().imu_samples, 5u);
  for (int i = 0; i < 4; ++i) {
    auto f = src.next(0);
    ASSERT_TRUE(f && f->has_value());
    EXPECT_EQ((*f)->t_exposure_ns, in.frames[static_cast<size_t>(i)].t_exposure_ns);
  }
  fs::remove_all(dir);
}

TEST(DatasetRecorder, ConcurrentProducersAllLand) {
  const fs::path dir = fresh_dir("concurrent");
  RecorderOptions o;
  o.dir = dir;
  o.image_format = RecordImageFormat::kPgm;
  o.frame_queue = 1000;
  o.sample_queue = 100000;
  auto rec = DatasetRecorder::start(o);
  ASSERT_TRUE(rec);
  const Recorded in = make_streams(20);
  std::thread imu([&] {
    for (const auto& m : in.imu) (*rec)->add_imu(m);
  });
  std::thread cam([&] {
    for (const auto& f : in.frames) (*rec)->add_frame(f);
  });
  imu.join();
  cam.join();
  ASSERT_TRUE((*rec)->stop());
  EXPECT_EQ((*rec)->stats().frames_written, 20u);
  EXPECT_EQ((*rec)->stats().samples_written, in.imu.size());
  fs::remove_all(dir);
}

#endif

#if VN_DATASET_TESTS_IMGCODECS
// A folder written the way EuRoC ships it (not by our recorder).
TEST(DatasetSource, ReadsAnEurocFolderWithGapsBadRowsAndMissingImages) {
  const fs::path dir = fresh_dir("euroc");
  const fs::path cam = dir / "mav0" / "cam0";
  fs::create_directories(cam / "data");
  std::string csv = "#timestamp [ns],filename\r\n";  // CRLF as some tools write it
  const int64_t ts[] = {kT0,
                        kT0 + kFramePeriod,
                        kT0 + 2 * kFramePeriod,
                        kT0 + 5 * kFramePeriod /* 2 missing */,
                        kT0 + 4 * kFramePeriod /* back */,
                        kT0 + 6 * kFramePeriod /* file missing */,
                        kT0 + 7 * kFramePeriod};
  for (size_t i = 0; i < std::size(ts); ++i) {
    const std::string name = fmt::format("{}.png", ts[i]);
    if (i != 5) cv::imwrite((cam / "data" / name).string(), pattern(16, 12, static_cast<int>(i)));
    csv += fmt::format("{},{}\r\n", ts[i], name);
  }
  write_text(cam / "data.csv", csv);
  write_text(cam / "sensor.yaml",
             "%YAML:1.0\n"
             "sensor_type: camera\n"
             "comment: VI-Sensor cam0 (MT9M034)\n"
             "T_BS:\n  cols: 4\n  rows: 4\n"
             "  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,\n"
             "         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,\n"
             "        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,\n"
             "         0.0, 0.0, 0.0, 1.0]\n"
             "rate_hz: 20\n"
             "resolution: [752, 480]\n"
             "camera_model: pinhole\n"
             "intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv\n"
             "distortion_model: radial-tangential\n"
             "distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]\n");
  write_text(dir / "mav0" / "imu0" / "data.csv",
             "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
             "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n" +
                 fmt::format("{},-0.099134701513277898,0.14730578886832138,0.02722713633111154,"
                             "8.1476917083333333,-0.37592158333333331,-2.4026292499999999\n",
                             kT0 - 1000));
  write_text(dir / "mav0" / "state_groundtruth_estimate0" / "data.csv",
             "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
             "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
             "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
             "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n" +
                 fmt::format("{},4.688319,-1.786938,0.783338,0.534108,-0.153029,-0.827383,"
                             "-0.082152,-0.027876,0.033207,0.800006,-0.003172,0.021267,0.078502,"
                             "-0.025266,0.136696,0.075593\n",
                             kT0));

  DatasetSource src(DatasetSourceOptions{dir});
  ASSERT_TRUE(src.open());
  const auto& cal = src.camera_calibration();
  ASSERT_TRUE(cal);
  EXPECT_EQ(cal->width, 752);
  EXPECT_EQ(cal->height, 480);
  EXPECT_DOUBLE_EQ(cal->fx, 458.654);
  EXPECT_DOUBLE_EQ(cal->cy, 248.375);
  EXPECT_EQ(cal->model, DistortionModel::kRadtan);
  EXPECT_DOUBLE_EQ(cal->distortion[0], -0.28340811);
  EXPECT_DOUBLE_EQ(cal->T_body_cam.matrix()(0, 1), -0.999880929698);
  EXPECT_DOUBLE_EQ(cal->T_body_cam.translation().y(), -0.064676986768);
  EXPECT_FALSE(cal->placeholder);
  ASSERT_EQ(src.ground_truth().size(), 1u);
  EXPECT_DOUBLE_EQ(src.ground_truth()[0].T_world_body.translation().x(), 4.688319);
  ASSERT_TRUE(src.ground_truth()[0].v_world_m_s);
  EXPECT_DOUBLE_EQ(src.ground_truth()[0].v_world_m_s->z(), 0.800006);
  EXPECT_EQ(src.info().rows_rejected, 1u);  // the backwards row
  EXPECT_EQ(src.info().frames, 6u);

  auto e = src.next_event();  // IMU sample before the first frame
  ASSERT_TRUE(e && e->has_value());
  ASSERT_TRUE(std::holds_alternative<ImuSample>(**e));
  EXPECT_DOUBLE_EQ(std::get<ImuSample>(**e).accel_m_s2.x(), 8.1476917083333333);
  std::vector<uint64_t> seqs;
  while (true) {
    auto f = src.next(0);
    ASSERT_TRUE(f);
    if (!f->has_value()) break;
    seqs.push_back((*f)->seq);
  }
  EXPECT_EQ(seqs, (std::vector<uint64_t>{0, 1, 2, 5, 7}));  // frame 6's file is missing
  EXPECT_EQ(src.stats().decode_errors, 1u);
  EXPECT_EQ(src.stats().dropped, 2u);  // the recorded gap 2 → 5
  EXPECT_EQ(src.stats().timestamp_rejects, 1u);
  fs::remove_all(dir);
}

#else
TEST(DatasetSource, BadInputsAreErrorsThatNameTheFile) {
  const fs::path dir = fresh_dir("bad");
  DatasetSource none(DatasetSourceOptions{dir});
  auto s = none.open();
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kNotFound);
  write_text(dir / "mav0" / "cam0" / "data.csv", "#timestamp [ns],filename\n12x,a.png\n");
  DatasetSource bad(DatasetSourceOptions{dir});
  s = bad.open();
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("data.csv:2"), std::string::npos) << s.error().message;
  fs::remove_all(dir);
}

TEST(DatasetSource, RealtimePlaybackSleepsTheRecordedSpacingOverSpeed) {
  const fs::path dir = fresh_dir("pace");
  const Recorded in = make_streams(5);
  RecorderOptions o;
  o.dir = dir;
  o.image_format = RecordImageFormat::kPgm;
  record(in, o);
  FakeClock clock(7 * kNsPerSec);
  int64_t slept = 0;
  DatasetSourceOptions so{dir};
  so.realtime = true;
  so.speed = 2.0;
  so.with_imu = false;
  so.with_range = false;
  so.with_telemetry = false;
  DatasetSource src(so, &clock, [&](int64_t ns) {
    slept += ns;
    clock.advance_ns(ns);
  });
  ASSERT_TRUE(src.open());
  int64_t first_clock = 0;
  for (int i = 0; i < 5; ++i) {
    auto f = src.next(0);
    ASSERT_TRUE(f && f->has_value());
    if (i == 0) first_clock = clock.now_ns();
    // Frame i is delivered at first + i·period/2 on the clock.
    EXPECT_EQ(clock.now_ns() - first_clock, i * kFramePeriod / 2);
  }
  EXPECT_EQ(slept, 4 * kFramePeriod / 2);
  fs::remove_all(dir);
}

TEST(Pgm, WriteReadRoundTripAndRejectsBadFiles) {
  const fs::path dir = fresh_dir("pgm");
  const cv::Mat img = pattern(33, 17, 4);
  ASSERT_TRUE(write_pgm(dir / "a.pgm", img));
  auto back = read_pgm(dir / "a.pgm");
  ASSERT_TRUE(back) << back.error().describe();
  EXPECT_EQ(cv::countNonZero(*back != img), 0);
  write_text(dir / "c.pgm", std::string("P5\n# a comment\n2 2\n255\n") + "abcd");
  auto commented = read_pgm(dir / "c.pgm");
  ASSERT_TRUE(commented);
  EXPECT_EQ(commented->at<uint8_t>(1, 1), 'd');
  write_text(dir / "t.pgm", "P5\n4 4\n255\nab");
  EXPECT_FALSE(read_pgm(dir / "t.pgm"));  // truncated
  write_text(dir / "p2.pgm", "P2\n1 1\n255\n7\n");
  EXPECT_FALSE(read_pgm(dir / "p2.pgm"));  // ASCII PGM not supported
  EXPECT_FALSE(write_pgm(dir / "x.pgm", cv::Mat(2, 2, CV_8UC3)));
  fs::remove_all(dir);
}
#endif

}  // namespace
}  // namespace vn::capture
