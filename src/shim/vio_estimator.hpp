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

/// Axes of the engine's world frame (z is up, against gravity, in both).
enum class EngineWorld {
  kGravityUp,  ///< x = the engine's own reference heading (IPC v1 default): passed through
  kEnu,        ///< x east, y north: turned so x is north and LOCAL_FRD reaches the FC as NED
};
/// Which frame the engine's pose describes.
enum class EngineBody {
  kImu,     ///< the IMU, which is the body FLU frame here (IPC v1 default)
  kCamera,  ///< the camera's optical frame: the calibration's T_cam_imu is applied
};
/// How to read an engine's poses.
struct VioFrameOptions {
  EngineWorld world{EngineWorld::kGravityUp};  ///< engine world axes
  EngineBody body{EngineBody::kImu};           ///< engine pose child frame
};

/// Options of the VioEngineEstimator.
struct VioEstimatorOptions {
  EngineOptions engine;         ///< supervision and install layout
  VioFrameOptions frames;       ///< engine pose conventions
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
  /// Supervisor events (spawns, crashes, hangs, restarts) since the last call.
  std::vector<estimators::EstimatorEvent> drain_events() override;
  /// The supervisor, for health/snapshot and its events.
  EngineSupervisor& supervisor() { return *supervisor_; }

 private:
  VioEngineEstimator(std::string id, VioEstimatorOptions options)
      : id_(std::move(id)), options_(std::move(options)) {}
  std::string id_;
  VioEstimatorOptions options_;
  std::unique_ptr<EngineSupervisor> supervisor_;
  Config config_;
  Iso3 T_body_cam_{Iso3::Identity()};
  Vec3 last_gyro_rad_s_{Vec3::Zero()};
  std::optional<Pose> last_pose_;
  std::vector<estimators::EstimatorEvent> events_;
  bool last_pose_emitted_{false};
  EstimatorState state_{EstimatorState::kInit};
};

/// Maps one engine pose to the VIO half: world gravity-aligned z up (x = the engine's heading, or
/// north for kEnu), body FLU; quaternion kept (not rebuilt from a matrix), pose covariance
/// expanded to 6x6 and moved with the frames ([x y z, rotation errors about world axes]), velocity
/// covariance carried (NaN = unknown when the engine sent none). For EngineBody::kCamera the body
/// is T_world_cam · T_cam_body with T_cam_body = T_body_cam⁻¹ (Kalibr T_cam_imu), and the lever
/// arm's ω × r is taken out of the velocity using the body rate `omega_body_rad_s`.
VioOutput to_vio_output(const Pose& pose, uint32_t reset_counter,
                        const VioFrameOptions& frames = {},
                        const Iso3& T_body_cam = Iso3::Identity(),
                        const Vec3& omega_body_rad_s = Vec3::Zero());
/// Engine pose state name → EstimatorState (unknown names are failed).
EstimatorState to_estimator_state(const std::string& state);

/// A registry factory for engine id `id`; `clock` must outlive every estimator it builds.
estimators::EstimatorFactory make_vio_engine_factory(std::string id, VioEstimatorOptions options,
                                                     const Clock& clock);

}  // namespace vn::shim
