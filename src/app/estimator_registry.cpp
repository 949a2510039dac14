#include "app/estimator_registry.hpp"

#include "estimators/hybrid.hpp"
#include "estimators/optical_flow.hpp"

namespace vn::app {

std::string_view engine_id_for_mode(Mode mode) {
  return mode == Mode::kHybridOfPlusVio ? std::string_view("vio")
                                        : estimators::estimator_id_for_mode(mode);
}

int hybrid_vio_camera(const Config& config) {
  if (config.secondary_camera &&
      config.secondary_camera->orientation == CameraOrientation::kForward &&
      config.camera.orientation != CameraOrientation::kForward) {
    return 1;
  }
  return config.camera.orientation == CameraOrientation::kForward ? 0 : 1;
}

Status vio_mode_runnable(Mode mode, const shim::EngineOptions& engine,
                         const CameraCalibration& vio_camera) {
  if (!is_vio_mode(mode)) return ok();
  auto entry = shim::find_engine(std::string(engine_id_for_mode(mode)));
  if (!entry) return tl::unexpected(entry.error());
  if (auto bin = shim::resolve_engine_binary(entry->binary, engine); !bin) {
    return fail(ErrorCode::kUnavailable, "VIO engine not installed here: {}", bin.error().message);
  }
  if (vio_camera.placeholder) {
    return fail(ErrorCode::kUnavailable,
                "the VIO camera has placeholder intrinsics; upload a camchain or calibrate first");
  }
  return ok();
}

estimators::EstimatorRegistry make_app_registry(const shim::VioEstimatorOptions& vio,
                                                const Clock& clock) {
  estimators::EstimatorRegistry r = estimators::builtin_registry();
  for (const char* id : {"vio", "vio_openvins", "vio_vins_fusion"}) {
    // The ids are registered (as unavailable) by builtin_registry; a contract test checks it.
    (void)r.replace(id, shim::make_vio_engine_factory(id, vio, clock));
  }
  auto vio_factory = shim::make_vio_engine_factory("vio", vio, clock);
  (void)r.replace(
      estimators::HybridEstimator::kId,
      [vio_factory](const estimators::EstimatorParams& params)
          -> Result<std::unique_ptr<estimators::Estimator>> {
        const Config& c = params.config;
        if (!c.secondary_camera) {
          return fail(ErrorCode::kInvalidArgument, "hybrid: secondary_camera is not configured");
        }
        if (!params.secondary_camera) {
          return fail(ErrorCode::kInvalidArgument,
                      "hybrid: no calibration (or placeholder) for the secondary camera");
        }
        const int vio_cam = hybrid_vio_camera(c);
        const int flow_cam = 1 - vio_cam;
        estimators::EstimatorParams vp = params;
        vp.camera = vio_cam == 0 ? params.camera : *params.secondary_camera;
        vp.config.camera = vio_cam == 0 ? c.camera : *c.secondary_camera;
        estimators::EstimatorParams fp = params;
        fp.camera = flow_cam == 0 ? params.camera : *params.secondary_camera;
        fp.config.camera = flow_cam == 0 ? c.camera : *c.secondary_camera;
        fp.config.mode = Mode::kOpticalFlow;
        auto v = vio_factory(vp);
        if (!v) return fail(v.error().code, "hybrid VIO half: {}", v.error().message);
        auto f = estimators::OpticalFlowEstimator::create(fp);
        if (!f) return fail(f.error().code, "hybrid flow half: {}", f.error().message);
        return std::unique_ptr<estimators::Estimator>(std::make_unique<estimators::HybridEstimator>(
            std::move(*v), vio_cam, std::move(*f), flow_cam));
      });
  return r;
}

}  // namespace vn::app
