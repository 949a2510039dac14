// The built-in engine binary vision-nav-vio and its IPC glue: config ↔ calibration against the
// service's own make_config, the pose layout read back by the service's to_vio_output, ring
// frames, the worker thread, then the real binary spawned by the real EngineSupervisor on
// simulator frames + IMU, and spawned directly to check shutdown and bad-config exit codes.

#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <opencv2/core/utility.hpp>
#include <string>
#include <thread>
#include <vector>

#include "core/time.hpp"
#include "shim/channel.hpp"
#include "shim/engine.hpp"
#include "shim/frame_ring.hpp"
#include "shim/vio_estimator.hpp"
#include "sim/calibration.hpp"
#include "sim/simulator.hpp"
#include "vision-nav-vio/engine_ipc.hpp"

extern char** environ;  // NOLINT(readability-redundant-declaration)

namespace vn::vio_engine {
namespace {

const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);  // OpenCV's thread pool is invisible to TSan; render serially
  return true;
}();

namespace fs = std::filesystem;
using namespace std::chrono_literals;

CameraCalibration test_camera() {
  sim::SimOptions o;
  CameraCalibration c = sim::calibration_of(o);
  c.timeshift_cam_imu_s = 0.0042;
  Iso3 T = Iso3::Identity();
  T.linear() = R_body_cam_downward() * exp_so3(Vec3(0.02, -0.01, 0.03));
  T.translation() = Vec3(0.05, -0.02, -0.03);
  c.T_body_cam = T;
  return c;
}

TEST(VioEngineIpc, ConfigFromTheServicesMakeConfigGivesBackTheCalibration) {
  for (const DistortionModel model :
       {DistortionModel::kRadtan, DistortionModel::kEquidistant, DistortionModel::kNone}) {
    CameraCalibration c = test_camera();
    c.model = model;
    if (model == DistortionModel::kEquidistant) c.distortion = {0.01, -0.02, 0.003, -0.001};
    if (model == DistortionModel::kNone) c.distortion = {0, 0, 0, 0};
    auto config = shim::make_config(c, 200.0, 20.0);
    ASSERT_TRUE(config) << config.error().message;
    auto back = calibration_from_config(*config);
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->model, model);
    EXPECT_EQ(back->width, c.width);
    EXPECT_EQ(back->height, c.height);
    EXPECT_DOUBLE_EQ(back->fx, c.fx);
    EXPECT_DOUBLE_EQ(back->fy, c.fy);
    EXPECT_DOUBLE_EQ(back->cx, c.cx);
    EXPECT_DOUBLE_EQ(back->cy, c.cy);
    for (std::size_t i = 0; i < 4; ++i) EXPECT_DOUBLE_EQ(back->distortion[i], c.distortion[i]);
    // T_cam_imu on the wire is the inverse of T_body_cam; the engine inverts it back.
    EXPECT_LT((back->T_body_cam.matrix() - c.T_body_cam.matrix()).norm(), 1e-12);
    EXPECT_DOUBLE_EQ(back->timeshift_cam_imu_s, c.timeshift_cam_imu_s);
    EXPECT_FALSE(back->placeholder);
  }
}

TEST(VioEngineIpc, BadConfigsAreRefusedNamingTheField) {
  auto good = shim::make_config(test_camera(), 200.0, 20.0);
  ASSERT_TRUE(good);
  const auto refused = [](const shim::Config& c, const std::string& field) {
    auto r = calibration_from_config(c);
    ASSERT_FALSE(r) << field;
    EXPECT_NE(r.error().message.find(field), std::string::npos) << r.error().message;
  };
  shim::Config c = *good;
  c.intrinsics.model = "fisheye";
  refused(c, "model");
  c = *good;
  c.intrinsics.fx = 0.0;
  refused(c, "fx");
  c = *good;
  c.intrinsics.distortion_coeffs.pop_back();
  refused(c, "distortion_coeffs");
  c = *good;
  c.intrinsics.width = 0;
  refused(c, "width");
  c = *good;
  for (int i = 0; i < 3; ++i) c.T_cam_imu[static_cast<std::size_t>(i * 4 + i)] *= 1.1;  // scaled
  refused(c, "T_cam_imu");
  c = *good;
  c.T_cam_imu[0] = -c.T_cam_imu[0];  // a reflection: det −1
  c.T_cam_imu[1] = -c.T_cam_imu[1];
  c.T_cam_imu[2] = -c.T_cam_imu[2];
  refused(c, "T_cam_imu");
  c = *good;
  c.T_cam_imu[12] = 1.0;
  refused(c, "T_cam_imu");
  c = *good;
  c.timeshift_cam_imu_s = 3.0;
  refused(c, "timeshift_cam_imu_s");
}

