// The optical-flow estimators on synthetic scenes: a camera over a textured plane rendered by an
// exact homography (any rotation and translation), with a matching 400 Hz IMU. Checks axes and
// signs (DESIGN §6), aggregation, time shift, range tilt, the state machine and the registry.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/time.hpp"
#include "estimators/optical_flow.hpp"
#include "estimators/registry.hpp"

namespace vn::estimators {
namespace {

constexpr double kPi = 3.14159265358979323846;

cv::Mat make_texture(int width, int height, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat noise(height / 4, width / 4, CV_32F);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  cv::Mat big;
  cv::resize(noise, big, cv::Size(width, height), 0, 0, cv::INTER_CUBIC);
  cv::Mat img;
  big.convertTo(img, CV_8U, 30.0, 128.0);
  for (int i = 0; i < width * height / 900; ++i) {
    const cv::Point c(rng.uniform(0, width), rng.uniform(0, height));
    const int s = rng.uniform(3, 14);
    const cv::Scalar v(rng.uniform(38, 218));
    if (rng.uniform(0, 2) == 0) {
      cv::rectangle(img, cv::Rect(c.x, c.y, s, s + rng.uniform(0, 8)), v, cv::FILLED);
    } else {
      cv::circle(img, c, s / 2 + 1, v, cv::FILLED, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
  return img;
}

// A pinhole camera (no distortion) over the plane z = h of its start frame ("scene" frame:
// the start camera frame, z along the optical axis, looking down). The plane's texture is the
// image seen from the start pose by a wide camera with the same focal length.
class PlaneScene {
 public:
  explicit PlaneScene(double height_m, uint64_t seed = 1)
      : h_(height_m), world_(make_texture(2600, 2200, seed)) {
    k_ = (cv::Mat_<double>(3, 3) << 400, 0, 319.5, 0, 400, 239.5, 0, 0, 1);
    kbig_ = (cv::Mat_<double>(3, 3) << 400, 0, (world_.cols - 1) / 2.0, 0, 400,
             (world_.rows - 1) / 2.0, 0, 0, 1);
  }
  // View from camera pose (R_scene_cam, c_scene).
  [[nodiscard]] cv::Mat render(const Mat3& r, const Vec3& c) const {
    Mat3 a = (c * Vec3::UnitZ().transpose()) + (h_ - c.z()) * Mat3::Identity();
    Mat3 m3 = a * r;
    cv::Mat m(3, 3, CV_64F);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) m.at<double>(i, j) = m3(i, j);
    }
    const cv::Mat map = kbig_ * m * k_.inv();
    cv::Mat out;
    cv::warpPerspective(world_, out, map, cv::Size(640, 480),
                        cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REFLECT);
    return out;
  }

 private:
  double h_;
  cv::Mat world_;
  cv::Mat k_;
  cv::Mat kbig_;
};

CameraCalibration calibration(const Mat3& R_body_cam = R_body_cam_downward()) {
  CameraCalibration c;
  c.width = 640;
  c.height = 480;
  c.fx = c.fy = 400.0;
  c.cx = 319.5;
  c.cy = 239.5;
  c.model = DistortionModel::kNone;
  c.T_body_cam = Iso3::Identity();
  c.T_body_cam.linear() = R_body_cam;
  c.placeholder = false;
  return c;
}

EstimatorParams params_for(const CameraCalibration& cam, Mode mode = Mode::kOpticalFlow) {
  EstimatorParams p;
  p.config.mode = mode;
  p.config.output_rate_hz = 20.0;
  p.config.flow_quality_min = 50;
  p.camera = cam;
  return p;
}

// Constant-rate motion of the body: angular rate and velocity in body FRD; the camera mount
// R_body_cam (FLU). Produces frames, IMU at 400 Hz and range at 50 Hz on one clock.
struct Motion {
  Vec3 omega_frd{Vec3::Zero()};  // [rad/s]
  Vec3 v_frd{Vec3::Zero()};      // [m/s]
};

class Rig {
 public:
  Rig(FlowEstimatorBase& est, const Mat3& R_body_cam, double height_m, double fps = 30.0)
      : est_(est), scene_(height_m), R_body_cam_(R_body_cam), h_(height_m), fps_(fps) {}

  // Runs n frames of constant motion; returns the outputs.
  std::vector<EstimatorOutput> run(const Motion& m, int frames, double timeshift_s = 0.0,
                                   bool feed_range = true) {
    std::vector<EstimatorOutput> outs;
    const Mat3 R_flu_frd = Vec3(1, -1, -1).asDiagonal();
    const Vec3 omega_cam = R_body_cam_.transpose() * (R_flu_frd * m.omega_frd);
    const Vec3 v_cam = R_body_cam_.transpose() * (R_flu_frd * m.v_frd);
    for (int k = 0; k < frames; ++k) {
      const int64_t t_cam = t0_ns_ + s_to_ns(frame_ / fps_);
      // The image at camera stamp t shows IMU time t + shift (Kalibr).
      const double tau = ns_to_s(t_cam - t0_ns_) + timeshift_s;
      const Mat3 r = exp_so3(omega_cam * tau);
      const Vec3 c = v_cam * tau;
      feed_imu_until(t_cam + s_to_ns(timeshift_s) + 5'000'000, m);
      if (feed_range) feed_range_until(t_cam + s_to_ns(timeshift_s), omega_cam);
      Frame f;
      f.t_exposure_ns = t_cam;
      f.seq = static_cast<uint64_t>(frame_);
      f.gray = scene_.render(r, c);
      if (auto out = est_.add_frame(f)) outs.push_back(*out);
      ++frame_;
    }
    return outs;
  }
  // IMU at 400 Hz on the IMU clock; the body is at rest in the scene's frame before t0.
  void feed_imu_until(int64_t t_ns, const Motion& m) {
    const Mat3 R_flu_frd = Vec3(1, -1, -1).asDiagonal();
    const Vec3 omega_cam = R_body_cam_.transpose() * (R_flu_frd * m.omega_frd);
    for (; imu_t_ns_ <= t_ns; imu_t_ns_ += 2'500'000) {
      const double tau = std::max(0.0, ns_to_s(imu_t_ns_ - t0_ns_));
      const Mat3 r = exp_so3(omega_cam * tau);  // R_scene_cam
      ImuSample s;
      s.t_sample_ns = imu_t_ns_;
      s.gyro_rad_s =
          (imu_t_ns_ >= t0_ns_ ? Vec3(R_flu_frd * m.omega_frd) : Vec3::Zero()) + gyro_bias_flu;
      // Specific force at constant velocity: +g up; scene z is down (the start optical axis).
      s.accel_m_s2 = R_body_cam_ * r.transpose() * Vec3(0, 0, -9.81);
      est_.add_imu(s);
    }
  }
  // Range along the beam, body −z: slant distance to the plane (scene z is down).
  void feed_range_until(int64_t t_ns, const Vec3& omega_cam = Vec3::Zero()) {
    const Vec3 beam_cam = R_body_cam_.transpose() * Vec3(0, 0, -1);
    for (; range_t_ns_ <= t_ns; range_t_ns_ += 20'000'000) {
      const double tau = std::max(0.0, ns_to_s(range_t_ns_ - t0_ns_));
      RangeReading r;
      r.t_sample_ns = range_t_ns_;
      r.range_m = h_ / (exp_so3(omega_cam * tau) * beam_cam).z();
      r.valid = true;
      if (range_out_of_reach) {
        r.range_m = 20.0;  // beyond the sensor: it reports the reading as invalid
        r.valid = false;
      }
      est_.add_range(r);
    }
  }
  void skip_range_to(int64_t t_ns) { range_t_ns_ = t_ns; }
  Vec3 gyro_bias_flu{Vec3::Zero()};  // added to every gyro sample [rad/s]
  bool range_out_of_reach{false};    // range readings arrive, flagged invalid
  [[nodiscard]] int64_t now_ns() const { return t0_ns_ + s_to_ns(frame_ / fps_); }

 private:
  FlowEstimatorBase& est_;
  PlaneScene scene_;
  Mat3 R_body_cam_;
  double h_;
  double fps_;
  int64_t t0_ns_{5 * kNsPerSec};
  int frame_{0};
  int64_t imu_t_ns_{4'500'000'000};
  int64_t range_t_ns_{4'500'000'000};
};

std::unique_ptr<OpticalFlowEstimator> make_of(const EstimatorParams& p) {
  auto e = OpticalFlowEstimator::create(p);
  EXPECT_TRUE(e.has_value()) << (e ? "" : e.error().describe());
  return e ? std::move(*e) : nullptr;
}

// Mean of a field over the outputs after the first `skip`.
template <class F>
double mean_of(const std::vector<EstimatorOutput>& outs, F field, size_t skip = 1) {
  double sum = 0.0;
  size_t n = 0;
  for (size_t i = skip; i < outs.size(); ++i) {
    sum += field(*outs[i].flow);
    ++n;
  }
  return n == 0 ? std::nan("") : sum / static_cast<double>(n);
}

TEST(OpticalFlowEstimator, RegisteredUnderItsModes) {
  const auto& reg = builtin_registry();
  EXPECT_TRUE(reg.available("optical_flow"));
  EXPECT_TRUE(reg.available("optical_flow_no_range"));
  auto of = create_for_mode(params_for(calibration(), Mode::kOpticalFlow));
  ASSERT_TRUE(of.has_value()) << of.error().describe();
  EXPECT_EQ((*of)->id(), "optical_flow");
  auto nr = create_for_mode(params_for(calibration(), Mode::kOpticalFlowDegraded));
  ASSERT_TRUE(nr.has_value());
  EXPECT_EQ((*nr)->id(), "optical_flow_no_range");
  EXPECT_EQ((*of)->state(), EstimatorState::kInit);
}

TEST(OpticalFlowEstimator, RejectsABadCalibration) {
  CameraCalibration cam = calibration();
  cam.fx = -1;
  EXPECT_FALSE(OpticalFlowEstimator::create(params_for(cam)).has_value());
  EstimatorParams p = params_for(calibration());
  p.config.output_rate_hz = 0;
  EXPECT_FALSE(OpticalFlowEstimator::create(p).has_value());
}

struct SignCase {
  const char* name;
  Vec3 v_frd;
  int axis;  // which integrated flow axis responds (0 = x, 1 = y)
  int sign;  // its sign
};

class FlowSigns : public ::testing::TestWithParam<SignCase> {};

// PX4's check table (DESIGN §6): forward → +Y, backward → −Y, right → −X, left → +X.
TEST_P(FlowSigns, TranslationGivesThePx4Signs) {
  const SignCase c = GetParam();
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  const auto outs = rig.run(Motion{Vec3::Zero(), c.v_frd}, 24);
  ASSERT_GE(outs.size(), 8u);
  const double fx = mean_of(outs, [](const FlowOutput& f) { return f.flow_rate_x; });
  const double fy = mean_of(outs, [](const FlowOutput& f) { return f.flow_rate_y; });
  const double along = c.axis == 0 ? fx : fy;
  const double across = c.axis == 0 ? fy : fx;
  // 0.8 m/s at 2 m: 0.4 rad/s.
  EXPECT_NEAR(along, c.sign * 0.4, 0.01) << c.name;
  EXPECT_NEAR(across, 0.0, 0.01) << c.name;
  for (const auto& o : outs) {
    EXPECT_NEAR(o.flow->integrated_xgyro, 0.0, 1e-9);
    EXPECT_NEAR(o.flow->integrated_ygyro, 0.0, 1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(Px4Table, FlowSigns,
                         ::testing::Values(SignCase{"forward", Vec3(0.8, 0, 0), 1, +1},
                                           SignCase{"backward", Vec3(-0.8, 0, 0), 1, -1},
                                           SignCase{"right", Vec3(0, 0.8, 0), 0, -1},
                                           SignCase{"left", Vec3(0, -0.8, 0), 0, +1}),
                         [](const auto& param_info) { return std::string(param_info.param.name); });

TEST(OpticalFlowEstimator, PureRotationGivesFlowEqualToGyro) {
  for (const Vec3& omega :
       {Vec3(0.6, 0, 0), Vec3(0, -0.5, 0), Vec3(0.4, 0.3, 0), Vec3(0, 0, 1.5)}) {
    auto est = make_of(params_for(calibration()));
    Rig rig(*est, R_body_cam_downward(), 2.0);
    const auto outs = rig.run(Motion{omega, Vec3::Zero()}, 16);
    ASSERT_GE(outs.size(), 5u);
    for (size_t i = 1; i < outs.size(); ++i) {
      const FlowOutput& f = *outs[i].flow;
      const double dt = static_cast<double>(f.integration_time_us) * 1e-6;
      EXPECT_NEAR(f.integrated_x, f.integrated_xgyro, 2e-3 * dt / 0.066) << omega.transpose();
      EXPECT_NEAR(f.integrated_y, f.integrated_ygyro, 2e-3 * dt / 0.066) << omega.transpose();
      // (integration_time_us is truncated to whole microseconds.)
      EXPECT_NEAR(f.integrated_xgyro, omega.x() * dt, 2e-6);
      EXPECT_NEAR(f.integrated_ygyro, omega.y() * dt, 2e-6);
      EXPECT_NEAR(f.integrated_zgyro, omega.z() * dt, 2e-6);
      // Rotation about the optical axis (body z for a downward camera).
      EXPECT_NEAR(f.flow_rate_z, omega.z(), 0.02) << omega.transpose();
      EXPECT_GT(f.flow_quality, 100);
    }
  }
}

TEST(OpticalFlowEstimator, NinetyDegreeMountYawIsHandled) {
  // The camera is turned 90° about body down: image top toward the right wing.
  const Mat3 R_flu_frd = Vec3(1, -1, -1).asDiagonal();
  const Mat3 yaw90_frd = Eigen::AngleAxisd(kPi / 2, Vec3::UnitZ()).toRotationMatrix();
  const Mat3 R_body_cam = R_flu_frd * yaw90_frd * R_flu_frd * R_body_cam_downward();
  // Path 1: a calibration that holds the mount. Path 2: placeholder + config mount_rpy yaw 90.
  EstimatorParams calibrated = params_for(calibration(R_body_cam));
  EstimatorParams configured = params_for(calibration());
  configured.camera.placeholder = true;
  configured.config.camera.mount_rpy_deg = {0.0, 0.0, 90.0};
  EXPECT_TRUE(flow_R_body_cam(configured).isApprox(R_body_cam, 1e-12));
  for (const EstimatorParams* p : {&calibrated, &configured}) {
    auto est = make_of(*p);
    Rig rig(*est, R_body_cam, 2.0);
    const auto fwd = rig.run(Motion{Vec3::Zero(), Vec3(0.8, 0, 0)}, 16);
    EXPECT_NEAR(mean_of(fwd, [](const FlowOutput& f) { return f.flow_rate_y; }), 0.4, 0.01);
    EXPECT_NEAR(mean_of(fwd, [](const FlowOutput& f) { return f.flow_rate_x; }), 0.0, 0.01);
    auto est2 = make_of(*p);
    Rig rig2(*est2, R_body_cam, 2.0);
    const auto roll = rig2.run(Motion{Vec3(0.5, 0, 0), Vec3::Zero()}, 16);
    for (size_t i = 1; i < roll.size(); ++i) {
      EXPECT_NEAR(roll[i].flow->integrated_x, roll[i].flow->integrated_xgyro, 2e-3);
      EXPECT_NEAR(roll[i].flow->integrated_y, roll[i].flow->integrated_ygyro, 2e-3);
    }
  }
}

TEST(OpticalFlowEstimator, VelocityFromTheOutputMatchesTheTruth) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 1.0);
  // Moving forward-left at 1 m while rolling, pitching and yawing: the compensation must remove
  // the rotation. The scene velocity is constant, so the body-frame velocity turns with the body.
  const Vec3 omega_frd(0.3, -0.2, 0.1);
  const Vec3 v0_frd(1.0, -0.5, 0.0);
  const auto outs = rig.run(Motion{omega_frd, v0_frd}, 40);
  ASSERT_GE(outs.size(), 12u);
  const Mat3 R_frd_cam = Mat3(Vec3(1, -1, -1).asDiagonal()) * R_body_cam_downward();
  const Vec3 omega_cam = R_frd_cam.transpose() * omega_frd;
  const Vec3 v_cam = R_frd_cam.transpose() * v0_frd;
  for (size_t i = 1; i < outs.size(); ++i) {
    const FlowOutput& f = *outs[i].flow;
    const double dt = static_cast<double>(f.integration_time_us) * 1e-6;
    const double vx = f.flow_distance_m * (f.integrated_y - f.integrated_ygyro) / dt;
    const double vy = -f.flow_distance_m * (f.integrated_x - f.integrated_xgyro) / dt;
    const double tau_mid = ns_to_s(outs[i].t_ns - 5 * kNsPerSec) - dt / 2;
    const Vec3 v_true = R_frd_cam * exp_so3(omega_cam * tau_mid).transpose() * v_cam;
    EXPECT_NEAR(vx, v_true.x(), 0.02) << i;
    EXPECT_NEAR(vy, v_true.y(), 0.02) << i;
    EXPECT_NEAR(outs[i].extras.at("velocity_x_m_s"), vx, 1e-4);
  }
}

TEST(OpticalFlowEstimator, AggregatesToTheOutputRateWithoutLosingFlow) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0, 60.0);
  const auto outs = rig.run(Motion{Vec3::Zero(), Vec3(0.6, 0, 0)}, 61);  // 1 s at 60 fps
  // 60 fps into 20 Hz: three frames per output, integration time the sum of their intervals.
  ASSERT_EQ(outs.size(), 20u);
  int64_t total_us = 0;
  double total_flow = 0.0;
  for (const auto& o : outs) {
    EXPECT_NEAR(static_cast<double>(o.flow->integration_time_us), 50'000.0, 1.0);
    EXPECT_EQ(o.extras.at("frames"), 3.0);
    total_us += o.flow->integration_time_us;
    total_flow += o.flow->integrated_y;
  }
  EXPECT_NEAR(static_cast<double>(total_us), 1e6, 20.0);
  // 0.6 m/s at 2 m for 1 s: 0.3 rad of flow in total.
  EXPECT_NEAR(total_flow, 0.3, 0.003);
  // Output stamps are the end of each window, 50 ms apart.
  for (size_t i = 1; i < outs.size(); ++i) {
    EXPECT_NEAR(static_cast<double>(outs[i].t_ns - outs[i - 1].t_ns), 50e6, 1e3);
  }
}

TEST(OpticalFlowEstimator, ThirtyFpsWindowsAreNeverShorterThanTheOutputPeriod) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0, 30.0);
  const auto outs = rig.run(Motion{Vec3::Zero(), Vec3(0.6, 0, 0)}, 31);
  ASSERT_EQ(outs.size(), 15u);
  for (const auto& o : outs) {
    EXPECT_NEAR(static_cast<double>(o.flow->integration_time_us), 66'667.0, 2.0);
  }
}

TEST(OpticalFlowEstimator, OutputRateIsTheClosestWholeFrameRateAboveTheSpacingFloor) {
  // (frame period, target rate, floor) → frames per output.
  EXPECT_EQ(flow_frames_per_output(1.0 / 30, 20.0, 0.05), 2);  // 15 Hz; 30 Hz is farther
  EXPECT_EQ(flow_frames_per_output(1.0 / 30, 20.0, 0.0), 2);   // PX4 too: |15−20| < |30−20|
  EXPECT_EQ(flow_frames_per_output(1.0 / 60, 20.0, 0.05), 3);  // exactly 20 Hz
  EXPECT_EQ(flow_frames_per_output(1.0 / 25, 20.0, 0.0), 1);   // PX4: 25 Hz
  EXPECT_EQ(flow_frames_per_output(1.0 / 25, 20.0, 0.05), 2);  // ArduPilot: 40 ms is dropped
  EXPECT_EQ(flow_frames_per_output(1.0 / 22, 20.0, 0.05), 2);  // 45 ms windows would be too
  EXPECT_EQ(flow_frames_per_output(1.0 / 30, 30.0, 0.0), 1);
  EXPECT_EQ(flow_frames_per_output(1.0 / 30, 30.0, 0.05), 2);
  EXPECT_EQ(flow_frames_per_output(1.0 / 30, 10.0, 0.05), 3);
  EXPECT_EQ(flow_frames_per_output(1.0 / 90, 20.0, 0.05), 5);  // 4 frames = 44 ms < 50
  EXPECT_EQ(flow_frames_per_output(1.0 / 120, 20.0, 0.05), 6);
}

TEST(OpticalFlowEstimator, TwentyFiveFpsGivesTwentyFiveHzToPx4AndTwelveToArdupilot) {
  for (const Firmware fw : {Firmware::kPx4, Firmware::kArduPilot}) {
    auto p = params_for(calibration());
    p.config.firmware = fw;
    auto est = make_of(p);
    Rig rig(*est, R_body_cam_downward(), 2.0, 25.0);
    const auto outs = rig.run(Motion{Vec3::Zero(), Vec3(0.6, 0, 0)}, 26);  // 1 s
    const bool px4 = fw == Firmware::kPx4;
    ASSERT_EQ(outs.size(), px4 ? 25u : 12u) << to_string(fw);
    for (const auto& o : outs) {
      EXPECT_NEAR(static_cast<double>(o.flow->integration_time_us), px4 ? 40'000.0 : 80'000.0, 2.0);
    }
  }
}

TEST(OpticalFlowEstimator, GyroBiasIsRemovedFromTheReportedGyroNotFromTheFlow) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 1.0, 30.0);
  const Vec3 bias_flu(0.004, -0.003, 0.002);
  rig.gyro_bias_flu = bias_flu;
  const auto outs = rig.run(Motion{}, 120);  // 4 s still
  ASSERT_GT(outs.size(), 50u);
  const auto& last = outs.back();
  const double dt = static_cast<double>(last.flow->integration_time_us) * 1e-6;
  // Bias in FRD: (x, −y, −z) of FLU.
  EXPECT_NEAR(last.extras.at("gyro_bias_x_rad_s"), 0.004, 3e-4);
  EXPECT_NEAR(last.extras.at("gyro_bias_y_rad_s"), 0.003, 3e-4);
  EXPECT_NEAR(last.extras.at("gyro_bias_z_rad_s"), -0.002, 3e-4);
  // The reported gyro is the true rotation (0), not the raw 4 mrad/s; the flow stays raw (0).
  EXPECT_NEAR(last.flow->integrated_xgyro / dt, 0.0, 3e-4);
  EXPECT_NEAR(last.flow->integrated_ygyro / dt, 0.0, 3e-4);
  EXPECT_NEAR(last.flow->integrated_zgyro / dt, 0.0, 3e-4);
  EXPECT_NEAR(last.flow->flow_rate_x, 0.0, 2e-3);
  EXPECT_NEAR(last.extras.at("velocity_x_m_s"), 0.0, 1e-3);
  EXPECT_NEAR(last.extras.at("velocity_y_m_s"), 0.0, 1e-3);
  // The first output comes before any learning: raw gyro.
  const double dt0 = static_cast<double>(outs.front().flow->integration_time_us) * 1e-6;
  EXPECT_NEAR(outs.front().flow->integrated_xgyro / dt0, 0.004, 1e-3);
}

TEST(OpticalFlowEstimator, GyroIsIntegratedOverTheShiftedFrameInterval) {
  // The camera lags the IMU by 30 ms (timeshift −0.03 s). With a constant rate the window
  // position does not matter, so use the rate's start: rotation begins at a known IMU time.
  CameraCalibration cam = calibration();
  cam.timeshift_cam_imu_s = -0.03;
  auto est = make_of(params_for(cam));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  const auto outs = rig.run(Motion{Vec3(0.5, 0, 0), Vec3::Zero()}, 16, -0.03);
  ASSERT_GE(outs.size(), 5u);
  for (size_t i = 1; i < outs.size(); ++i) {
    // Output stamps are on the IMU clock: frame stamp + shift.
    const FlowOutput& f = *outs[i].flow;
    EXPECT_NEAR(f.integrated_x, f.integrated_xgyro, 2e-3);
  }
  // Output stamps are on the IMU clock: the window's last frame stamp + shift.
  const double k = ns_to_s(outs.back().t_ns + 30'000'000 - 5 * kNsPerSec) * 30.0;
  EXPECT_NEAR(k, std::round(k), 1e-6);
}

TEST(OpticalFlowEstimator, RangeIsTiltCompensated) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  (void)rig.run(Motion{}, 6);
  // External attitude: rolled 20°. The beam and the camera axis tilt together: the flow scale
  // is the range itself, the vertical height is range · cos 20°.
  est->add_attitude(rig.now_ns(), Quat(Eigen::AngleAxisd(20.0 * kPi / 180.0, Vec3::UnitX())));
  const auto outs = rig.run(Motion{}, 4);
  ASSERT_FALSE(outs.empty());
  EXPECT_NEAR(outs.back().flow->flow_distance_m, 2.0, 1e-9);
  EXPECT_NEAR(outs.back().extras.at("height_m"), 2.0 * std::cos(20.0 * kPi / 180.0), 1e-9);
}

TEST(OpticalFlowEstimator, CameraTiltedAgainstTheBeamGetsTheDistanceAlongItsAxis) {
  // The camera is pitched 10° on its mount and looks straight down, so the body (and the beam)
  // is pitched 10°: the range reads 2/cos 10°, the flow scale is 2 m along the camera axis.
  EstimatorParams p = params_for(calibration());
  p.camera.placeholder = true;
  p.config.camera.mount_rpy_deg = {0.0, 10.0, 0.0};
  auto est = make_of(p);
  const Mat3 R_body_cam = flow_R_body_cam(p);
  Rig rig(*est, R_body_cam, 2.0);
  const auto outs = rig.run(Motion{}, 8);
  ASSERT_FALSE(outs.empty());
  EXPECT_NEAR(outs.back().flow->flow_distance_m, 2.0, 1e-3);
  EXPECT_NEAR(outs.back().extras.at("height_m"), 2.0, 1e-3);
}

TEST(OpticalFlowEstimator, InternalAttitudeFilterTiltsTheRangeFromTheImu) {
  auto est = make_of(params_for(calibration()));
  // A body pitched 15° at rest: the accelerometer sees gravity tilted.
  const double pitch = 15.0 * kPi / 180.0;
  const Vec3 accel =
      Eigen::AngleAxisd(pitch, Vec3::UnitY()).toRotationMatrix().transpose() * Vec3(0, 0, 9.81);
  for (int64_t t = 0; t <= kNsPerSec; t += 2'500'000) {
    ImuSample s;
    s.t_sample_ns = t;
    s.accel_m_s2 = accel;
    est->add_imu(s);
  }
  const Mat3 r = est->attitude().toRotationMatrix();
  EXPECT_NEAR(r(2, 2), std::cos(pitch), 1e-6);
}

TEST(OpticalFlowEstimator, StateMachineInitConvergedDegradedAndBack) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  const Motion m{Vec3::Zero(), Vec3(0.5, 0, 0)};
  auto outs = rig.run(m, 4);
  ASSERT_FALSE(outs.empty());
  EXPECT_NE(outs.front().state, EstimatorState::kConverged);
  outs = rig.run(m, 12);
  EXPECT_EQ(outs.back().state, EstimatorState::kConverged);
  EXPECT_EQ(est->state(), EstimatorState::kConverged);
  // The rangefinder goes silent: after the 0.5 s timeout the output is degraded, range unknown.
  outs = rig.run(m, 24, 0.0, /*feed_range=*/false);
  EXPECT_EQ(outs.back().state, EstimatorState::kDegraded);
  EXPECT_EQ(outs.back().flow->flow_distance_m, -1.0);
  EXPECT_EQ(outs.back().extras.count("velocity_x_m_s"), 0u);
  // It comes back: converged again after a few good windows.
  rig.skip_range_to(rig.now_ns() - 20'000'000);
  outs = rig.run(m, 12);
  EXPECT_EQ(outs.back().state, EstimatorState::kConverged);
  EXPECT_NEAR(outs.back().flow->flow_distance_m, 2.0, 1e-9);
}

