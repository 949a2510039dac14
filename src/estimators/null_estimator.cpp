#include "estimators/null_estimator.hpp"

namespace vn::estimators {

void NullEstimator::add_imu(const ImuSample& /*sample*/) { ++imu_; }
void NullEstimator::add_range(const RangeReading& /*reading*/) { ++ranges_; }
void NullEstimator::add_scale(const ScalePick& /*pick*/, int64_t /*t_ns*/) {}

std::optional<EstimatorOutput> NullEstimator::add_frame(const Frame& frame) {
  ++frames_;
  EstimatorOutput out;
  out.t_ns = frame.t_exposure_ns;
  out.output_mode = OutputMode::kNone;
  out.state = EstimatorState::kOff;
  return out;
}

void NullEstimator::reset() {
  frames_ = 0;
  imu_ = 0;
  ranges_ = 0;
}

}  // namespace vn::estimators
