#include "shim/vio_estimator.hpp"

#include <limits>
#include <numbers>

namespace vn::shim {

EstimatorState to_estimator_state(const std::string& state) {
  if (state == "off") return EstimatorState::kOff;
  if (state == "init") return EstimatorState::kInit;
  if (state == "converging") return EstimatorState::kConverging;
  if (state == "converged") return EstimatorState::kConverged;
  if (state == "degraded") return EstimatorState::kDegraded;
  return EstimatorState::kFailed;
}

namespace {

// Rotation from the engine's world axes to the VioOutput world (z up both).
Quat world_rotation(EngineWorld w) {
  if (w == EngineWorld::kEnu) {
    // ENU → NWU: x_nwu = y_enu (north), y_nwu = −x_enu (west); FLU→FRD at the MAVLink edge then
    // gives NED.
    return Quat(Eigen::AngleAxisd(-0.5 * std::numbers::pi, Vec3::UnitZ()));
  }
  return Quat::Identity();
}

}  // namespace

VioOutput to_vio_output(const Pose& pose, uint32_t reset_counter, const VioFrameOptions& frames,
                        const Iso3& T_body_cam, const Vec3& omega_body_rad_s) {
  const Quat q_eng_pose(pose.orientation_quat[0], pose.orientation_quat[1],
                        pose.orientation_quat[2], pose.orientation_quat[3]);
  const Vec3 p_eng_pose(pose.position[0], pose.position[1], pose.position[2]);
  const Vec3 v_eng_pose(pose.velocity[0], pose.velocity[1], pose.velocity[2]);
  Mat6 cov_eng;
  std::size_t k = 0;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) {
      cov_eng(r, c) = pose.covariance[k];
      cov_eng(c, r) = pose.covariance[k];
      ++k;
    }
  }
  Quat q_eng_body = q_eng_pose;
  Vec3 p_eng_body = p_eng_pose;
  Vec3 v_eng_body = v_eng_pose;
  Mat6 j_lever = Mat6::Identity();
  if (frames.body == EngineBody::kCamera) {
    // p_cam = p_body + R_eng_body·t_body_cam, so p_body = p_cam − R_eng_body·t_body_cam and
    // v_body = v_cam − ω_eng × (R_eng_body·t_body_cam).
    const Quat q_body_cam(T_body_cam.linear());
    q_eng_body = (q_eng_pose * q_body_cam.conjugate()).normalized();
    const Vec3 r_eng = q_eng_body * Vec3(T_body_cam.translation());
    p_eng_body = p_eng_pose - r_eng;
    v_eng_body = v_eng_pose - (q_eng_body * omega_body_rad_s).cross(r_eng);
    // δp_body = δp_cam + [r]× δθ (rotation errors about world axes).
    j_lever.topRightCorner<3, 3>() = skew(r_eng);
  }
  const Quat q_out_eng = world_rotation(frames.world);
  const Mat3 r_out_eng = q_out_eng.toRotationMatrix();
  VioOutput v;
  v.position_m = r_out_eng * p_eng_body;
  v.orientation = frames.world == EngineWorld::kGravityUp && frames.body == EngineBody::kImu
                      ? q_eng_pose  // kept bit for bit
                      : (q_out_eng * q_eng_body).normalized();
  v.velocity_m_s = r_out_eng * v_eng_body;
  Mat6 j_world = Mat6::Zero();
  j_world.topLeftCorner<3, 3>() = r_out_eng;
  j_world.bottomRightCorner<3, 3>() = r_out_eng;
  const Mat6 j = j_world * j_lever;
  v.pose_covariance = j * cov_eng * j.transpose();
  if (pose.velocity_covariance) {
    const auto& u = *pose.velocity_covariance;
    Mat3 cv;
    cv << u[0], u[1], u[2], u[1], u[3], u[4], u[2], u[4], u[5];
    v.velocity_covariance = r_out_eng * cv * r_out_eng.transpose();
  } else {
    v.velocity_covariance = Mat3::Constant(std::numeric_limits<double>::quiet_NaN());
  }
  v.feature_count = static_cast<int>(pose.feature_count);
  v.reset_counter = static_cast<int>(reset_counter);
  return v;
}