TEST(OpticalFlowEstimator, AnOutOfRangeSensorDegradesAfterTheShortHoldNotTheSilenceTimeout) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  const Motion m{Vec3::Zero(), Vec3(0.5, 0, 0)};
  auto outs = rig.run(m, 16);
  ASSERT_EQ(outs.back().state, EstimatorState::kConverged);
  // Readings keep coming, each saying "cannot measure": the last good 2 m is held through a
  // blip (range_invalid_hold_ns, 100 ms), not for the 0.5 s a silent sensor gets.
  rig.range_out_of_reach = true;
  const int64_t t_invalid = rig.now_ns();
  outs = rig.run(m, 15);  // 0.5 s at 30 fps
  std::optional<int64_t> first_degraded_ns;
  for (const auto& o : outs) {
    if (o.state == EstimatorState::kDegraded && !first_degraded_ns) first_degraded_ns = o.t_ns;
    if (o.t_ns - t_invalid <= 50 * kNsPerMs) {
      EXPECT_NE(o.state, EstimatorState::kDegraded) << "one invalid reading dropped the height";
    }
  }
  ASSERT_TRUE(first_degraded_ns.has_value()) << "still using a height the sensor disowned";
  EXPECT_LT(*first_degraded_ns - t_invalid, 300 * kNsPerMs)
      << "degraded only " << (*first_degraded_ns - t_invalid) / 1'000'000 << " ms after";
  EXPECT_EQ(outs.back().flow->flow_distance_m, -1.0);
  rig.range_out_of_reach = false;
  outs = rig.run(m, 12);
  EXPECT_EQ(outs.back().state, EstimatorState::kConverged);
  EXPECT_NEAR(outs.back().flow->flow_distance_m, 2.0, 1e-9);
}

