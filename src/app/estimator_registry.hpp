#pragma once
// The service's estimator registry: the pure built-in one (estimators/) plus the modes that run
// an out-of-process VIO engine (shim/), so estimators/ never depends on shim/.

#include "core/camera.hpp"
#include "core/config.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "estimators/registry.hpp"
#include "shim/vio_estimator.hpp"

namespace vn::app {

/// builtin_registry() with vio, vio_openvins, vio_vins_fusion and hybrid made real; `clock` must
/// outlive the registry and every estimator it builds.
estimators::EstimatorRegistry make_app_registry(const shim::VioEstimatorOptions& vio,
                                                const Clock& clock);

/// Registry id of the engine a VIO-using mode runs (hybrid runs the built-in "vio").
std::string_view engine_id_for_mode(Mode mode);

/// Camera (0 = `camera`, 1 = `secondary_camera`) the hybrid's VIO runs on: the forward one.
int hybrid_vio_camera(const Config& config);

/// Whether a VIO-using mode can run here: its engine binary is installed and allowlisted (the
/// supervisor's own lookup) and the VIO camera's calibration is real, not a placeholder. The error
/// names what is missing. Non-VIO modes are ok.
Status vio_mode_runnable(Mode mode, const shim::EngineOptions& engine,
                         const CameraCalibration& vio_camera);

}  // namespace vn::app
