#pragma once
// The VIO estimator over an out-of-process engine: an estimators::Estimator that forwards IMU and
// frames to an EngineSupervisor and maps the engine's poses to EstimatorOutput's VIO half. It
// lives in shim/ (not estimators/) because it spawns processes and talks over sockets; the app
// layer registers it for vio / vio_openvins / vio_vins_fusion via make_vio_engine_factory.

#include <memory>
#include <optional>
#include <string>

#include "estimators/base.hpp"
#include "estimators/registry.hpp"
#include "shim/engine.hpp"

namespace vn::shim {

/// Options of the VioEngineEstimator.
struct VioEstimatorOptions {
  EngineOptions engine;         ///< supervision and install layout
  double imu_rate_hz{200.0};    ///< nominal IMU rate sent in config [Hz]
  double camera_rate_hz{30.0};  ///< nominal camera rate sent in config [Hz]
  int64_t max_pose_age_ns{200 *
                          kNsPerMs};  ///< a pose older than this vs the newest frame is not emitted
};

/// Estimator `id` backed by the engine registry entry of the same id.
class VioEngineEstimator final : public estimators::Estimator {
 public:
  /// Builds and starts the engine; fails on placeholder intrinsics, unknown id, missing binary.
  static Result<std::unique_ptr<VioEngineEstimator>> create(
      const std::string& id, const estimators::EstimatorParams& params,
      const VioEstimatorOptions& options, const Clock& clock);
  [[nodiscard]] std::string_view id() const override { return id_; }
  void add_imu(const ImuSample& sample) override;
  void add_range(const RangeReading& /*reading*/) override {}
  void add_scale(const ScalePick& /*pick*/, int64_t /*t_ns*/) override {}
  /// Pushes the frame, drains poses; returns the newest new pose (or a no-output record with the
  /// state when the engine is down, so the snapshot shows failed → init).
  std::optional<EstimatorOutput> add_frame(const Frame& frame) override;
  [[nodiscard]] EstimatorState state() const override { return state_; }
  void reset() override;
  /// The supervisor, for health/snapshot and its events.
  EngineSupervisor& supervisor() { return *supervisor_; }

 private:
  VioEngineEstimator(std::string id, VioEstimatorOptions options)
      : id_(std::move(id)), options_(std::move(options)) {}
  std::string id_;
  VioEstimatorOptions options_;
  std::unique_ptr<EngineSupervisor> supervisor_;
  Config config_;
  std::optional<Pose> last_pose_;
  bool last_pose_emitted_{false};
  EstimatorState state_{EstimatorState::kInit};
};

/// Maps one engine pose to the VIO half (quaternion kept, covariance expanded to 6x6).
VioOutput to_vio_output(const Pose& pose, uint32_t reset_counter);
/// Engine pose state name → EstimatorState (unknown names are failed).
EstimatorState to_estimator_state(const std::string& state);

/// A registry factory for engine id `id`; `clock` must outlive every estimator it builds.
estimators::EstimatorFactory make_vio_engine_factory(std::string id, VioEstimatorOptions options,
                                                     const Clock& clock);

}  // namespace vn::shim