// A valid 2 m range reading and a level frame of `scene` from camera position c, both at t: the
// IMU-timing tests below vary only what IMU the estimator has.
std::optional<EstimatorOutput> level_frame_over_2m(OpticalFlowEstimator& est,
                                                   const PlaneScene& scene, int64_t t,
                                                   const Vec3& c) {
  RangeReading r;
  r.t_sample_ns = t;
  r.range_m = 2.0;
  r.valid = true;
  est.add_range(r);
  Frame f;
  f.t_exposure_ns = t;
  f.gray = scene.render(Mat3::Identity(), c);
  return est.add_frame(f);
}

TEST(OpticalFlowEstimator, StaleGyroDegradesAndReportsNaNNotAStaleValue) {
  auto est = make_of(params_for(calibration()));
  PlaneScene scene(2.0);
  // Frames and range only; the IMU stops after the first half second.
  int64_t t_imu = 4 * kNsPerSec;
  std::vector<EstimatorOutput> outs;
  for (int k = 0; k < 40; ++k) {
    const int64_t t = 5 * kNsPerSec + k * 33'333'333;
    const int64_t imu_end = k < 15 ? t + 5'000'000 : 5 * kNsPerSec + 500'000'000;
    for (; t_imu <= imu_end; t_imu += 2'500'000) {
      ImuSample s;
      s.t_sample_ns = t_imu;
      s.accel_m_s2 = Vec3(0, 0, 9.81);
      est->add_imu(s);
    }
    if (auto o = level_frame_over_2m(*est, scene, t, Vec3(0.01 * k, 0, 0))) outs.push_back(*o);
  }
  ASSERT_GT(outs.size(), 12u);
  EXPECT_TRUE(std::isfinite(outs[3].flow->integrated_xgyro));
  EXPECT_TRUE(std::isnan(outs.back().flow->integrated_xgyro));
  EXPECT_TRUE(std::isnan(outs.back().flow->integrated_zgyro));
  EXPECT_EQ(outs.back().extras.at("gyro_fresh"), 0.0);
  EXPECT_EQ(outs.back().state, EstimatorState::kDegraded);
}

