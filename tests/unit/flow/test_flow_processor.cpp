#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "flow/flow_processor.hpp"
#include "synthetic.hpp"

namespace vn::flow {
namespace {

using testing::make_texture;
using testing::view;

CameraCalibration pinhole(int w = 640, int h = 480, double f = 400.0) {
  CameraCalibration c;
  c.width = w;
  c.height = h;
  c.fx = f;
  c.fy = f;
  c.cx = (w - 1) / 2.0;
  c.cy = (h - 1) / 2.0;
  c.model = DistortionModel::kNone;
  return c;
}

FlowProcessor make(const CameraCalibration& cam, FlowOptions o = {}) {
  auto p = FlowProcessor::create(cam, o);
  EXPECT_TRUE(p.has_value());
  return std::move(*p);
}

FlowMeasurement run(FlowProcessor& proc, const cv::Mat& img) {
  auto m = proc.process(img);
  EXPECT_TRUE(m.has_value()) << m.error().describe();
  return m.value_or(FlowMeasurement{});
}

class FlowShift : public ::testing::TestWithParam<std::pair<double, double>> {};

TEST_P(FlowShift, RecoversAKnownTranslation) {
  const auto [dx, dy] = GetParam();
  const cv::Mat world = make_texture(900, 700, 1);
  auto proc = make(pinhole());
  const FlowMeasurement first = run(proc, view(world, 640, 480, 0, 0));
  EXPECT_FALSE(first.valid);
  EXPECT_EQ(first.quality, 0);
  const FlowMeasurement m = run(proc, view(world, 640, 480, dx, dy));
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), dx, 0.05);
  EXPECT_NEAR(m.delta_px.y(), dy, 0.05);
  EXPECT_NEAR(m.delta_norm.x(), dx / 400.0, 0.05 / 400.0);
  EXPECT_NEAR(m.rotation_rad, 0.0, 1e-3);
  EXPECT_NEAR(m.scale, 1.0, 1e-3);
  EXPECT_GT(m.quality, 150);
  EXPECT_GT(m.inliers, 150);
}

INSTANTIATE_TEST_SUITE_P(Shifts, FlowShift,
                         ::testing::Values(std::pair{0.0, 0.0}, std::pair{0.37, -0.21},
                                           std::pair{3.0, -2.0}, std::pair{-7.5, 4.25},
                                           std::pair{12.0, 9.0}));

TEST(FlowProcessor, LargeMotionOfTensOfPixelsPerFrame) {
  const cv::Mat world = make_texture(1600, 1000, 3);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  // A fast dash: 12 px on the first pair (no prior yet), then 30, 45, 60, 60 px per frame.
  double x = 0.0;
  for (const double step : {12.0, 30.0, 45.0, 60.0, 60.0}) {
    x += step;
    const FlowMeasurement m = run(proc, view(world, 640, 480, x, -0.5 * x));
    ASSERT_TRUE(m.valid) << step;
    EXPECT_NEAR(m.delta_px.x(), step, 0.1) << step;
    EXPECT_NEAR(m.delta_px.y(), -0.5 * step, 0.1) << step;
    EXPECT_GT(m.quality, 100) << step;
  }
}

TEST(FlowProcessor, RotationAboutTheOpticalAxis) {
  const cv::Mat world = make_texture(1000, 900, 4);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  // 2 rad/s yaw at 30 fps ≈ 0.067 rad per frame; content turns from +u toward +v.
  double angle = 0.0;
  for (int k = 1; k <= 3; ++k) {
    angle += 0.067;
    const FlowMeasurement m = run(proc, view(world, 640, 480, 0, 0, angle));
    ASSERT_TRUE(m.valid) << k;
    EXPECT_NEAR(m.rotation_rad, 0.067, 2e-4) << k;
    EXPECT_NEAR(m.delta_px.x(), 0.0, 0.05) << k;
    EXPECT_NEAR(m.delta_px.y(), 0.0, 0.05) << k;
    EXPECT_NEAR(m.scale, 1.0, 1e-3);
  }
}

TEST(FlowProcessor, ScaleChangeWhenDescendingLeavesTheCentreStill) {
  const cv::Mat world = make_texture(1000, 800, 5);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  const FlowMeasurement m = run(proc, view(world, 640, 480, 0, 0, 0.0, 1.04));
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.scale, 1.04, 1e-3);
  EXPECT_NEAR(m.delta_px.norm(), 0.0, 0.05);
}

