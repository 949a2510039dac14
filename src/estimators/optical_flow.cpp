#include "estimators/optical_flow.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/time.hpp"

namespace vn::estimators {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// body FLU ↔ FRD (its own inverse).
Mat3 frd_from_flu() {
  return Vec3(1.0, -1.0, -1.0).asDiagonal();
}

// Camera-derived flow sensor axes in the camera optical frame: integrated_x = Δu/fx is a
// rotation about −cam_y, integrated_y = Δv/fy about +cam_x (DESIGN §6), z along the axis.
Mat3 R_cam_sensor() {
  Mat3 r;
  r << 0, 1, 0,  //
      -1, 0, 0,  //
      0, 0, 1;
  return r;
}

}  // namespace

Mat3 flow_R_body_cam(const EstimatorParams& params) {
  const Mat3 base =
      params.camera.placeholder ? R_body_cam_downward() : params.camera.T_body_cam.rotation();
  const auto& rpy = params.config.camera.mount_rpy_deg;
  const Mat3 r_frd = (Eigen::AngleAxisd(rpy[2] * kDegToRad, Vec3::UnitZ()) *
                      Eigen::AngleAxisd(rpy[1] * kDegToRad, Vec3::UnitY()) *
                      Eigen::AngleAxisd(rpy[0] * kDegToRad, Vec3::UnitX()))
                         .toRotationMatrix();
  // The mount rotation is about FRD axes; conjugate it into FLU.
  const Mat3 r_flu = frd_from_flu() * r_frd * frd_from_flu();
  return r_flu * base;
}

int flow_frames_per_output(double frame_period_s, double output_rate_hz, double min_spacing_s,
                           double jitter_allowance) {
  if (!(frame_period_s > 0.0) || !(output_rate_hz > 0.0)) return 1;
  int n = 1;
  while (n < 1000 && static_cast<double>(n) * frame_period_s <
                         (1.0 - jitter_allowance) * std::max(0.0, min_spacing_s)) {
    ++n;
  }
  // The rate error falls while n·T is below the target period and rises after: walk up.
  const auto err = [&](int k) {
    return std::abs(1.0 / (static_cast<double>(k) * frame_period_s) - output_rate_hz);
  };
  while (n < 1000 && err(n + 1) <= err(n)) ++n;
  return n;
}

OpticalFlowOptions FlowEstimatorBase::from_params(const EstimatorParams& params,
                                                  OpticalFlowOptions base) {
  base.output_rate_hz = params.config.output_rate_hz;
  base.flow_quality_min = params.config.flow_quality_min;
  if (params.config.firmware != Firmware::kArduPilot) base.min_output_spacing_ns = 0;
  return base;
}

FlowEstimatorBase::FlowEstimatorBase(bool use_rangefinder, const CameraCalibration& camera,
                                     const Mat3& R_body_cam, OpticalFlowOptions options,
                                     flow::FlowProcessor processor)
    : use_rangefinder_(use_rangefinder),
      camera_(camera),
      options_(options),
      processor_(std::move(processor)),
      aligner_(options.aligner),
      gyro_bias_(options.gyro_bias),
      sync_meter_(options.sync),
      R_frd_flu_(frd_from_flu()),
      R_body_cam_(R_body_cam) {
  R_frd_sensor_ = R_frd_flu_ * R_body_cam * R_cam_sensor();
}

namespace {

template <class T>
Result<std::unique_ptr<T>> make_flow_estimator(
    const EstimatorParams& params, OpticalFlowOptions options,
    std::unique_ptr<T> (*build)(const CameraCalibration&, const Mat3&, OpticalFlowOptions,
                                flow::FlowProcessor)) {
  if (!(options.output_rate_hz > 0.0)) {
    return fail(ErrorCode::kOutOfRange, "output_rate_hz: must be positive, got {}",
                options.output_rate_hz);
  }
  if (params.camera.model == DistortionModel::kEquidistant && params.camera.placeholder) {
    return fail(ErrorCode::kInvalidArgument, "camera: placeholder calibration cannot be fisheye");
  }
  auto processor = flow::FlowProcessor::create(params.camera, options.flow);
  if (!processor) return tl::unexpected(processor.error());
  return build(params.camera, flow_R_body_cam(params), options, std::move(*processor));
}

}  // namespace