TEST(VioEngineIpc, PoseLayoutIsWhatTheServiceReadsBack) {
  vio::VioEstimate e;
  e.t_ns = 1'234'567'891;
  e.T_world_body.linear() = exp_so3(Vec3(0.1, -0.2, 0.7));
  e.T_world_body.translation() = Vec3(1.5, -2.0, 0.75);
  e.v_world_m_s = Vec3(0.3, 0.2, -0.1);
  Mat6 cov;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) cov(r, c) = r == c ? 1.0 + r : 0.01 * (r + 1) * (c + 1);
  }
  e.pose_covariance = cov;
  Mat3 vcov;
  vcov << 0.04, 0.001, 0.002, 0.001, 0.05, 0.003, 0.002, 0.003, 0.06;
  e.velocity_covariance = vcov;
  e.feature_count = 87;
  e.reset_counter = 2;
  e.state = EstimatorState::kConverging;
  const shim::Pose p = pose_from_estimate(e);
  EXPECT_EQ(p.ts_us, 1'234'567);
  EXPECT_EQ(p.state, "converging");
  EXPECT_EQ(p.feature_count, 87U);
  EXPECT_EQ(p.reset_counter, 2U);
  // Row-major upper triangle: index 1 is (0,1), 6 is (1,1), 11 is (2,2), 20 is (5,5).
  EXPECT_DOUBLE_EQ(p.covariance[1], cov(0, 1));
  EXPECT_DOUBLE_EQ(p.covariance[5], cov(0, 5));
  EXPECT_DOUBLE_EQ(p.covariance[6], cov(1, 1));
  EXPECT_DOUBLE_EQ(p.covariance[11], cov(2, 2));
  EXPECT_DOUBLE_EQ(p.covariance[20], cov(5, 5));
  ASSERT_TRUE(p.velocity_covariance);
  EXPECT_DOUBLE_EQ((*p.velocity_covariance)[1], vcov(0, 1));
  EXPECT_DOUBLE_EQ((*p.velocity_covariance)[3], vcov(1, 1));
  EXPECT_DOUBLE_EQ((*p.velocity_covariance)[5], vcov(2, 2));
  // Through the codec and the service's own reader, nothing moves.
  auto bytes = shim::encode(p);
  ASSERT_TRUE(bytes);
  auto decoded = shim::decode(*bytes);
  ASSERT_TRUE(decoded);
  const auto& q = std::get<shim::Pose>(*decoded);
  const VioOutput out = shim::to_vio_output(q, 0);
  EXPECT_LT((out.position_m - e.T_world_body.translation()).norm(), 1e-12);
  EXPECT_LT(out.orientation.angularDistance(Quat(e.T_world_body.linear())), 1e-9);
  EXPECT_LT((out.velocity_m_s - e.v_world_m_s).norm(), 1e-12);
  EXPECT_LT((out.pose_covariance - cov).norm(), 1e-12);
  EXPECT_LT((out.velocity_covariance - vcov).norm(), 1e-12);
  EXPECT_EQ(out.feature_count, 87);

  const shim::Pose init = init_pose(2'000'000'500, 1);
  EXPECT_EQ(init.state, "init");
  EXPECT_EQ(init.ts_us, 2'000'000);
  EXPECT_EQ(init.reset_counter, 1U);
  EXPECT_GE(init.covariance[0], 1e6);
  EXPECT_GE(init.covariance[20], 1e6);
}