TEST(OpticalFlowEstimator, LateImuDelaysTheOutputButKeepsTheGyro) {
  auto est = make_of(params_for(calibration()));
  PlaneScene scene(2.0);
  int64_t t_imu = 4 * kNsPerSec;
  std::vector<EstimatorOutput> outs;
  for (int k = 0; k < 20; ++k) {
    const int64_t t = 5 * kNsPerSec + k * 33'333'333;
    // The IMU lags the camera by 20 ms (it arrives over a slow link).
    for (; t_imu <= t - 20'000'000; t_imu += 2'500'000) {
      ImuSample s;
      s.t_sample_ns = t_imu;
      s.gyro_rad_s = Vec3(0.2, 0, 0);
      s.accel_m_s2 = Vec3(0, 0, 9.81);
      est->add_imu(s);
    }
    if (auto o = level_frame_over_2m(*est, scene, t, Vec3::Zero())) outs.push_back(*o);
  }
  ASSERT_GT(outs.size(), 5u);
  for (const auto& o : outs) {
    ASSERT_TRUE(std::isfinite(o.flow->integrated_xgyro));
    const double dt = static_cast<double>(o.flow->integration_time_us) * 1e-6;
    EXPECT_NEAR(o.flow->integrated_xgyro, 0.2 * dt, 1e-6);
  }
}

