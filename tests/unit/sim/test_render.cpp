// Rendering: determinism, trackability at all heights, flow signs and true flow vs tracking.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "sim/simulator.hpp"
#include "sim_test_util.hpp"

namespace vn::sim {
namespace {

using test::median;
using test::TempDir;
using test::track_features;
using test::write_pose_file;
using test::yaw_pose;

SimOptions short_run(const std::string& trajectory, double height_m) {
  SimOptions o;
  o.trajectory = trajectory;
  o.height_m = height_m;
  o.duration_s = 0.5;
  return o;
}

bool same_bytes(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::countNonZero(a != b) == 0;
}

TEST(SimRender, SameSeedGivesIdenticalFramesAndImu) {
  SimOptions o = short_run("aggressive", 1.5);
  o.speed_m_s = 3.0;
  auto a = Simulator::create(o);
  auto b = Simulator::create(o);
  ASSERT_TRUE(a) << a.error().describe();
  ASSERT_TRUE(b);
  int frames = 0;
  while (auto fa = a->next_frame()) {
    auto fb = b->next_frame();
    ASSERT_TRUE(fb);
    EXPECT_EQ(fa->frame.t_exposure_ns, fb->frame.t_exposure_ns);
    EXPECT_TRUE(same_bytes(fa->frame.gray, fb->frame.gray)) << "frame " << frames;
    EXPECT_EQ(fa->truth.true_flow_px, fb->truth.true_flow_px);
    ++frames;
  }
  EXPECT_FALSE(b->next_frame());
  EXPECT_EQ(frames, 16);  // 0.5 s at 30 fps, both ends included
  const auto ia = a->imu_until(a->end_ns());
  const auto ib = b->imu_until(b->end_ns());
  ASSERT_EQ(ia.size(), ib.size());
  ASSERT_EQ(ia.size(), 201U);  // 0.5 s at 400 Hz, both ends included
  for (size_t i = 0; i < ia.size(); ++i) {
    EXPECT_EQ(ia[i].t_sample_ns, ib[i].t_sample_ns);
    EXPECT_EQ(ia[i].gyro_rad_s, ib[i].gyro_rad_s);
    EXPECT_EQ(ia[i].accel_m_s2, ib[i].accel_m_s2);
  }
  const auto ra = a->range_until(a->end_ns());
  const auto rb = b->range_until(b->end_ns());
  ASSERT_EQ(ra.size(), rb.size());
  for (size_t i = 0; i < ra.size(); ++i) EXPECT_EQ(ra[i].range_m, rb[i].range_m);
}

TEST(SimRender, DifferentSeedChangesNoiseButNotTheScene) {
  SimOptions o = short_run("figure8", 1.5);
  auto a = Simulator::create(o);
  o.seed = 2;
  auto b = Simulator::create(o);
  ASSERT_TRUE(a && b);
  const auto fa = a->next_frame();
  const auto fb = b->next_frame();
  EXPECT_FALSE(same_bytes(fa->frame.gray, fb->frame.gray));
  // Same trajectory and texture: the images differ only by pixel noise (std 1 → diff std √2).
  cv::Mat diff;
  cv::absdiff(fa->frame.gray, fb->frame.gray, diff);
  EXPECT_LT(cv::mean(diff)[0], 3.0);
  const auto ia = a->imu_until(a->start_ns() + 10'000'000);
  const auto ib = b->imu_until(b->start_ns() + 10'000'000);
  ASSERT_EQ(ia.size(), ib.size());
  EXPECT_NE(ia[0].gyro_rad_s, ib[0].gyro_rad_s);
}

TEST(SimRender, TextureIsTrackableFromPointThreeToTenMetres) {
  for (double h : {0.3, 1.5, 10.0}) {
    auto sim = Simulator::create(short_run("hover", h));
    ASSERT_TRUE(sim);
    const auto f = sim->next_frame();
    ASSERT_TRUE(f);
    std::vector<cv::Point2f> corners;
    cv::goodFeaturesToTrack(f->frame.gray, corners, 1000, 0.01, 8);
    EXPECT_GE(corners.size(), 100U) << "height " << h;
    cv::Scalar mean;
    cv::Scalar stddev;
    cv::meanStdDev(f->frame.gray, mean, stddev);
    EXPECT_GT(stddev[0], 20.0) << "height " << h << ": low contrast";
  }
}

TEST(SimRender, MipMappingKeepsTheImageStableUnderSubpixelMotion) {
  // Aliasing shows up as large intensity changes for a tiny camera move. At 10 m a pixel covers
  // ~2.5 cm of ground (17 fine texels); a 0.25 px shift must change pixels only a little.
  SimOptions o = short_run("hover", 10.0);
  o.render.image_noise_std = 0.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const int64_t t = sim->start_ns();
  const cv::Mat a = sim->render_clean(t);
  const double gsd_m = 10.0 / o.camera.fx;
  // Move along world x by a quarter of the ground sample distance via a later time is not
  // controllable here, so compare two nearby times of the slow hover drift instead.
  const double speed = sim->truth_at(t).v_world_m_s.norm();
  ASSERT_GT(speed, 0.0);
  const auto dt_ns = static_cast<int64_t>(0.25 * gsd_m / speed * 1e9);
  const cv::Mat b = sim->render_clean(t + dt_ns);
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  EXPECT_LT(cv::mean(diff)[0], 4.0);
  EXPECT_GT(cv::mean(diff)[0], 0.05);  // it did move
}

struct FlowCase {
  const char* name;
  std::function<Iso3(double)> pose;
};

// Mean tracked displacement between two rendered frames in the image centre.
Vec2 tracked_flow(Simulator& sim, int frame_a, std::vector<test::Track>* tracks_out = nullptr) {
  std::optional<SimFrame> a;
  for (int i = 0; i <= frame_a; ++i) a = sim.next_frame();
  auto b = sim.next_frame();
  const auto& k = sim.camera();
  const cv::Rect roi(k.width / 4, k.height / 4, k.width / 2, k.height / 2);
  const auto tracks = track_features(a->frame.gray, b->frame.gray, 400, roi);
  EXPECT_GE(tracks.size(), 30U);
  std::vector<double> du;
  std::vector<double> dv;
  for (const auto& t : tracks) {
    du.push_back(t.to.x() - t.from.x());
    dv.push_back(t.to.y() - t.from.y());
  }
  if (tracks_out) *tracks_out = tracks;
  return {median(du), median(dv)};
}

TEST(SimRender, FlowSignConventionsForTranslationAndYaw) {
  TempDir dir("flow_signs");
  const double h = 1.5;
  const double speed = 1.0;
  const double fps = 30.0;
  // Expected |flow| at the image centre: f·v·dt/h.
  const double expected_px = 400.0 * speed / fps / h;
  struct Case {
    const char* name;
    std::function<Iso3(double)> pose;
    double du_sign;
    double dv_sign;
  };
  const std::vector<Case> cases{
      // Forward (body +x, yaw 0 so body x = world x): the ground moves toward the tail = +v.
      {"forward", [&](double t) { return yaw_pose(Vec3(speed * t, 0, h), 0.0); }, 0.0, 1.0},
      // Backward: −v.
      {"backward", [&](double t) { return yaw_pose(Vec3(-speed * t, 0, h), 0.0); }, 0.0, -1.0},
      // Right (body −y in FLU): the ground moves left = −u.
      {"right", [&](double t) { return yaw_pose(Vec3(0, -speed * t, h), 0.0); }, -1.0, 0.0},
      // Forward with the nose pointing along world +y (yaw +90°): still +v in the image.
      {"forward_yawed",
       [&](double t) { return yaw_pose(Vec3(0, speed * t, h), std::numbers::pi / 2); }, 0.0, 1.0},
  };
  for (const Case& c : cases) {
    const auto file =
        write_pose_file(dir.path() / (std::string(c.name) + ".txt"), 3.0, 100.0, c.pose);
    SimOptions o;
    o.trajectory = "file:" + file.string();
    o.file_attitude = true;
    o.height_m = h;
    o.camera_fps = fps;
    o.duration_s = 2.0;
    auto sim = Simulator::create(o);
    ASSERT_TRUE(sim) << sim.error().describe();
    const Vec2 tracked = tracked_flow(*sim, 20);
    // The frame after frame 20 carries the truth flow from 20 to 21.
    auto check = Simulator::create(o);
    std::optional<SimFrame> f;
    for (int i = 0; i <= 21; ++i) f = check->next_frame();
    const Vec2 truth = f->truth.true_flow_px;
    SCOPED_TRACE(c.name);
    for (int axis = 0; axis < 2; ++axis) {
      const double sign = axis == 0 ? c.du_sign : c.dv_sign;
      if (sign == 0.0) {
        EXPECT_LT(std::abs(tracked[axis]), 0.3) << "axis " << axis;
        EXPECT_LT(std::abs(truth[axis]), 0.3) << "axis " << axis;
      } else {
        EXPECT_NEAR(tracked[axis], sign * expected_px, 0.15 * expected_px) << "axis " << axis;
        EXPECT_NEAR(truth[axis], sign * expected_px, 0.15 * expected_px) << "axis " << axis;
      }
    }
    EXPECT_LT((tracked - truth).norm(), 0.3);
  }
}

TEST(SimRender, PositiveYawRateTurnsTheImageClockwise) {
  // Yaw +ω (counter-clockwise seen from above): world points turn clockwise around the body,
  // i.e. toward the tail on the body's right. Body right is image right, so a feature right of
  // the centre moves down (+v) and one left of the centre moves up (−v).
  TempDir dir("yaw_sign");
  const double rate = 1.0;
  const auto file = write_pose_file(dir.path() / "yaw.txt", 3.0, 100.0,
                                    [&](double t) { return yaw_pose(Vec3(0, 0, 1.5), rate * t); });
  SimOptions o;
  o.trajectory = "file:" + file.string();
  o.file_attitude = true;
  o.height_m = 1.5;
  o.camera.radtan = {0, 0, 0, 0};
  o.duration_s = 2.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim) << sim.error().describe();
  EXPECT_NEAR(sim->truth_at(sim->start_ns() + 500'000'000).omega_body_rad_s.z(), rate, 1e-6);
  const int64_t t0 = sim->frame_stamp_ns(20);
  const int64_t t1 = sim->frame_stamp_ns(21);
  const auto& k = sim->camera();
  const double r = 150.0;
  const auto right = sim->true_flow_at(Vec2(k.cx + r, k.cy), t0, t1);
  const auto left = sim->true_flow_at(Vec2(k.cx - r, k.cy), t0, t1);
  ASSERT_TRUE(right && left);
  const double expected = r * rate / o.camera_fps;  // small-angle arc length in px
  EXPECT_NEAR(right->y(), expected, 0.02 * expected);
  EXPECT_NEAR(left->y(), -expected, 0.02 * expected);
  // And the rendered images agree.
  std::vector<test::Track> tracks;
  tracked_flow(*sim, 20, &tracks);
  std::vector<double> dv_right;
  std::vector<double> dv_left;
  for (const auto& t : tracks) {
    const double dv = t.to.y() - t.from.y();
    if (t.from.x() > k.cx + 60) dv_right.push_back(dv);
    if (t.from.x() < k.cx - 60) dv_left.push_back(dv);
  }
  ASSERT_GE(dv_right.size(), 10U);
  ASSERT_GE(dv_left.size(), 10U);
  EXPECT_GT(median(dv_right), 1.0);
  EXPECT_LT(median(dv_left), -1.0);
}

TEST(SimRender, PureRotationFlowMatchesDesignSection6) {
  // DESIGN §6 (FRD body): Δu/fx = ∫ωx dt and Δv/fy = ∫ωy dt for a pure rotation. FLU shares x
  // with FRD and flips y, so FLU roll +ω gives Δu = +fx·ω·dt and FLU pitch +ω (nose down) gives
  // Δv = −fy·ω·dt at the image centre.
  test::TempDir dir("rotation_sign");
  const double rate = 0.8;
  struct Case {
    const char* name;
    Vec3 axis_body;
    Vec2 expected_per_rad;  // image flow per radian of body rotation, in focal lengths
  };
  for (const Case& c : {Case{"roll", Vec3::UnitX(), Vec2(1.0, 0.0)},
                        Case{"pitch", Vec3::UnitY(), Vec2(0.0, -1.0)}}) {
    const auto file =
        write_pose_file(dir.path() / (std::string(c.name) + ".txt"), 1.0, 200.0, [&](double t) {
          Iso3 T = Iso3::Identity();
          // Small oscillation around level so the ground stays in view.
          T.linear() = Eigen::AngleAxisd(rate * (t - 0.5), c.axis_body).toRotationMatrix();
          T.translation() = Vec3(0, 0, 2.0);
          return T;
        });
    SimOptions o;
    o.trajectory = "file:" + file.string();
    o.file_attitude = true;
    o.height_m = 2.0;
    o.camera.radtan = {0, 0, 0, 0};
    o.duration_s = 0.8;
    auto sim = Simulator::create(o);
    ASSERT_TRUE(sim) << sim.error().describe();
    const int64_t t0 = sim->frame_stamp_ns(12);  // near level (t = 0.45 s in the file)
    const int64_t t1 = sim->frame_stamp_ns(13);
    const Vec3 w = sim->truth_at(t0).omega_body_rad_s;
    EXPECT_LT((w - rate * c.axis_body).norm(), 1e-6) << c.name;
    const auto& k = sim->camera();
    const auto flow = sim->true_flow_at(Vec2(k.cx, k.cy), t0, t1);
    ASSERT_TRUE(flow);
    const double angle = rate / o.camera_fps;
    EXPECT_NEAR(flow->x(), c.expected_per_rad.x() * k.fx * angle, 0.05) << c.name;
    EXPECT_NEAR(flow->y(), c.expected_per_rad.y() * k.fy * angle, 0.05) << c.name;
  }
}

TEST(SimRender, TrueFlowMatchesTrackedFeaturesAtSeveralHeights) {
  for (double h : {0.5, 1.5, 8.0}) {
    SimOptions o;
    o.trajectory = "figure8";
    o.height_m = h;
    o.speed_m_s = std::min(2.0, h);
    o.duration_s = 2.0;
    auto sim = Simulator::create(o);
    ASSERT_TRUE(sim);
    std::vector<test::Track> tracks;
    const Vec2 tracked = tracked_flow(*sim, 10, &tracks);
    const int64_t t0 = sim->frame_stamp_ns(10);
    const int64_t t1 = sim->frame_stamp_ns(11);
    std::vector<double> errors;
    for (const auto& tr : tracks) {
      const auto truth = sim->true_flow_at(tr.from, t0, t1);
      if (!truth) continue;
      errors.push_back((tr.to - tr.from - *truth).norm());
    }
    ASSERT_GE(errors.size(), 30U) << "height " << h;
    EXPECT_LT(median(errors), 0.15) << "height " << h;
    EXPECT_LT((tracked - sim->mean_true_flow(t0, t1)).norm(), 0.5) << "height " << h;
    EXPECT_GT(sim->mean_true_flow(t0, t1).norm(), 2.0) << "height " << h << ": too slow to test";
  }
}

TEST(SimRender, MotionBlurAveragesSubFramesAroundTheStamp) {
  SimOptions o = short_run("straight", 1.0);
  o.speed_m_s = 3.0;
  o.render.image_noise_std = 0.0;
  auto sharp = Simulator::create(o);
  o.render.motion_blur_samples = 8;
  o.render.exposure_s = 0.02;
  auto blurred = Simulator::create(o);
  ASSERT_TRUE(sharp && blurred);
  const auto a = sharp->next_frame();
  const auto b = blurred->next_frame();
  // Blur lowers the gradient energy along the motion but keeps the mean.
  auto energy = [](const cv::Mat& img) {
    cv::Mat gy;
    cv::Sobel(img, gy, CV_32F, 0, 1);
    return cv::norm(gy, cv::NORM_L2SQR);
  };
  EXPECT_LT(energy(b->frame.gray), 0.8 * energy(a->frame.gray));
  EXPECT_NEAR(cv::mean(a->frame.gray)[0], cv::mean(b->frame.gray)[0], 1.0);
}

}  // namespace
}  // namespace vn::sim
