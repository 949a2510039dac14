// The engine-backed VIO estimator end to end with the fake engine (spawned from a temp vendor/).
#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "shim/vio_estimator.hpp"

namespace vn::shim {
namespace {

namespace fs = std::filesystem;

struct Fixture {
  Fixture() {
    char tmpl[] = "/tmp/vn-vioest-test-XXXXXX";
    root = ::mkdtemp(tmpl);
    fs::create_directories(root / "vendor");
    fs::create_directories(root / "run");
    // The fake engine installed under the built-in engine's registry basename.
    fs::copy_file(VN_FAKE_ENGINE_PATH, root / "vendor/vision-nav-vio");
    options.engine.install_dir = root;
    options.engine.runtime_dir = root / "run";
    options.engine.slot_count = 3;
    options.engine.slot_size = 64 * 48;
    params.camera.width = 64;
    params.camera.height = 48;
    params.camera.placeholder = false;
  }
  ~Fixture() {
    std::error_code ec;
    fs::remove_all(root, ec);
  }
  fs::path root;
  VioEstimatorOptions options;
  estimators::EstimatorParams params;
  FakeClock clock{100 * kNsPerSec};
};

Frame frame_at(uint64_t seq, uint8_t fill, int64_t t_ns) {
  Frame f;
  f.seq = seq;
  f.t_exposure_ns = t_ns;
  f.gray = cv::Mat(48, 64, CV_8UC1, cv::Scalar(fill));
  return f;
}

// Feeds frames 33 ms apart (on the frame clock) until one VIO output appears; bounded.
std::optional<EstimatorOutput> feed_until_vio(VioEngineEstimator& e, uint64_t& seq, int64_t& t_ns,
                                              uint8_t fill) {
  for (int i = 0; i < 2000; ++i) {
    auto out = e.add_frame(frame_at(seq++, fill, t_ns));
    if (out && out->output_mode == OutputMode::kVio) return out;
    t_ns += 1 * kNsPerMs;  // frames closer than the 200 ms pose-age limit
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return std::nullopt;
}

TEST(VioEngineEstimator, PlaceholderCalibrationIsRefused) {
  Fixture fx;
  fx.params.camera.placeholder = true;
  auto e = VioEngineEstimator::create("vio", fx.params, fx.options, fx.clock);
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("placeholder intrinsics"), std::string::npos);
}

TEST(VioEngineEstimator, PosesBecomeVioOutputsAndCrashGoesFailedThenInit) {
  Fixture fx;
  ::setenv("VN_FAKE_ENGINE_MODE", "crash", 1);
  ::setenv("VN_FAKE_ENGINE_N", "20", 1);
  auto made = VioEngineEstimator::create("vio", fx.params, fx.options, fx.clock);
  ASSERT_TRUE(made) << made.error().message;
  auto& e = **made;
  EXPECT_EQ(e.id(), "vio");
  uint64_t seq = 0;
  int64_t t_ns = 50 * kNsPerSec;
  auto first = e.add_frame(frame_at(seq++, 1, t_ns));
  ASSERT_TRUE(first);
  EXPECT_EQ(first->output_mode, OutputMode::kNone);
  EXPECT_EQ(first->state, EstimatorState::kInit);
  auto out = feed_until_vio(e, seq, t_ns, 42);
  ASSERT_TRUE(out);
  EXPECT_TRUE(out->is_consistent());
  EXPECT_EQ(out->state, EstimatorState::kConverged);
  EXPECT_DOUBLE_EQ(out->vio->position_m.x(), 42.0);  // first pixel, carried through the ring
  EXPECT_DOUBLE_EQ(out->vio->orientation.w(), 1.0);
  EXPECT_EQ(out->vio->reset_counter, 0);
  EXPECT_LE(t_ns - out->t_ns, 200 * kNsPerMs);  // stamped with its frame's time, never stale
  // The engine exits after its 20th frame: the estimator reports failed, then init on restart.
  bool saw_failed = false;
  for (int i = 0; i < 2000 && !saw_failed; ++i) {
    auto o = e.add_frame(frame_at(seq++, 5, t_ns += kNsPerMs));
    saw_failed = o && o->state == EstimatorState::kFailed;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_TRUE(saw_failed);
  fx.clock.advance_ns(5 * kNsPerSec);
  auto o = e.add_frame(frame_at(seq++, 5, t_ns += kNsPerMs));
  ASSERT_TRUE(o);
  EXPECT_EQ(o->state, EstimatorState::kInit);
  auto again = feed_until_vio(e, seq, t_ns, 9);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->vio->reset_counter, 1);  // bumped by the restart
  EXPECT_DOUBLE_EQ(again->vio->position_m.x(), 9.0);
}

TEST(VioEngineEstimator, CovarianceUpperTriangleExpandsSymmetric) {
  Pose p;
  for (std::size_t i = 0; i < 21; ++i) p.covariance[i] = static_cast<double>(i + 1);
  p.orientation_quat = {0.0, 0.0, 0.0, 1.0};
  const auto v = to_vio_output(p, 2);
  EXPECT_DOUBLE_EQ(v.pose_covariance(0, 0), 1.0);
  EXPECT_DOUBLE_EQ(v.pose_covariance(0, 5), 6.0);
  EXPECT_DOUBLE_EQ(v.pose_covariance(5, 0), 6.0);
  EXPECT_DOUBLE_EQ(v.pose_covariance(1, 1), 7.0);
  EXPECT_DOUBLE_EQ(v.pose_covariance(5, 5), 21.0);
  EXPECT_DOUBLE_EQ(v.orientation.z(), 1.0);  // w,x,y,z order kept
  EXPECT_EQ(v.reset_counter, 2);
  EXPECT_EQ(to_estimator_state("converging"), EstimatorState::kConverging);
  EXPECT_EQ(to_estimator_state("bogus"), EstimatorState::kFailed);
}

}  // namespace
}  // namespace vn::shim