TEST(FlowProcessor, BrightnessChangeBetweenFramesDoesNotBiasTheMotion) {
  const cv::Mat world = make_texture(900, 700, 6);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  // Auto-exposure step: ×1.6 and +25 grey levels (with clipping), then a dark frame ×0.45.
  cv::Mat bright;
  view(world, 640, 480, 4, 2).convertTo(bright, CV_8U, 1.6, 25);
  FlowMeasurement m = run(proc, bright);
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), 4.0, 0.1);
  EXPECT_NEAR(m.delta_px.y(), 2.0, 0.1);
  cv::Mat dark;
  view(world, 640, 480, 8, 4).convertTo(dark, CV_8U, 0.45, 0);
  m = run(proc, dark);
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), 4.0, 0.1);
  EXPECT_NEAR(m.delta_px.y(), 2.0, 0.1);
}

TEST(FlowProcessor, MotionBlurKeepsTheEstimateAndLowersNothingToZero) {
  const cv::Mat world = make_texture(900, 700, 7);
  // A 9 px horizontal motion-blur kernel on both frames (the camera moves along u).
  cv::Mat kernel = cv::Mat::zeros(1, 9, CV_32F) + 1.0f / 9.0f;
  auto blurred = [&](double tx) {
    cv::Mat out;
    cv::filter2D(view(world, 640, 480, tx, 0), out, -1, kernel);
    return out;
  };
  auto proc = make(pinhole());
  (void)run(proc, blurred(0));
  for (int k = 1; k <= 3; ++k) {
    const FlowMeasurement m = run(proc, blurred(9.0 * k));
    ASSERT_TRUE(m.valid) << k;
    EXPECT_NEAR(m.delta_px.x(), 9.0, 0.2) << k;
    EXPECT_NEAR(m.delta_px.y(), 0.0, 0.2) << k;
    EXPECT_GT(m.quality, 50) << k;
  }
}

TEST(FlowProcessor, LowTextureGivesQualityZeroAndNoWildValue) {
  CameraCalibration cam = pinhole();
  auto proc = make(cam);
  cv::RNG rng(9);
  for (int k = 0; k < 6; ++k) {
    // A blank floor: flat grey with fresh sensor noise every frame.
    cv::Mat img(480, 640, CV_8U, cv::Scalar(120));
    cv::Mat noise(480, 640, CV_8U);
    rng.fill(noise, cv::RNG::NORMAL, 0, 1.5);
    cv::Mat noisy;
    cv::add(img, noise, noisy, cv::noArray(), CV_8U);
    const FlowMeasurement m = run(proc, noisy);
    EXPECT_FALSE(m.valid) << k;
    EXPECT_EQ(m.quality, 0) << k;
    EXPECT_EQ(m.delta_px, Vec2::Zero()) << k;
  }
}

TEST(FlowProcessor, FaintTextureScoresLowerThanStrongTexture) {
  auto quality_at = [](double contrast) {
    const cv::Mat world = make_texture(900, 700, 10, contrast);
    auto proc = make(pinhole());
    (void)run(proc, view(world, 640, 480, 0, 0));
    return run(proc, view(world, 640, 480, 2, 1));
  };
  const FlowMeasurement strong = quality_at(1.0);
  const FlowMeasurement faint = quality_at(0.06);
  ASSERT_TRUE(strong.valid);
  EXPECT_LT(faint.texture, strong.texture);
  EXPECT_LT(faint.quality, strong.quality * 0.8);
}

TEST(FlowProcessor, QualityKeepsGrowingPastAFewDozenFeatures) {
  const cv::Mat world = make_texture(900, 700, 11);
  auto quality_with = [&](int max_features, int per_cell) {
    FlowOptions o;
    o.max_features = max_features;
    o.features_per_cell = per_cell;
    auto proc = make(pinhole(), o);
    (void)run(proc, view(world, 640, 480, 0, 0));
    return run(proc, view(world, 640, 480, 3, 3));
  };
  const FlowMeasurement few = quality_with(30, 1);
  const FlowMeasurement some = quality_with(80, 2);
  const FlowMeasurement many = quality_with(240, 5);
  ASSERT_TRUE(few.valid);
  ASSERT_TRUE(some.valid);
  ASSERT_TRUE(many.valid);
  EXPECT_LT(few.quality, some.quality);
  EXPECT_LT(some.quality, many.quality);
  EXPECT_LT(few.quality, 120);  // the reference design would already say 150 at 30 features
  EXPECT_LT(many.quality, 255);
}