TEST(VioEngineIpc, RingFramesBecomeGrayImages) {
  const uint32_t w = 90;
  const uint32_t h = 30;
  shim::RingFrameInfo info;
  info.width = w;
  info.height = h;
  // GRAY8 with row padding.
  info.format = shim::PixelFormat::kGray8;
  info.stride = 96;
  std::vector<uint8_t> px(static_cast<std::size_t>(info.stride) * h, 0);
  for (uint32_t y = 0; y < h; ++y) {
    for (uint32_t x = 0; x < w; ++x) px[y * info.stride + x] = static_cast<uint8_t>(x + y);
  }
  auto g = gray_from_ring(info, px);
  ASSERT_TRUE(g) << g.error().message;
  ASSERT_EQ(g->cols, 90);
  ASSERT_EQ(g->rows, 30);
  EXPECT_EQ(g->type(), CV_8UC1);
  EXPECT_EQ(g->at<uint8_t>(7, 50), 57);
  // The image is a copy: the buffer may be reused at once.
  px[7 * info.stride + 50] = 0;
  EXPECT_EQ(g->at<uint8_t>(7, 50), 57);
  // NV12: the luma plane.
  info.format = shim::PixelFormat::kNv12;
  info.stride = w;
  std::vector<uint8_t> nv12(static_cast<std::size_t>(w) * (h + h / 2), 128);
  nv12[3 * w + 4] = 200;
  g = gray_from_ring(info, nv12);
  ASSERT_TRUE(g) << g.error().message;
  EXPECT_EQ(g->at<uint8_t>(3, 4), 200);
  nv12.resize(static_cast<std::size_t>(w) * h);  // chroma missing
  EXPECT_FALSE(gray_from_ring(info, nv12));
  // RGB8 is converted.
  info.format = shim::PixelFormat::kRgb8;
  info.stride = w * 3;
  std::vector<uint8_t> rgb(static_cast<std::size_t>(w) * 3 * h, 0);
  for (std::size_t i = 0; i < rgb.size(); i += 3) rgb[i + 1] = 200;  // pure green
  g = gray_from_ring(info, rgb);
  ASSERT_TRUE(g) << g.error().message;
  EXPECT_NEAR(g->at<uint8_t>(10, 10), 0.587 * 200, 1.0);
  // A payload too small for the announced shape is refused with the frame's description.
  info.format = shim::PixelFormat::kGray8;
  info.stride = w;
  auto bad = gray_from_ring(info, std::vector<uint8_t>(100, 0));
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("90x30"), std::string::npos) << bad.error().message;
}

/// A small, cheap simulated camera (the engine is built Debug in tests).
sim::SimOptions small_sim(const std::string& trajectory, double duration_s) {
  sim::SimOptions o;
  o.trajectory = trajectory;
  o.duration_s = duration_s;
  o.camera.width = 320;
  o.camera.height = 240;
  o.camera.fx = o.camera.fy = 200.0;
  o.camera.cx = 159.5;
  o.camera.cy = 119.5;
  o.camera_fps = 20.0;
  o.imu_rate_hz = 200.0;
  return o;
}

TEST(VioEngineWorker, AnswersEveryFrameInOrderAndDropsOnlyFramesWhenBehind) {
  const sim::SimOptions o = small_sim("figure8", 3.0);
  auto sim = sim::Simulator::create(o);
  ASSERT_TRUE(sim);
  WorkerOptions wo;
  wo.max_pending_frames = 1000;  // never behind here: every frame must be answered
  auto worker = Worker::start(vio::VioOptions{}, sim::calibration_of(o), wo);
  ASSERT_TRUE(worker) << worker.error().message;
  std::vector<int64_t> stamps;
  while (auto f = sim->next_frame()) {
    for (const auto& s : sim->imu_until(f->frame.t_exposure_ns + 5 * kNsPerMs)) {
      (*worker)->push_imu(s);
    }
    stamps.push_back(f->frame.t_exposure_ns);
    (*worker)->push_frame(f->frame);
  }
  (*worker)->wait_idle();
  const auto poses = (*worker)->drain_poses();
  ASSERT_EQ(poses.size(), stamps.size());
  EXPECT_EQ((*worker)->processed_frames(), stamps.size());
  EXPECT_EQ((*worker)->dropped_frames(), 0U);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(poses[i].ts_us, stamps[i] / kNsPerUs) << i;  // shift 0 in this run
    EXPECT_TRUE(shim::is_valid_pose_state(poses[i].state)) << poses[i].state;
  }
  EXPECT_EQ(poses.front().state, "init");

  // Behind real time (frames pushed faster than processed, at most 1 pending): frames are
  // dropped, never IMU, and every processed frame still gets its pose.
  auto sim2 = sim::Simulator::create(o);
  ASSERT_TRUE(sim2);
  WorkerOptions tight;
  tight.max_pending_frames = 1;
  auto w2 = Worker::start(vio::VioOptions{}, sim::calibration_of(o), tight);
  ASSERT_TRUE(w2);
  uint64_t pushed = 0;
  while (auto f = sim2->next_frame()) {
    for (const auto& s : sim2->imu_until(f->frame.t_exposure_ns)) (*w2)->push_imu(s);
    (*w2)->push_frame(f->frame);
    ++pushed;
  }
  (*w2)->wait_idle();
  EXPECT_EQ((*w2)->processed_frames() + (*w2)->dropped_frames(), pushed);
  EXPECT_EQ((*w2)->drain_poses().size(), (*w2)->processed_frames());
}