TEST(OpticalFlowEstimator, WithoutAStreamingImuAFrameIsNotHeldForIt) {
  // Before the FC's IMU is mapped (TIMESYNC not converged) there is no IMU at all, and later it
  // may stop: waiting for it would only age each flow sample past its window (the encoder then
  // refuses it as stale). Every output must describe the window ending at the frame just added.
  auto est = make_of(params_for(calibration()));
  PlaneScene scene(2.0);
  int outputs = 0;
  for (int k = 0; k < 30; ++k) {
    const int64_t t = 5 * kNsPerSec + k * 33'333'333;
    if (k >= 15 && k < 17) {
      // IMU for a moment, then it stops for good (> gyro_wait behind every later frame).
      for (int64_t ti = t - 30'000'000; ti <= t + 2'000'000; ti += 2'500'000) {
        ImuSample s;
        s.t_sample_ns = ti;
        s.accel_m_s2 = Vec3(0, 0, 9.81);
        est->add_imu(s);
      }
    }
    if (auto o = level_frame_over_2m(*est, scene, t, Vec3(0.01 * k, 0, 0))) {
      ++outputs;
      EXPECT_EQ(o->t_ns, t) << "frame " << k << ": the output lags the newest frame";
    }
  }
  EXPECT_GE(outputs, 12);
}