Result<std::unique_ptr<OpticalFlowEstimator>> OpticalFlowEstimator::create(
    const EstimatorParams& params, OpticalFlowOptions options) {
  return make_flow_estimator<OpticalFlowEstimator>(
      params, from_params(params, options),
      [](const CameraCalibration& cam, const Mat3& r, OpticalFlowOptions o, flow::FlowProcessor p) {
        return std::unique_ptr<OpticalFlowEstimator>(
            new OpticalFlowEstimator(true, cam, r, o, std::move(p)));
      });
}

Result<std::unique_ptr<OpticalFlowNoRangeEstimator>> OpticalFlowNoRangeEstimator::create(
    const EstimatorParams& params, OpticalFlowOptions options) {
  return make_flow_estimator<OpticalFlowNoRangeEstimator>(
      params, from_params(params, options),
      [](const CameraCalibration& cam, const Mat3& r, OpticalFlowOptions o, flow::FlowProcessor p) {
        return std::unique_ptr<OpticalFlowNoRangeEstimator>(
            new OpticalFlowNoRangeEstimator(false, cam, r, o, std::move(p)));
      });
}

void FlowEstimatorBase::add_imu(const ImuSample& sample) {
  if (!aligner_.push(sample)) return;  // out of order: dropped, never reordered
  gyro_bias_.add_imu(sample);
  update_attitude(sample);
}

void FlowEstimatorBase::update_attitude(const ImuSample& s) {
  const bool external_fresh = external_attitude_ns_ && s.t_sample_ns - *external_attitude_ns_ <=
                                                           options_.attitude_timeout_ns;
  const double a_norm = s.accel_m_s2.norm();
  if (!attitude_init_) {
    if (a_norm > 1e-3) {
      // Level the filter on the first sample: body "up" along the measured specific force.
      q_world_body_ = Quat::FromTwoVectors(s.accel_m_s2 / a_norm, Vec3::UnitZ());
      attitude_init_ = true;
      last_imu_ns_ = s.t_sample_ns;
    }
    return;
  }
  const double dt = ns_to_s(s.t_sample_ns - last_imu_ns_);
  last_imu_ns_ = s.t_sample_ns;
  if (external_fresh || dt <= 0.0 || dt > 0.1) return;
  Vec3 omega = s.gyro_rad_s - gyro_bias_.bias();
  // Mahony-style correction toward gravity, only when the accelerometer reads about 1 g.
  if (a_norm > 0.8 * 9.81 && a_norm < 1.2 * 9.81) {
    const Vec3 up_est = q_world_body_.conjugate() * Vec3::UnitZ();
    omega += options_.attitude_gain * (s.accel_m_s2 / a_norm).cross(up_est);
  }
  q_world_body_ = (q_world_body_ * Quat(exp_so3(omega * dt))).normalized();
}

void FlowEstimatorBase::add_attitude(int64_t t_ns, const Quat& q_world_body) {
  q_world_body_ = q_world_body.normalized();
  external_attitude_ns_ = t_ns;
  attitude_init_ = true;
}

void FlowEstimatorBase::add_range(const RangeReading& reading) {
  if (last_range_ && reading.t_sample_ns < last_range_->t_sample_ns) return;
  if (!reading.valid || !std::isfinite(reading.range_m) || reading.range_m <= 0.0) {
    // The sensor says it cannot measure (out of range, noisy): the last good height is held
    // through a blip, not for the whole silence timeout.
    if (!range_invalid_since_ns_) range_invalid_since_ns_ = reading.t_sample_ns;
    return;
  }
  last_range_ = reading;
  range_invalid_since_ns_.reset();
}