/// A temporary install root with the built engine under libexec/vision-nav (where `cmake
/// --install` puts it).
struct InstallRoot {
  InstallRoot() {
    std::string tmpl = (fs::temp_directory_path() / "vn_vio_engine_XXXXXX").string();
    root = ::mkdtemp(tmpl.data());
    fs::create_directories(root / "libexec/vision-nav");
    fs::create_directories(root / "run");
    fs::copy_file(VN_VIO_ENGINE_PATH, root / "libexec/vision-nav/vision-nav-vio");
  }
  ~InstallRoot() {
    std::error_code ec;
    fs::remove_all(root, ec);
  }
  InstallRoot(const InstallRoot&) = delete;
  InstallRoot& operator=(const InstallRoot&) = delete;
  fs::path root;
};

/// Calls `tick` until `done` holds; the bound only keeps a broken engine from hanging the test
/// (it is not a speed requirement: the engine is a Debug build sharing the machine).
template <class Tick, class Done>
bool pump_until(Tick tick, Done done) {
  const auto give_up = std::chrono::steady_clock::now() + 60s;
  while (!done()) {
    if (std::chrono::steady_clock::now() > give_up) return false;
    tick();
    std::this_thread::sleep_for(1ms);
  }
  return true;
}

TEST(VioEngineBinary, TheSupervisorRunsItAndGetsAPosePerFrame) {
  InstallRoot install;
  const sim::SimOptions o = small_sim("figure8", 6.0);
  auto sim = sim::Simulator::create(o);
  ASSERT_TRUE(sim);
  const CameraCalibration camera = sim::calibration_of(o);

  shim::EngineOptions eo;
  eo.install_dir = install.root;
  eo.runtime_dir = install.root / "run";
  eo.slot_size = static_cast<uint32_t>(o.camera.width * o.camera.height);
  auto entry = shim::find_engine("vio");
  ASSERT_TRUE(entry);
  EXPECT_EQ(entry->binary, "vision-nav-vio");  // the name this target builds and installs
  shim::EngineSupervisor sup(*entry, eo, MonotonicClock::instance());
  auto config = shim::make_config(camera, o.imu_rate_hz, o.camera_fps);
  ASSERT_TRUE(config);
  ASSERT_TRUE(sup.start(*config)) << "spawn";
  ASSERT_TRUE(
      pump_until([&] { sup.tick(); }, [&] { return sup.state() == shim::EngineState::kRunning; }))
      << shim::to_string(sup.state());
  EXPECT_EQ(sup.engine_name(), "vision-nav-vio");

  // Lock step: IMU up to the frame, the frame, then wait for its pose (the ring has few slots).
  std::vector<shim::Pose> poses;
  std::vector<int64_t> stamps;
  while (auto f = sim->next_frame()) {
    for (const auto& s : sim->imu_until(f->frame.t_exposure_ns + 10 * kNsPerMs)) sup.push_imu(s);
    ASSERT_TRUE(sup.push_frame(f->frame));
    stamps.push_back(f->frame.t_exposure_ns);
    const std::size_t want = stamps.size();
    ASSERT_TRUE(pump_until(
        [&] {
          sup.tick();
          for (auto& p : sup.drain_poses()) poses.push_back(std::move(p));
        },
        [&] { return poses.size() >= want; }))
        << "no pose for frame " << want - 1 << ", engine " << shim::to_string(sup.state());
  }
  ASSERT_EQ(poses.size(), stamps.size());
  EXPECT_EQ(sup.reset_counter(), 0U);  // never restarted: alive kept coming while it worked
  EXPECT_GT(sup.alive_count(), 0U);

  // One pose per frame, stamped with the frame's IMU time, states in a sane progression.
  std::size_t first_estimate = poses.size();
  for (std::size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(poses[i].ts_us, stamps[i] / kNsPerUs) << i;
    ASSERT_TRUE(shim::is_valid_pose_state(poses[i].state)) << poses[i].state;
    if (poses[i].state != "init" && first_estimate == poses.size()) first_estimate = i;
  }
  EXPECT_EQ(poses.front().state, "init");
  ASSERT_LT(first_estimate, poses.size()) << "the engine never produced an estimate";
  for (std::size_t i = first_estimate; i < poses.size(); ++i) {
    EXPECT_NE(poses[i].state, "failed") << i;
    EXPECT_GT(poses[i].feature_count, 0U) << i;
  }
  const std::string final_state = poses.back().state;
  EXPECT_TRUE(final_state == "converging" || final_state == "converged") << final_state;
  // The estimate is the vehicle's: speed within 0.5 m/s of the truth at the end.
  const auto truth = sim->truth_at(poses.back().ts_us * kNsPerUs);
  const Vec3 v(poses.back().velocity[0], poses.back().velocity[1], poses.back().velocity[2]);
  EXPECT_NEAR(v.norm(), truth.v_world_m_s.norm(), 0.5);
  std::printf(
      "supervised vision-nav-vio: %zu frames, %zu poses, first estimate at frame %zu, "
      "final state %s, |v| %.2f vs true %.2f m/s, %lu alive beacons\n",
      stamps.size(), poses.size(), first_estimate, final_state.c_str(), v.norm(),
      truth.v_world_m_s.norm(), static_cast<unsigned long>(sup.alive_count()));

  const pid_t pid = sup.pid();
  ASSERT_GT(pid, 0);
  sup.stop();
  EXPECT_EQ(sup.state(), shim::EngineState::kStopped);
  EXPECT_NE(::kill(pid, 0), 0) << "engine still running after stop()";
}

