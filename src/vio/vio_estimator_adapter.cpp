#include "vio/vio_estimator_adapter.hpp"

namespace vn::vio {

Result<std::unique_ptr<VioEstimatorAdapter>> VioEstimatorAdapter::create(
    const estimators::EstimatorParams& params, const VioOptions& options) {
  if (params.camera.placeholder) {
    return fail(ErrorCode::kInvalidArgument,
                "vio: placeholder camera intrinsics; VIO needs a real calibration (a dataset "
                "sensor.yaml or a camchain)");
  }
  auto engine = VioEngine::create(options, params.camera);
  if (!engine) return tl::unexpected(engine.error());
  return std::unique_ptr<VioEstimatorAdapter>(new VioEstimatorAdapter(std::move(*engine)));
}

void VioEstimatorAdapter::add_imu(const ImuSample& sample) {
  engine_.add_imu(sample);
}

void VioEstimatorAdapter::add_range(const RangeReading& reading) {
  engine_.add_range(reading);
}

std::optional<EstimatorOutput> VioEstimatorAdapter::add_frame(const Frame& frame) {
  const auto estimate = engine_.add_frame(frame);
  EstimatorOutput out;
  out.t_ns = engine_.imu_time_ns(frame.t_exposure_ns);
  out.extras["vio_reset_counter"] = static_cast<double>(engine_.reset_counter());
  if (!estimate) {
    state_ = EstimatorState::kInit;
    out.state = state_;
    return out;
  }
  state_ = estimate->state;
  out.t_ns = estimate->t_ns;
  out.state = state_;
  out.output_mode = OutputMode::kVio;
  VioOutput v;
  v.position_m = estimate->T_world_body.translation();
  v.orientation = Quat(estimate->T_world_body.linear()).normalized();
  v.velocity_m_s = estimate->v_world_m_s;
  v.pose_covariance = estimate->pose_covariance;
  v.velocity_covariance = estimate->velocity_covariance;
  v.feature_count = estimate->feature_count;
  v.reset_counter = estimate->reset_counter;
  out.vio = v;
  out.feature_count = estimate->feature_count;
  return out;
}

void VioEstimatorAdapter::reset() {
  engine_.reset();
  state_ = EstimatorState::kInit;
}

estimators::EstimatorFactory make_inprocess_vio_factory(const VioOptions& options) {
  return [options](const estimators::EstimatorParams& params)
             -> Result<std::unique_ptr<estimators::Estimator>> {
    auto made = VioEstimatorAdapter::create(params, options);
    if (!made) return tl::unexpected(made.error());
    return std::unique_ptr<estimators::Estimator>(std::move(*made));
  };
}

}  // namespace vn::vio