TEST(OpticalFlowEstimator, LowTextureGivesQualityZeroAndDegrades) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  (void)rig.run(Motion{Vec3::Zero(), Vec3(0.5, 0, 0)}, 16);
  ASSERT_EQ(est->state(), EstimatorState::kConverged);
  // The floor turns blank (a white sheet): no features, quality 0, no motion reported.
  cv::RNG rng(5);
  std::optional<EstimatorOutput> last;
  for (int k = 0; k < 6; ++k) {
    cv::Mat img(480, 640, CV_8U, cv::Scalar(128));
    Frame f;
    f.t_exposure_ns = rig.now_ns() + k * 33'333'333;
    f.gray = img;
    rig.feed_imu_until(f.t_exposure_ns + 5'000'000, Motion{});
    if (auto o = est->add_frame(f)) last = o;
  }
  ASSERT_TRUE(last.has_value());
  EXPECT_EQ(last->flow->flow_quality, 0);
  EXPECT_EQ(last->flow->integrated_x, 0.0);
  EXPECT_EQ(last->flow->integrated_y, 0.0);
  EXPECT_EQ(last->state, EstimatorState::kDegraded);
}

TEST(OpticalFlowNoRangeEstimator, UsesTheLadderPickAndItsMultiplier) {
  auto made =
      OpticalFlowNoRangeEstimator::create(params_for(calibration(), Mode::kOpticalFlowDegraded));
  ASSERT_TRUE(made.has_value());
  auto& est = **made;
  Rig rig(est, R_body_cam_downward(), 2.0);
  ScalePick baro{2.0, 0.6, ScaleSourceKind::kBaro};
  est.add_scale(baro, 5 * kNsPerSec);
  auto outs = rig.run(Motion{Vec3::Zero(), Vec3(0.5, 0, 0)}, 20, 0.0, false);
  ASSERT_GT(outs.size(), 5u);
  const FlowOutput& f = *outs.back().flow;
  EXPECT_EQ(f.flow_scale_source, ScaleSourceKind::kBaro);
  EXPECT_DOUBLE_EQ(f.flow_distance_m, 2.0);
  EXPECT_GT(f.flow_quality, 60);
  EXPECT_LE(f.flow_quality, static_cast<int>(std::lround(255 * 0.6)));
  EXPECT_EQ(outs.back().state, EstimatorState::kConverged);
  EXPECT_NEAR(outs.back().extras.at("velocity_x_m_s"), 0.5, 0.02);
}