/// The service's side of IPC v1 done by hand, to see the engine's own exit codes.
struct DirectRun {
  explicit DirectRun(const InstallRoot& install) {
    socket_path = (install.root / "run/direct.sock").string();
    shm_name = "/vn-vio-test-" + std::to_string(::getpid());
    auto l = shim::Listener::bind(socket_path);
    EXPECT_TRUE(l) << l.error().message;
    listener = std::move(*l);
    auto r = shim::FrameRingWriter::create(shm_name, 4, 320 * 240);
    EXPECT_TRUE(r) << r.error().message;
    ring = std::move(*r);
    const std::string bin = (install.root / "libexec/vision-nav/vision-nav-vio").string();
    std::vector<std::string> args{bin,     "--socket",    socket_path,
                                  "--shm", shm_name,      "--slot-count",
                                  "4",     "--slot-size", std::to_string(320 * 240)};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    EXPECT_EQ(::posix_spawn(&pid, bin.c_str(), nullptr, nullptr, argv.data(), environ), 0);
    auto ch = listener.accept(30000);
    EXPECT_TRUE(ch && *ch);
    if (ch && *ch) channel = std::move(**ch);
    auto hello = channel.receive(30000);
    EXPECT_TRUE(hello && *hello);
    if (hello && *hello) {
      const auto* h = std::get_if<shim::Hello>(&**hello);
      EXPECT_TRUE(h != nullptr);
      if (h != nullptr) {
        EXPECT_EQ(h->engine, "vision-nav-vio");
      }
    }
    EXPECT_TRUE(channel.send(shim::HelloAck{}));
  }
  ~DirectRun() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      int status = 0;
      ::waitpid(pid, &status, 0);
    }
  }
  DirectRun(const DirectRun&) = delete;
  DirectRun& operator=(const DirectRun&) = delete;

  /// Waits for the engine to exit (reading and keeping what it sends); its exit status.
  int wait_exit(std::vector<shim::Message>* seen) {
    const auto give_up = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < give_up) {
      int status = 0;
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        pid = -1;
        // What it sent before exiting may still be in the socket: read it to the end.
        for (int i = 0; i < 1000; ++i) {
          auto m = channel.receive(10);
          if (!m || !*m) break;
          if (seen != nullptr) seen->push_back(**m);
        }
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      auto m = channel.receive(10);
      if (m && *m && seen != nullptr) seen->push_back(**m);
    }
    return -1;
  }

  std::string socket_path;
  std::string shm_name;
  shim::Listener listener;
  shim::FrameRingWriter ring;
  shim::Channel channel;
  pid_t pid{-1};
};