void FlowEstimatorBase::add_scale(const ScalePick& pick, int64_t t_ns) {
  if (!std::isfinite(pick.distance_m) || pick.distance_m <= 0.0) return;
  last_scale_ = {pick, t_ns};
}

FlowEstimatorBase::Height FlowEstimatorBase::height_at(int64_t t_imu_ns) const {
  Height h;
  if (use_rangefinder_) {
    h.source = ScaleSourceKind::kRangefinder;
    if (!last_range_ || t_imu_ns - last_range_->t_sample_ns > options_.range_timeout_ns) return h;
    if (range_invalid_since_ns_ &&
        t_imu_ns - *range_invalid_since_ns_ >= options_.range_invalid_hold_ns) {
      return h;
    }
    // The beam is along body −z; the flow scale is the distance along the camera's optical axis
    // to the ground: vertical height H = range·cos(beam tilt), then H / cos(axis tilt). For the
    // default mount the two tilts are equal and this is the range itself — which is also what
    // PX4 expects in OPTICAL_FLOW_RAD.distance (it tilt-corrects it as a body-z range).
    const Mat3 r = q_world_body_.toRotationMatrix();
    const double cos_beam = r(2, 2);
    const double cos_axis = -(r * R_body_cam_.col(2)).z();
    const double cos_max = std::cos(options_.max_tilt_rad);
    if (cos_beam < cos_max || cos_axis < cos_max) return h;
    h.height_m = last_range_->range_m * cos_beam;
    h.distance_m = h.height_m / cos_axis;
    h.fresh = true;
    return h;
  }
  // The ladder picks upstream (scale/); a missing or old pick falls to the static rung here.
  if (last_scale_ && t_imu_ns - last_scale_->second <= options_.scale_timeout_ns) {
    const ScalePick& p = last_scale_->first;
    h.distance_m = std::clamp(p.distance_m, 0.3, 50.0);
    h.height_m = h.distance_m;
    h.quality_multiplier = std::clamp(p.quality_multiplier, 0.0, 1.0);
    h.source = p.source;
  } else {
    h.distance_m = options_.static_height_m;
    h.height_m = h.distance_m;
    h.quality_multiplier = options_.static_quality_multiplier;
    h.source = ScaleSourceKind::kStatic;
  }
  h.fresh = true;
  h.degraded_source = h.source == ScaleSourceKind::kStatic;
  return h;
}

std::optional<EstimatorOutput> FlowEstimatorBase::add_frame(const Frame& frame) {
  const int64_t t = frame.t_exposure_ns;
  if (prev_frame_ns_ && t <= *prev_frame_ns_) return std::nullopt;  // duplicate or reordered
  auto m = processor_.process(frame.gray);
  if (!m) {
    // A malformed frame breaks the chain: the next good frame starts over.
    processor_.reset();
    prev_frame_ns_.reset();
    return std::nullopt;
  }
  features_camera_id_ = frame.camera_id;
  if (!prev_frame_ns_ || t - *prev_frame_ns_ > options_.max_frame_gap_ns) {
    if (prev_frame_ns_) {
      // Too long since the last frame to measure motion: restart the chain from this frame.
      processor_.reset();
      (void)processor_.process(frame.gray);
      window_.reset();
      pending_.clear();
    }
    prev_frame_ns_ = t;
    return std::nullopt;
  }
  const auto interval = static_cast<double>(t - *prev_frame_ns_);
  // Smoothed so one late frame does not change the window length.
  frame_period_ns_ = frame_period_ns_ > 0.0 ? 0.9 * frame_period_ns_ + 0.1 * interval : interval;
  pending_.push_back({*prev_frame_ns_, t, *m});
  prev_frame_ns_ = t;
  drain_pending(t);

  if (!window_) return std::nullopt;
  const double spacing_ns = static_cast<double>(options_.min_output_spacing_ns);
  const int n = flow_frames_per_output(frame_period_ns_ * 1e-9, options_.output_rate_hz,
                                       spacing_ns * 1e-9, options_.frame_jitter_allowance);
  // Due after n frames' worth of time (a dropped frame's long interval counts for two), never
  // under the spacing floor.
  const auto dt = static_cast<double>(window_->dt_ns);
  if (dt < (static_cast<double>(n) - 0.5) * frame_period_ns_ ||
      dt < (1.0 - options_.frame_jitter_allowance) * spacing_ns) {
    return std::nullopt;
  }
  return emit();
}

