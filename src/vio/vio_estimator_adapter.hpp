#pragma once
// The built-in VioEngine as an estimators::Estimator, in-process: what `vision-nav replay --mode
// vio` runs (fast, no process or socket). The service keeps running the engine out of process
// (vision-nav-vio through shim::VioEngineEstimator) so a crash cannot take the service down.

#include <memory>
#include <string_view>

#include "estimators/base.hpp"
#include "estimators/registry.hpp"
#include "vio/engine.hpp"

namespace vn::vio {

/// VioEngine behind the Estimator interface; outputs carry the VIO half at the camera rate.
class VioEstimatorAdapter final : public estimators::Estimator {
 public:
  static constexpr std::string_view kId = "vio";  ///< same registry id as the engine-backed one

  /// Builds the engine for params.camera; refuses placeholder intrinsics (VIO needs a real
  /// calibration, as the service does).
  static Result<std::unique_ptr<VioEstimatorAdapter>> create(
      const estimators::EstimatorParams& params, const VioOptions& options = {});

  [[nodiscard]] std::string_view id() const override { return kId; }
  void add_imu(const ImuSample& sample) override;
  void add_range(const RangeReading& reading) override;
  void add_scale(const ScalePick& /*pick*/, int64_t /*t_ns*/) override {}
  /// Runs the engine on the frame. With an estimate: the VIO half, stamped with the estimate's
  /// IMU-clock time (frame stamp + timeshift, like the engine-backed estimator's pose time);
  /// without one: a record with the state only, stamped the same way.
  std::optional<EstimatorOutput> add_frame(const Frame& frame) override;
  [[nodiscard]] EstimatorState state() const override { return state_; }
  void reset() override;

 private:
  explicit VioEstimatorAdapter(VioEngine engine) : engine_(std::move(engine)) {}
  VioEngine engine_;
  EstimatorState state_{EstimatorState::kInit};
};

/// Registry factory building VioEstimatorAdapter with `options` (replace "vio" with it).
estimators::EstimatorFactory make_inprocess_vio_factory(const VioOptions& options = {});

}  // namespace vn::vio