Result<std::unique_ptr<VioEngineEstimator>> VioEngineEstimator::create(
    const std::string& id, const estimators::EstimatorParams& params,
    const VioEstimatorOptions& options, const Clock& clock) {
  auto entry = find_engine(id);
  if (!entry) return tl::unexpected(entry.error());
  auto config = make_config(params.camera, options.imu_rate_hz, options.camera_rate_hz);
  if (!config) return tl::unexpected(config.error());
  std::unique_ptr<VioEngineEstimator> e(new VioEngineEstimator(id, options));
  e->config_ = *config;
  e->T_body_cam_ = params.camera.T_body_cam;
  e->supervisor_ = std::make_unique<EngineSupervisor>(*entry, options.engine, clock);
  auto s = e->supervisor_->start(e->config_);
  if (!s) return tl::unexpected(s.error());
  return e;
}

void VioEngineEstimator::add_imu(const ImuSample& sample) {
  last_gyro_rad_s_ = sample.gyro_rad_s;
  supervisor_->push_imu(sample);
}

std::vector<estimators::EstimatorEvent> VioEngineEstimator::drain_events() {
  std::vector<estimators::EstimatorEvent> out;
  out.swap(events_);
  return out;
}

std::optional<EstimatorOutput> VioEngineEstimator::add_frame(const Frame& frame) {
  supervisor_->tick();
  if (supervisor_->state() == EngineState::kRunning) (void)supervisor_->push_frame(frame);
  for (auto& ev : supervisor_->drain_events()) {
    events_.push_back({ev.level, fmt::format("engine {}: {}", id_, ev.text)});
  }
  while (events_.size() > 64) events_.erase(events_.begin());  // nobody draining: keep the newest
  for (auto& p : supervisor_->drain_poses()) {
    last_pose_ = std::move(p);
    last_pose_emitted_ = false;
  }
  // Supervisor restarts (crashes, hangs, reset()) plus the engine's own resets.
  const uint32_t resets = supervisor_->reset_counter();
  EstimatorOutput out;
  out.t_ns = frame.t_exposure_ns;
  out.extras["vio_engine_restarts"] = static_cast<double>(resets);
  out.extras["vio_engine_running"] = supervisor_->state() == EngineState::kRunning ? 1.0 : 0.0;
  switch (supervisor_->state()) {
    case EngineState::kWaitingRestart:
    case EngineState::kStopped:
      state_ = EstimatorState::kFailed;
      last_pose_.reset();  // a pose from before the failure must never be emitted after it
      out.state = state_;
      return out;
    case EngineState::kHandshaking:
      state_ = EstimatorState::kInit;
      last_pose_.reset();
      out.state = state_;
      return out;
    case EngineState::kRunning:
      break;
  }
  if (!last_pose_) {
    state_ = EstimatorState::kInit;
    out.state = state_;
    return out;
  }
  const int64_t pose_t_ns = last_pose_->ts_us * kNsPerUs;
  if (frame.t_exposure_ns - pose_t_ns > options_.max_pose_age_ns) {
    state_ = EstimatorState::kDegraded;
    out.state = state_;
    out.extras["vio_pose_age_ms"] = static_cast<double>(frame.t_exposure_ns - pose_t_ns) / 1e6;
    return out;
  }
  if (last_pose_emitted_) return std::nullopt;
  last_pose_emitted_ = true;
  state_ = to_estimator_state(last_pose_->state);
  out.t_ns = pose_t_ns;  // stamped with the pose's time, not the frame that carried it out
  out.output_mode = OutputMode::kVio;
  out.state = state_;
  out.vio = to_vio_output(*last_pose_, resets + last_pose_->reset_counter, options_.frames,
                          T_body_cam_, last_gyro_rad_s_);
  out.extras["vio_pose_age_ms"] = static_cast<double>(frame.t_exposure_ns - pose_t_ns) / 1e6;
  out.feature_count = static_cast<int>(last_pose_->feature_count);
  return out;
}

void VioEngineEstimator::reset() {
  last_pose_.reset();
  state_ = EstimatorState::kInit;
  supervisor_->stop();
  (void)supervisor_->start(config_);
}

estimators::EstimatorFactory make_vio_engine_factory(std::string id, VioEstimatorOptions options,
                                                     const Clock& clock) {
  return [id = std::move(id), options = std::move(options),
          &clock](const estimators::EstimatorParams& params)
             -> Result<std::unique_ptr<estimators::Estimator>> {
    auto made = VioEngineEstimator::create(id, params, options, clock);
    if (!made) return tl::unexpected(made.error());
    return std::unique_ptr<estimators::Estimator>(std::move(*made));
  };
}

}  // namespace vn::shim