TEST(OpticalFlowNoRangeEstimator, NoPickFallsToTheStaticRungAndIsDegraded) {
  auto made =
      OpticalFlowNoRangeEstimator::create(params_for(calibration(), Mode::kOpticalFlowDegraded));
  ASSERT_TRUE(made.has_value());
  auto& est = **made;
  Rig rig(est, R_body_cam_downward(), 2.0);
  const auto outs = rig.run(Motion{Vec3::Zero(), Vec3(0.5, 0, 0)}, 20, 0.0, false);
  ASSERT_GT(outs.size(), 5u);
  for (const auto& o : outs) {
    EXPECT_EQ(o.flow->flow_scale_source, ScaleSourceKind::kStatic);
    EXPECT_DOUBLE_EQ(o.flow->flow_distance_m, 1.5);
    EXPECT_LE(o.flow->flow_quality, 51);  // 255 × 0.2
    EXPECT_NE(o.state, EstimatorState::kConverged);
  }
}

TEST(OpticalFlowEstimator, ResetStartsFromInit) {
  auto est = make_of(params_for(calibration()));
  Rig rig(*est, R_body_cam_downward(), 2.0);
  (void)rig.run(Motion{Vec3::Zero(), Vec3(0.5, 0, 0)}, 16);
  ASSERT_EQ(est->state(), EstimatorState::kConverged);
  est->reset();
  EXPECT_EQ(est->state(), EstimatorState::kInit);
}

}  // namespace
}  // namespace vn::estimators

