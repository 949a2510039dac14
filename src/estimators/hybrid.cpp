#include "estimators/hybrid.hpp"

namespace vn::estimators {
namespace {

int badness(EstimatorState s) {
  switch (s) {
    case EstimatorState::kConverged:
      return 0;
    case EstimatorState::kConverging:
      return 1;
    case EstimatorState::kDegraded:
      return 2;
    case EstimatorState::kInit:
      return 3;
    case EstimatorState::kOff:
      return 4;
    case EstimatorState::kFailed:
      return 5;
  }
  return 5;
}

bool is_up(EstimatorState s) {
  return s == EstimatorState::kConverged || s == EstimatorState::kConverging;
}

}  // namespace

EstimatorState worse_state(EstimatorState a, EstimatorState b) {
  return badness(a) >= badness(b) ? a : b;
}

HybridEstimator::HybridEstimator(std::unique_ptr<Estimator> vio, int vio_camera_id,
                                 std::unique_ptr<Estimator> flow, int flow_camera_id)
    : vio_(std::move(vio)),
      flow_(std::move(flow)),
      vio_camera_id_(vio_camera_id),
      flow_camera_id_(flow_camera_id) {}

void HybridEstimator::add_imu(const ImuSample& sample) {
  vio_->add_imu(sample);
  flow_->add_imu(sample);
}

void HybridEstimator::add_range(const RangeReading& reading) {
  vio_->add_range(reading);
  flow_->add_range(reading);
}

void HybridEstimator::add_scale(const ScalePick& pick, int64_t t_ns) {
  vio_->add_scale(pick, t_ns);
  flow_->add_scale(pick, t_ns);
}

std::optional<EstimatorOutput> HybridEstimator::add_frame(const Frame& frame) {
  std::optional<EstimatorOutput> out;
  double half = 0.0;
  if (frame.camera_id == vio_camera_id_) {
    out = vio_->add_frame(frame);
  } else if (frame.camera_id == flow_camera_id_) {
    out = flow_->add_frame(frame);
    half = 1.0;
  } else {
    return std::nullopt;  // a camera this mode does not use
  }
  // Down until it delivers again: a supervisor that respawns a crashed engine at once goes
  // straight from running to handshaking (init) and never shows "failed" to a frame, and an
  // engine that reset itself re-initialises; either way only flow reaches the autopilot.
  const EstimatorState vio = vio_->state();
  const bool lost = vio == EstimatorState::kFailed || vio == EstimatorState::kOff ||
                    (vio == EstimatorState::kInit && vio_was_up_);
  const bool down = lost || (vio_was_down_ && !is_up(vio));
  vio_was_up_ = vio_was_up_ || is_up(vio);
  if (down != vio_was_down_) {
    events_.push_back(down ? EstimatorEvent{"error",
                                            "hybrid: VIO is down; the optical-flow half keeps "
                                            "flowing on its own component"}
                           : EstimatorEvent{"info", "hybrid: VIO is back"});
    vio_was_down_ = down;
  }
  if (out) {
    out->extras["hybrid_half"] = half;
    out->extras["hybrid_vio_failed"] = down ? 1.0 : 0.0;
  }
  return out;
}

EstimatorState HybridEstimator::state() const {
  return worse_state(vio_->state(), flow_->state());
}

void HybridEstimator::reset() {
  vio_->reset();
  flow_->reset();
}

std::vector<EstimatorEvent> HybridEstimator::drain_events() {
  std::vector<EstimatorEvent> out = vio_->drain_events();
  for (auto& e : flow_->drain_events()) out.push_back(std::move(e));
  for (auto& e : events_) out.push_back(std::move(e));
  events_.clear();
  return out;
}

}  // namespace vn::estimators
