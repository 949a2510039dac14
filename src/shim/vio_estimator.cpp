#include "shim/vio_estimator.hpp"

namespace vn::shim {

EstimatorState to_estimator_state(const std::string& state) {
  if (state == "off") return EstimatorState::kOff;
  if (state == "init") return EstimatorState::kInit;
  if (state == "converging") return EstimatorState::kConverging;
  if (state == "converged") return EstimatorState::kConverged;
  if (state == "degraded") return EstimatorState::kDegraded;
  return EstimatorState::kFailed;
}

VioOutput to_vio_output(const Pose& pose, uint32_t reset_counter) {
  VioOutput v;
  v.position_m = Vec3(pose.position[0], pose.position[1], pose.position[2]);
  v.orientation = Quat(pose.orientation_quat[0], pose.orientation_quat[1], pose.orientation_quat[2],
                       pose.orientation_quat[3]);
  v.velocity_m_s = Vec3(pose.velocity[0], pose.velocity[1], pose.velocity[2]);
  std::size_t k = 0;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) {
      v.pose_covariance(r, c) = pose.covariance[k];
      v.pose_covariance(c, r) = pose.covariance[k];
      ++k;
    }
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
  e->supervisor_ = std::make_unique<EngineSupervisor>(*entry, options.engine, clock);
  auto s = e->supervisor_->start(e->config_);
  if (!s) return tl::unexpected(s.error());
  return e;
}

void VioEngineEstimator::add_imu(const ImuSample& sample) {
  supervisor_->push_imu(sample);
}

std::optional<EstimatorOutput> VioEngineEstimator::add_frame(const Frame& frame) {
  supervisor_->tick();
  if (supervisor_->state() == EngineState::kRunning) (void)supervisor_->push_frame(frame);
  for (auto& p : supervisor_->drain_poses()) {
    last_pose_ = std::move(p);
    last_pose_emitted_ = false;
  }
  // Supervisor restarts (crashes, hangs, reset()) plus the engine's own resets.
  const uint32_t resets = supervisor_->reset_counter();
  EstimatorOutput out;
  out.t_ns = frame.t_exposure_ns;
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
  out.vio = to_vio_output(*last_pose_, resets + last_pose_->reset_counter);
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