void FlowEstimatorBase::drain_pending(int64_t now_cam_ns) {
  while (!pending_.empty()) {
    const PendingFrame& f = pending_.front();
    auto gyro = aligner_.integrate_gyro(f.t0_cam_ns, f.t1_cam_ns, camera_.timeshift_cam_imu_s);
    // Waiting only helps an IMU that is streaming: one with no samples, or whose newest is
    // already further behind the frame than the wait allows, cannot cover it in time, and
    // holding the frame would only age the flow past its window.
    const int64_t t1_imu_ns = f.t1_cam_ns + s_to_ns(camera_.timeshift_cam_imu_s);
    const bool streaming =
        aligner_.size() > 0 && aligner_.newest_ns() >= t1_imu_ns - options_.gyro_wait_ns;
    if (!gyro && gyro.error().code == ErrorCode::kUnavailable && streaming &&
        now_cam_ns - f.t1_cam_ns < options_.gyro_wait_ns) {
      break;  // IMU still on its way; keep order, try again next frame
    }
    accumulate(f, gyro ? std::optional<imu::GyroWindow>(*gyro) : std::nullopt);
    pending_.pop_front();
  }
  // Samples older than the oldest window still needed (and the sync meter's history) are of
  // no further use.
  const int64_t oldest = std::min(pending_.empty() ? now_cam_ns : pending_.front().t0_cam_ns,
                                  now_cam_ns - options_.imu_history_ns);
  const int64_t keep_from = oldest + s_to_ns(camera_.timeshift_cam_imu_s) - kNsPerSec;
  aligner_.prune_before(keep_from);
}

