#pragma once
// Estimator interface: turns frames + IMU + range/scale into EstimatorOutput. Pure: no I/O,
// no clocks (every input carries its own time).

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/camera.hpp"
#include "core/config.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::estimators {

/// What an estimator is built from: the validated config and the loaded camera calibration(s).
struct EstimatorParams {
  Config config;             ///< the effective config
  CameraCalibration camera;  ///< primary camera (placeholder until calibrated)
  std::optional<CameraCalibration> secondary_camera;  ///< hybrid's second camera
};

/// Something an estimator wants the operator to see (an engine restart, a refused config).
struct EstimatorEvent {
  std::string level;  ///< "info" | "warn" | "error"
  std::string text;   ///< what happened
};

/// Feature positions an estimator tracked in one frame (the dashboard's live view).
struct FeatureView {
  int64_t t_exposure_ns{0};     ///< exposure stamp of the frame the points belong to
  int camera_id{0};             ///< camera of that frame
  std::vector<Vec2> points_px;  ///< tracked feature positions in that frame's pixels (u, v)
};

/// Base of every estimator. Inputs arrive in time order per stream; frames drive outputs.
class Estimator {
 public:
  virtual ~Estimator() = default;
  Estimator() = default;
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;

  /// Registry key; equals the class's static kId.
  [[nodiscard]] virtual std::string_view id() const = 0;
  /// Feeds one IMU sample (body frame, local monotonic time).
  virtual void add_imu(const ImuSample& sample) = 0;
  /// Feeds one rangefinder reading (an invalid one says the sensor cannot measure now).
  virtual void add_range(const RangeReading& reading) = 0;
  /// Feeds a height pick from the scale ladder (rangefinder-free flow).
  virtual void add_scale(const ScalePick& pick, int64_t t_ns) = 0;
  /// Feeds one camera frame; returns an output when one is due (output rate), else nullopt.
  virtual std::optional<EstimatorOutput> add_frame(const Frame& frame) = 0;
  /// Current state.
  [[nodiscard]] virtual EstimatorState state() const = 0;
  /// Drops all history and starts from init (bumps the reset counter where there is one).
  virtual void reset() = 0;
  /// Events since the last call (the service logs them and shows them in the snapshot).
  virtual std::vector<EstimatorEvent> drain_events() { return {}; }
  /// Features tracked in the newest frame processed; nullopt for estimators without image
  /// features of their own (VIO runs in an external engine). Copies: call only when shown.
  [[nodiscard]] virtual std::optional<FeatureView> tracked_features() const { return std::nullopt; }
};

}  // namespace vn::estimators