TEST(VioEngineBinary, ShutdownEndsItWithExitZero) {
  InstallRoot install;
  DirectRun run(install);
  const sim::SimOptions o = small_sim("hover", 2.0);
  auto sim = sim::Simulator::create(o);
  ASSERT_TRUE(sim);
  // A frame before the config is ignored (no pose, no crash).
  auto f = sim->next_frame();
  ASSERT_TRUE(f);
  const cv::Mat& g = f->frame.gray;
  auto info = run.ring.write(static_cast<uint32_t>(g.cols), static_cast<uint32_t>(g.rows),
                             static_cast<uint32_t>(g.step[0]), shim::PixelFormat::kGray8,
                             f->frame.t_exposure_ns, std::span<const uint8_t>(g.data, g.total()));
  ASSERT_TRUE(info);
  ASSERT_TRUE(
      run.channel.send(shim::FrameReady{f->frame.t_exposure_ns / kNsPerUs, info->seq, info->slot,
                                        info->width, info->height, info->stride, info->format}));
  auto config = shim::make_config(sim::calibration_of(o), o.imu_rate_hz, o.camera_fps);
  ASSERT_TRUE(config);
  ASSERT_TRUE(run.channel.send(*config));
  // Then frames with IMU: each gets a pose.
  int poses = 0;
  int alive = 0;
  std::vector<std::string> logs;
  for (int k = 0; k < 5; ++k) {
    f = sim->next_frame();
    ASSERT_TRUE(f);
    for (const auto& s : sim->imu_until(f->frame.t_exposure_ns)) {
      ASSERT_TRUE(
          run.channel.send(shim::Imu{s.t_sample_ns / kNsPerUs,
                                     {s.gyro_rad_s.x(), s.gyro_rad_s.y(), s.gyro_rad_s.z()},
                                     {s.accel_m_s2.x(), s.accel_m_s2.y(), s.accel_m_s2.z()}}));
    }
    const cv::Mat& img = f->frame.gray;
    info = run.ring.write(static_cast<uint32_t>(img.cols), static_cast<uint32_t>(img.rows),
                          static_cast<uint32_t>(img.step[0]), shim::PixelFormat::kGray8,
                          f->frame.t_exposure_ns, std::span<const uint8_t>(img.data, img.total()));
    ASSERT_TRUE(info);
    ASSERT_TRUE(
        run.channel.send(shim::FrameReady{f->frame.t_exposure_ns / kNsPerUs, info->seq, info->slot,
                                          info->width, info->height, info->stride, info->format}));
    const int want = k + 1;
    ASSERT_TRUE(pump_until(
        [&] {
          auto m = run.channel.receive(5);
          if (!m || !*m) return;
          if (const auto* p = std::get_if<shim::Pose>(&**m)) {
            EXPECT_EQ(p->ts_us, f->frame.t_exposure_ns / kNsPerUs);
            ++poses;
          }
          if (std::holds_alternative<shim::Alive>(**m)) ++alive;
          if (const auto* l = std::get_if<shim::Log>(&**m)) logs.push_back(l->msg);
        },
        [&] { return poses >= want; }));
  }
  EXPECT_EQ(poses, 5);  // none for the frame before the config
  EXPECT_GT(alive, 0);
  bool said_ignored = false;
  for (const auto& l : logs)
    said_ignored = said_ignored || l.find("before config") != std::string::npos;
  EXPECT_TRUE(said_ignored);
  ASSERT_TRUE(run.channel.send(shim::Shutdown{}));
  EXPECT_EQ(run.wait_exit(nullptr), 0);
}

TEST(VioEngineBinary, ABadConfigEndsItWithExitTwoAndSaysWhy) {
  InstallRoot install;
  DirectRun run(install);
  auto config = shim::make_config(test_camera(), 200.0, 20.0);
  ASSERT_TRUE(config);
  config->intrinsics.model = "kannala";
  ASSERT_TRUE(run.channel.send(*config));
  std::vector<shim::Message> seen;
  EXPECT_EQ(run.wait_exit(&seen), 2);
  bool named = false;
  for (const auto& m : seen) {
    if (const auto* l = std::get_if<shim::Log>(&m)) {
      named = named || (l->level == "error" && l->msg.find("model") != std::string::npos);
    }
  }
  EXPECT_TRUE(named);
}

TEST(VioEngineBinary, BadArgumentsExitTwo) {
  InstallRoot install;
  const std::string bin = (install.root / "libexec/vision-nav/vision-nav-vio").string();
  std::vector<std::string> args{bin, "--socket", "/nonexistent/x.sock"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  ASSERT_EQ(::posix_spawn(&pid, bin.c_str(), nullptr, nullptr, argv.data(), environ), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
}

}  // namespace
}  // namespace vn::vio_engine