TEST(FlowProcessor, LosingHalfTheImageLowersSpreadAndQuality) {
  const cv::Mat world = make_texture(900, 700, 12);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  const FlowMeasurement full = run(proc, view(world, 640, 480, 2, 0));
  cv::Mat half = view(world, 640, 480, 4, 0);
  half(cv::Rect(0, 0, 320, 480)).setTo(cv::Scalar(128));
  const FlowMeasurement m = run(proc, half);
  ASSERT_TRUE(full.valid);
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), 2.0, 0.1);
  EXPECT_LT(m.spread, 0.6);
  EXPECT_LT(m.quality, full.quality);
}

TEST(FlowProcessor, RepetitiveTextureIsNeverConfidentlyWrong) {
  // Floor tiles: a checkerboard of 12 px squares (periods 24 px and the diagonal 12, 12) with
  // a few stains, moving 5, 3 px per frame (the nearest alias is 9 px away).
  cv::Mat world(700, 900, CV_8U);
  for (int y = 0; y < world.rows; ++y) {
    for (int x = 0; x < world.cols; ++x) {
      world.at<uchar>(y, x) = static_cast<uchar>(((x / 12 + y / 12) % 2 != 0) ? 200 : 55);
    }
  }
  cv::RNG rng(3);
  for (int i = 0; i < 40; ++i) {
    cv::circle(world, cv::Point(rng.uniform(0, 900), rng.uniform(0, 700)), rng.uniform(2, 6),
               cv::Scalar(rng.uniform(90, 160)), cv::FILLED);
  }
  cv::GaussianBlur(world, world, cv::Size(0, 0), 0.8);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  int valid = 0;
  for (int k = 1; k <= 8; ++k) {
    const FlowMeasurement m = run(proc, view(world, 640, 480, 5.0 * k, 3.0 * k));
    if (!m.valid) continue;
    ++valid;
    EXPECT_NEAR(m.delta_px.x(), 5.0, 0.3) << k;
    EXPECT_NEAR(m.delta_px.y(), 3.0, 0.3) << k;
  }
  EXPECT_GT(valid, 4);
}

TEST(FlowProcessor, OutliersFromAMovingObjectAreRejected) {
  const cv::Mat world = make_texture(900, 700, 13);
  const cv::Mat other = make_texture(300, 300, 14);
  auto proc = make(pinhole());
  cv::Mat a = view(world, 640, 480, 0, 0);
  other(cv::Rect(0, 0, 200, 200)).copyTo(a(cv::Rect(400, 100, 200, 200)));
  (void)run(proc, a);
  // The ground moves +3 px; the "object" in one corner moves −10 px in the other direction.
  cv::Mat b = view(world, 640, 480, 3, 0);
  other(cv::Rect(10, 0, 200, 200)).copyTo(b(cv::Rect(400, 100, 200, 200)));
  const FlowMeasurement m = run(proc, b);
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), 3.0, 0.05);
  EXPECT_NEAR(m.delta_px.y(), 0.0, 0.05);
  EXPECT_LT(m.inliers, m.tracked);
}

TEST(FlowProcessor, FeaturesAreKeptAcrossFramesAndReplenished) {
  const cv::Mat world = make_texture(1400, 700, 15);
  auto proc = make(pinhole());
  const FlowMeasurement first = run(proc, view(world, 640, 480, 0, 0));
  EXPECT_GT(first.new_features, 150);
  FlowMeasurement m;
  for (int k = 1; k <= 10; ++k) m = run(proc, view(world, 640, 480, 20.0 * k, 0));
  ASSERT_TRUE(m.valid);
  // Moving 20 px/frame along u, features leave on one side: the replenishment refills those
  // cells only, so most features are old ones.
  EXPECT_LT(m.new_features, 60);
  EXPECT_GT(m.new_features, 0);
  int old = 0;
  for (int age : proc.feature_ages()) old += age >= 3 ? 1 : 0;
  EXPECT_GT(old, static_cast<int>(proc.features().size()) / 2);
  EXPECT_LE(static_cast<int>(proc.features().size()), proc.options().max_features);
}

