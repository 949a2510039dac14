#include "core/records.hpp"

namespace vn {

std::string_view to_string(ScaleSourceKind kind) {
  switch (kind) {
    case ScaleSourceKind::kRangefinder: return "rangefinder";
    case ScaleSourceKind::kBaro: return "baro";
    case ScaleSourceKind::kGps: return "gps";
    case ScaleSourceKind::kVision: return "vision";
    case ScaleSourceKind::kStatic: return "static";
  }
  return "static";
}

std::string_view to_string(OutputMode mode) {
  switch (mode) {
    case OutputMode::kNone: return "none";
    case OutputMode::kOpticalFlow: return "optical_flow";
    case OutputMode::kVio: return "vio";
  }
  return "none";
}

std::string_view to_string(EstimatorState state) {
  switch (state) {
    case EstimatorState::kOff: return "off";
    case EstimatorState::kInit: return "init";
    case EstimatorState::kConverging: return "converging";
    case EstimatorState::kConverged: return "converged";
    case EstimatorState::kDegraded: return "degraded";
    case EstimatorState::kFailed: return "failed";
  }
  return "off";
}

}  // namespace vn