void FlowEstimatorBase::accumulate(const PendingFrame& f,
                                   const std::optional<imu::GyroWindow>& gyro) {
  if (!window_) {
    window_ = Window{};
    window_->t0_cam_ns = f.t0_cam_ns;
    window_->inliers_min = std::numeric_limits<int>::max();
    window_->tracked_min = std::numeric_limits<int>::max();
  }
  Window& w = *window_;
  w.t1_cam_ns = f.t1_cam_ns;
  w.dt_ns += f.t1_cam_ns - f.t0_cam_ns;
  ++w.frames;
  // Camera rotation about its optical axis is the negative of the image-content rotation.
  const Vec3 flow_sensor(f.m.delta_norm.x(), f.m.delta_norm.y(),
                         f.m.valid ? -f.m.rotation_rad : 0.0);
  w.flow_frd += R_frd_sensor_ * flow_sensor;
  w.flow_px += f.m.delta_px;
  w.quality = std::min(w.quality, f.m.valid ? f.m.quality : 0);
  w.inliers_min = std::min(w.inliers_min, f.m.inliers);
  w.tracked_min = std::min(w.tracked_min, f.m.tracked);
  if (gyro) {
    // Where the bias goes (DESIGN §3, §6): the image motion is what the camera saw and stays raw
    // — ArduPilot reads only flow_rate_x/y and subtracts its own gyro, whose bias its EKF
    // estimates; correcting the flow would subtract the bias twice. The bias belongs to the gyro
    // we report: integrated_{x,y,z}gyro are the rotation over the window, which PX4 subtracts
    // from the flow (and our velocity extras use), so they carry ∫(ω − b) dt. PX4's own
    // flow-gyro bias filter then sees ~0 residual.
    const double dt_s = ns_to_s(f.t1_cam_ns - f.t0_cam_ns);
    w.gyro_frd += R_frd_flu_ * (gyro->delta_angle_rad - gyro_bias_.bias() * dt_s);
    if (f.m.valid) {
      // Camera rotation about +optical axis is minus the image-content rotation.
      gyro_bias_.add_axis_rotation(dt_s, gyro->delta_angle_rad, -f.m.rotation_rad,
                                   R_body_cam_.col(2));
      const int64_t shift_ns = s_to_ns(camera_.timeshift_cam_imu_s);
      const Height h = height_at(f.t1_cam_ns + shift_ns);
      if (use_rangefinder_ && h.fresh) {
        // This frame's velocity with the raw gyro (DESIGN §6 formula, FRD → FLU).
        const Vec3 flow_frd = R_frd_sensor_ * Vec3(f.m.delta_norm.x(), f.m.delta_norm.y(), 0.0);
        const Vec3 gyro_frd = R_frd_flu_ * gyro->delta_angle_rad;
        const Vec2 v_flu(h.distance_m * (flow_frd.y() - gyro_frd.y()) / dt_s,
                         h.distance_m * (flow_frd.x() - gyro_frd.x()) / dt_s);
        const double mid_imu_s = 0.5 * ns_to_s(f.t0_cam_ns + f.t1_cam_ns) + ns_to_s(shift_ns);
        gyro_bias_.add_flow_velocity(v_flu, h.distance_m,
                                     ns_to_s(aligner_.newest_ns()) - mid_imu_s);
      }
      // Only the rotation about the optical axis is free of translation: the sync meter
      // compares that with the gyro along the same axis.
      // Rotation about the other axes over a tilted view leaks into the homography's rotation
      // at the principal point (aggressive flight read 10–35 ms off): only near-pure turns.
      const Vec3 axis = R_body_cam_.col(2);
      const Vec3 rate = gyro->delta_angle_rad / dt_s;
      if ((rate - rate.dot(axis) * axis).norm() < options_.sync_max_cross_rate_rad_s) {
        sync_meter_.add_axis_rotation(f.t0_cam_ns, f.t1_cam_ns, axis, -f.m.rotation_rad);
      }
    }
  } else {
    w.gyro_ok = false;
  }
}

