#pragma once
// The records every module passes around (DESIGN §4). Plain data, no behaviour.

#include <array>
#include <cstdint>
#include <map>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "core/geometry.hpp"

namespace vn {

/// One camera image with the time it was exposed.
struct Frame {
  int64_t t_exposure_ns{0};  ///< start of exposure (or the driver's best stamp), monotonic ns
  uint64_t seq{0};           ///< the source's frame counter; gaps mean dropped frames
  int camera_id{0};          ///< which camera (0 primary, 1 secondary in hybrid)
  cv::Mat gray;              ///< 8-bit single-channel image (CV_8UC1)
};

/// One IMU sample in the body frame.
struct ImuSample {
  int64_t t_sample_ns{0};           ///< measurement time mapped to local monotonic ns
  Vec3 gyro_rad_s{Vec3::Zero()};    ///< angular rate, body frame [rad/s]
  Vec3 accel_m_s2{Vec3::Zero()};    ///< specific force, body frame [m/s^2] (+g up at rest)
};

/// One rangefinder reading along the sensor's axis (not yet tilt-compensated).
struct RangeReading {
  int64_t t_sample_ns{0};   ///< measurement time, monotonic ns
  double range_m{0.0};      ///< distance along the beam [m]; meaningful only when valid
  bool valid{false};        ///< false when out of range, weak signal or dropout
  int signal_quality{-1};   ///< 0–100, -1 unknown
  double min_range_m{0.0};  ///< sensor's usable minimum [m]
  double max_range_m{0.0};  ///< sensor's usable maximum [m]
};

/// Where a flow scale (height above ground) came from.
enum class ScaleSourceKind { kRangefinder, kBaro, kGps, kVision, kStatic };

/// Wire name of a scale source ("rangefinder", "baro", "gps", "vision", "static").
std::string_view to_string(ScaleSourceKind kind);

/// The chosen height for scaling flow, with how much to trust it.
struct ScalePick {
  double distance_m{0.0};           ///< height above ground [m], clamped to [0.3, 50]
  double quality_multiplier{0.0};   ///< 0–1, multiplies flow quality
  ScaleSourceKind source{ScaleSourceKind::kStatic};  ///< its true origin
};

/// Which half of EstimatorOutput is filled.
enum class OutputMode { kNone, kOpticalFlow, kVio };
/// Wire name of an output mode ("none", "optical_flow", "vio").
std::string_view to_string(OutputMode mode);

/// Estimator life cycle.
enum class EstimatorState { kOff, kInit, kConverging, kConverged, kDegraded, kFailed };
/// Wire name of a state ("off", "init", ...).
std::string_view to_string(EstimatorState state);

/// Flow half of an estimator output, in the autopilot's body FRD sensor axes (x forward, y
/// right) with DESIGN §6 signs; integrated gyro is NaN when the gyro was stale (never old data).
struct FlowOutput {
  double flow_rate_x{0.0};            ///< [rad/s] uncompensated optical rate about body x
  double flow_rate_y{0.0};            ///< [rad/s] about body y
  double flow_rate_z{0.0};            ///< [rad/s] about the optical axis
  double integrated_x{0.0};           ///< [rad] flow integrated over the window
  double integrated_y{0.0};           ///< [rad]
  double integrated_xgyro{0.0};       ///< [rad] gyro integrated over the same window
  double integrated_ygyro{0.0};       ///< [rad]
  double integrated_zgyro{0.0};       ///< [rad]
  int64_t integration_time_us{0};     ///< real span of the window [us]
  int flow_quality{0};                ///< 0 invalid … 255 excellent
  double flow_distance_m{-1.0};       ///< camera-to-ground along the optical axis [m], negative = unknown
  ScaleSourceKind flow_scale_source{ScaleSourceKind::kStatic};  ///< origin of the height
  double flow_dx_px{0.0};             ///< mean image motion over the window [px], for logs
  double flow_dy_px{0.0};             ///< [px]
};

/// VIO half of an estimator output. World: gravity-aligned, z up, x = the estimator's reference
/// heading (north when the engine's world is ENU); body FLU. The MAVLink edge turns both to FRD.
struct VioOutput {
  Vec3 position_m{Vec3::Zero()};                ///< p_world_body [m]
  Quat orientation{Quat::Identity()};           ///< q_world_body
  Vec3 velocity_m_s{Vec3::Zero()};              ///< v in world [m/s]
  Mat6 pose_covariance{Mat6::Identity()};       ///< [x y z roll pitch yaw]
  Eigen::Matrix3d velocity_covariance{Eigen::Matrix3d::Identity()};  ///< world [m^2/s^2], NaN = unknown
  int feature_count{0};                         ///< features used this update
  int reset_counter{0};                         ///< bumps on every estimator reset
};

/// What an estimator produced for one sample: either the flow or the VIO half, never both.
struct EstimatorOutput {
  int64_t t_ns{0};                        ///< sample time, monotonic ns (mapped to FC time on output)
  OutputMode output_mode{OutputMode::kNone};  ///< which half is valid
  EstimatorState state{EstimatorState::kOff};  ///< estimator state after this sample
  std::optional<FlowOutput> flow;         ///< set iff output_mode == kOpticalFlow
  std::optional<VioOutput> vio;           ///< set iff output_mode == kVio
  std::optional<double> drift_estimate_m;  ///< estimator's own drift guess [m]
  std::optional<double> sync_offset_ms;   ///< measured camera-IMU sync residual [ms]
  int feature_count{0};                   ///< features tracked (both modes)
  std::map<std::string, double> extras;   ///< free-form diagnostics for logs and the dashboard

  /// t_ns in microseconds, as DESIGN §4 names it (t_us).
  [[nodiscard]] int64_t t_us() const { return t_ns / 1000; }
  /// True when exactly the half named by output_mode is present.
  [[nodiscard]] bool is_consistent() const {
    switch (output_mode) {
      case OutputMode::kNone: return !flow && !vio;
      case OutputMode::kOpticalFlow: return flow.has_value() && !vio;
      case OutputMode::kVio: return vio.has_value() && !flow;
    }
    return false;
  }
};

}  // namespace vn