// Renders a radtan-distorted image of an ideal pinhole view by mapping every distorted pixel
// back to its ideal location.
cv::Mat distort_image(const cv::Mat& ideal, const CameraCalibration& cam) {
  std::vector<cv::Point2f> px;
  px.reserve(static_cast<size_t>(ideal.total()));
  for (int y = 0; y < ideal.rows; ++y) {
    for (int x = 0; x < ideal.cols; ++x)
      px.emplace_back(static_cast<float>(x), static_cast<float>(y));
  }
  const cv::Mat k = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  const cv::Mat d = (cv::Mat_<double>(1, 4) << cam.distortion[0], cam.distortion[1],
                     cam.distortion[2], cam.distortion[3]);
  std::vector<cv::Point2f> ideal_px;
  cv::undistortPoints(px, ideal_px, k, d, cv::noArray(), k);
  cv::Mat map(ideal.rows, ideal.cols, CV_32FC2, ideal_px.data());
  cv::Mat out;
  cv::remap(ideal, out, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

TEST(FlowProcessor, UndistortsTrackedPointsWithTheCalibration) {
  CameraCalibration cam = pinhole();
  cam.model = DistortionModel::kRadtan;
  cam.distortion = {-0.25, 0.06, 0.0008, -0.0005};  // a wide-angle board lens
  const cv::Mat world = make_texture(1000, 800, 16);
  const cv::Mat a = distort_image(view(world, 640, 480, 0, 0), cam);
  const cv::Mat b = distort_image(view(world, 640, 480, 6, -4), cam);
  auto with = make(cam);
  (void)run(with, a);
  const FlowMeasurement m = run(with, b);
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), 6.0, 0.05);
  EXPECT_NEAR(m.delta_px.y(), -4.0, 0.05);
  EXPECT_LT(m.residual_px, 0.2);
  // Ignoring the distortion biases the motion (barrel distortion shrinks it off-centre).
  auto without = make(pinhole());
  (void)run(without, a);
  const FlowMeasurement bad = run(without, b);
  EXPECT_GT(std::abs(bad.delta_px.x() - 6.0), 0.15);
}

TEST(FlowProcessor, RejectsWrongFramesAndBadOptions) {
  auto proc = make(pinhole());
  const auto wrong_size = proc.process(cv::Mat(240, 320, CV_8U, cv::Scalar(0)));
  ASSERT_FALSE(wrong_size.has_value());
  EXPECT_NE(wrong_size.error().message.find("320x240"), std::string::npos);
  EXPECT_FALSE(proc.process(cv::Mat(480, 640, CV_8UC3, cv::Scalar(0))).has_value());
  EXPECT_FALSE(proc.process(cv::Mat()).has_value());
  FlowOptions o;
  o.min_inliers = 2;
  EXPECT_FALSE(FlowProcessor::create(pinhole(), o).has_value());
  CameraCalibration cam = pinhole();
  cam.fx = 0;
  EXPECT_FALSE(FlowProcessor::create(cam).has_value());
}

TEST(FlowProcessor, ResetStartsOverWithAnInvalidFirstFrame) {
  const cv::Mat world = make_texture(900, 700, 17);
  auto proc = make(pinhole());
  (void)run(proc, view(world, 640, 480, 0, 0));
  EXPECT_TRUE(run(proc, view(world, 640, 480, 1, 0)).valid);
  proc.reset();
  EXPECT_TRUE(proc.features().empty());
  EXPECT_FALSE(run(proc, view(world, 640, 480, 2, 0)).valid);
  EXPECT_TRUE(run(proc, view(world, 640, 480, 3, 0)).valid);
}

TEST(FlowProcessor, WorksAt320x240) {
  const cv::Mat world = make_texture(500, 400, 18);
  auto proc = make(pinhole(320, 240, 200.0));
  (void)run(proc, view(world, 320, 240, 0, 0));
  const FlowMeasurement m = run(proc, view(world, 320, 240, -2.5, 1.5));
  ASSERT_TRUE(m.valid);
  EXPECT_NEAR(m.delta_px.x(), -2.5, 0.05);
  EXPECT_NEAR(m.delta_px.y(), 1.5, 0.05);
  EXPECT_NEAR(m.delta_norm.x(), -2.5 / 200.0, 0.05 / 200.0);
}

}  // namespace
}  // namespace vn::flow