EstimatorOutput FlowEstimatorBase::emit() {
  const Window w = *window_;
  window_.reset();
  const int64_t t_imu_ns = w.t1_cam_ns + s_to_ns(camera_.timeshift_cam_imu_s);
  const Height h = height_at(t_imu_ns);
  const double dt = ns_to_s(w.dt_ns);
  const double nan = std::numeric_limits<double>::quiet_NaN();

  FlowOutput f;
  f.integrated_x = w.flow_frd.x();
  f.integrated_y = w.flow_frd.y();
  f.flow_rate_x = w.flow_frd.x() / dt;
  f.flow_rate_y = w.flow_frd.y() / dt;
  f.flow_rate_z = w.flow_frd.z() / dt;
  f.integrated_xgyro = w.gyro_ok ? w.gyro_frd.x() : nan;
  f.integrated_ygyro = w.gyro_ok ? w.gyro_frd.y() : nan;
  f.integrated_zgyro = w.gyro_ok ? w.gyro_frd.z() : nan;
  f.integration_time_us = ns_to_us(w.dt_ns);
  const double q = static_cast<double>(w.quality) * (use_rangefinder_ ? 1.0 : h.quality_multiplier);
  f.flow_quality = std::clamp(static_cast<int>(std::lround(q)), 0, 255);
  f.flow_distance_m = h.fresh ? h.distance_m : -1.0;
  f.flow_scale_source = h.source;
  f.flow_dx_px = w.flow_px.x();
  f.flow_dy_px = w.flow_px.y();

  const bool good = f.flow_quality >= options_.flow_quality_min && f.flow_quality > 0 && h.fresh &&
                    !h.degraded_source && w.gyro_ok;
  good_streak_ = good ? good_streak_ + 1 : 0;
  switch (state_) {
    case EstimatorState::kInit:
    case EstimatorState::kConverging:
      if (good_streak_ >= options_.good_windows_to_converge) {
        state_ = EstimatorState::kConverged;
      } else {
        state_ = good_streak_ > 0 ? EstimatorState::kConverging : EstimatorState::kInit;
      }
      break;
    case EstimatorState::kConverged:
      if (!good) state_ = EstimatorState::kDegraded;
      break;
    case EstimatorState::kDegraded:
      if (good_streak_ >= options_.good_windows_to_recover) state_ = EstimatorState::kConverged;
      break;
    default:
      break;
  }

  EstimatorOutput out;
  out.t_ns = t_imu_ns;
  out.output_mode = OutputMode::kOpticalFlow;
  out.state = state_;
  out.feature_count = w.inliers_min == std::numeric_limits<int>::max() ? 0 : w.inliers_min;
  out.extras["frames"] = w.frames;
  out.extras["tracked"] = w.tracked_min == std::numeric_limits<int>::max() ? 0 : w.tracked_min;
  out.extras["range_fresh"] = h.fresh ? 1.0 : 0.0;
  if (h.fresh) out.extras["height_m"] = h.height_m;
  out.extras["gyro_fresh"] = w.gyro_ok ? 1.0 : 0.0;
  const Vec3 bias_frd = R_frd_flu_ * gyro_bias_.bias();
  out.extras["gyro_bias_x_rad_s"] = bias_frd.x();
  out.extras["gyro_bias_y_rad_s"] = bias_frd.y();
  out.extras["gyro_bias_z_rad_s"] = bias_frd.z();
  if (h.fresh && w.gyro_ok && f.flow_quality > 0) {
    // FRD body velocity from the compensated flow (DESIGN §6).
    out.extras["velocity_x_m_s"] = h.distance_m * (f.integrated_y - f.integrated_ygyro) / dt;
    out.extras["velocity_y_m_s"] = -h.distance_m * (f.integrated_x - f.integrated_xgyro) / dt;
  }
  if (!last_sync_measure_ns_ ||
      w.t1_cam_ns - *last_sync_measure_ns_ >= options_.sync_measure_period_ns) {
    last_sync_measure_ns_ = w.t1_cam_ns;
    // nullopt while the rotation about the optical axis does not vary enough to show timing:
    // the last real measurement (if any) stays; never a made-up 0.
    if (auto sq = sync_meter_.measure(aligner_, camera_.timeshift_cam_imu_s)) sync_ = *sq;
  }
  if (sync_) {
    out.sync_offset_ms = sync_->abs_offset_ms;
    out.extras["sync_offset_signed_ms"] = sync_->offset_ms;
    out.extras["sync_observations"] = static_cast<double>(sync_->observations);
  }
  out.flow = f;
  return out;
}

std::optional<FeatureView> FlowEstimatorBase::tracked_features() const {
  // prev_frame_ns_ is the frame the processor last processed: its features belong to it.
  if (!prev_frame_ns_) return std::nullopt;
  FeatureView v;
  v.t_exposure_ns = *prev_frame_ns_;
  v.camera_id = features_camera_id_;
  v.points_px.reserve(processor_.features().size());
  for (const auto& p : processor_.features())
    v.points_px.emplace_back(static_cast<double>(p.x), static_cast<double>(p.y));
  return v;
}

void FlowEstimatorBase::reset() {
  processor_.reset();
  aligner_.clear();
  gyro_bias_.reset();
  sync_meter_.clear();
  last_sync_measure_ns_.reset();
  sync_.reset();
  state_ = EstimatorState::kInit;
  good_streak_ = 0;
  prev_frame_ns_.reset();
  frame_period_ns_ = 0.0;
  pending_.clear();
  window_.reset();
  last_range_.reset();
  range_invalid_since_ns_.reset();
  last_scale_.reset();
  q_world_body_ = Quat::Identity();
  attitude_init_ = false;
  external_attitude_ns_.reset();
}

}  // namespace vn::estimators