namespace vn::estimators {
namespace {

// The dashboard's live view reads these: the points belong to the newest processed frame, a
// frame the estimator refuses (duplicate stamp) does not re-label them, reset() forgets them.
TEST(OpticalFlowEstimator, TrackedFeaturesAreThoseOfTheNewestProcessedFrame) {
  const CameraCalibration cal = calibration();
  auto est = make_of(params_for(cal));
  ASSERT_TRUE(est);
  EXPECT_FALSE(est->tracked_features().has_value());
  PlaneScene scene(2.0);
  Frame f;
  f.camera_id = 1;
  for (int k = 0; k < 3; ++k) {
    f.t_exposure_ns = 5 * kNsPerSec + k * 33'333'333;
    f.gray = scene.render(Mat3::Identity(), Vec3(0.01 * k, 0, 0));
    (void)est->add_frame(f);
  }
  auto v = est->tracked_features();
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->t_exposure_ns, 5 * kNsPerSec + 2 * 33'333'333);
  EXPECT_EQ(v->camera_id, 1);
  ASSERT_GE(v->points_px.size(), 20u);
  for (const auto& p : v->points_px) {
    EXPECT_GE(p.x(), 0.0);
    EXPECT_LT(p.x(), cal.width);
    EXPECT_GE(p.y(), 0.0);
    EXPECT_LT(p.y(), cal.height);
  }
  // A duplicate stamp is refused before tracking: the view keeps the old frame's stamp.
  f.gray = scene.render(Mat3::Identity(), Vec3(0.5, 0, 0));
  (void)est->add_frame(f);
  auto again = est->tracked_features();
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->t_exposure_ns, v->t_exposure_ns);
  EXPECT_EQ(again->points_px.size(), v->points_px.size());
  est->reset();
  EXPECT_FALSE(est->tracked_features().has_value());
}

}  // namespace
}  // namespace vn::estimators
