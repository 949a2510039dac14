#pragma once
// Smooth (C2 position, C1 attitude or better) vehicle trajectories in the world frame (z up).
//
// Time t is seconds since the simulation start. Analytic trajectories exist for all t; spline
// trajectories hold their end poses outside their span.

#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/result.hpp"

namespace vn::sim {

/// Gravity in the world frame [m/s^2] (z up).
inline const Vec3 kGravityWorld(0.0, 0.0, -9.81);

/// Parameters shared by the built-in trajectories.
struct TrajectoryParams {
  double height_m{1.5};        ///< nominal height of the body above the ground [m]
  double speed_m_s{1.0};       ///< peak horizontal speed [m/s] (hover ignores it)
  double yaw_rate_rad_s{1.0};  ///< yaw_spin rate, aggressive's peak yaw rate [rad/s]
  double knot_dt_s{0.05};      ///< file trajectories: B-spline knot spacing [s]
  bool file_attitude{false};   ///< file: use the file's rotations; false = tilt into accel
  uint64_t seed{1};            ///< hover_square: seeds the hover jitter (phases, frequencies)
};

/// Position, velocity, acceleration in the world frame.
struct Pva {
  Vec3 p{Vec3::Zero()};  ///< [m]
  Vec3 v{Vec3::Zero()};  ///< [m/s]
  Vec3 a{Vec3::Zero()};  ///< [m/s^2]
};

/// A vehicle trajectory: pose and its derivatives at any time.
class Trajectory {
 public:
  virtual ~Trajectory() = default;
  /// Position, velocity, acceleration at t [s].
  [[nodiscard]] virtual Pva pva(double t) const = 0;
  /// R_world_body at t.
  [[nodiscard]] virtual Mat3 rotation(double t) const = 0;
  /// Span over which the trajectory is defined without holding [s] (infinite if analytic).
  [[nodiscard]] virtual double span_s() const = 0;

  /// Angular rate of the body in the body frame [rad/s] (central difference of rotation(), h =
  /// 1e-4 s: truncation ~1e-8 relative on these smooth curves).
  [[nodiscard]] Vec3 omega_body(double t) const;
  /// Specific force in the body frame [m/s^2]: R^T (a − g), what an ideal accelerometer reads.
  [[nodiscard]] Vec3 specific_force_body(double t) const;
  /// T_world_body at t.
  [[nodiscard]] Iso3 pose(double t) const;
};

/// Quadrotor attitude: body z along the thrust (a − g), heading yaw [rad] about world z.
Mat3 tilt_attitude(const Vec3& accel_world, double yaw_rad);

/// A named built-in trajectory: hover, straight, figure8, survey, yaw_spin, aggressive,
/// hover_square, corridor_run, corridor_dash.
///
/// survey: figure8's horizontal path and yaw while the height sweeps from h/3 up to 5h/3 and back
/// (h = height_m; 1–5 m for 3 m) with a 63 s period, starting at the bottom.
/// hover_square (the VIO hover test): 2 s at rest at 0.3 m, climb to height_m in 6 s, hover 60 s
/// with ±2.5 cm seeded jitter, fly a 10 m square (x in [−10, 0], y in [−5, 5]: from (0, 0) to
/// (0, 5), (−10, 5), (−10, −5), (0, −5), back to (0, 0); 1 s stop at each corner, each leg a C3
/// rest-to-rest move peaking at speed_m_s), hover 50 s at (0, 0), heading +x throughout.
/// corridor_run: 3 s at rest at (0, 0, height_m), then a 60 m rest-to-rest run along +x peaking
/// at speed_m_s with a ±0.4 m lateral / ±0.15 m vertical weave and ±0.12 rad of yaw, then rest.
/// corridor_dash: the same 60 m and weave flown as a multirotor flies it: a C3 speed ramp to
/// speed_m_s at ≤ 1 m/s², cruise, the mirrored ramp to rest.
Result<std::shared_ptr<const Trajectory>> make_builtin_trajectory(const std::string& name,
                                                                  const TrajectoryParams& params);

/// Ok for a built-in name or file:<path>; else the error lists the accepted names.
Status validate_trajectory_name(const std::string& name);

/// Time [s] at which hover_square's final 50 s hover ends / corridor_run or corridor_dash comes
/// to rest (plus 2 s); 0 for the other (open-ended) built-ins.
double builtin_trajectory_end_s(const std::string& name, const TrajectoryParams& params);

/// Length [m] of the horizontal square flown by hover_square (for reports).
inline constexpr double kHoverSquareSide_m = 10.0;

/// One timestamped pose of a trajectory file (`t tx ty tz qx qy qz qw`).
struct PoseSample {
  double t_s{0.0};                      ///< time [s]
  Vec3 p_world{Vec3::Zero()};           ///< position [m]
  Quat q_world_body{Quat::Identity()};  ///< orientation
};

/// Parses the text of a trajectory file; '#' lines are comments, extra columns are ignored.
Result<std::vector<PoseSample>> parse_pose_samples(const std::string& text);

/// Cubic B-spline through resampled poses (positions; rotations via a cumulative SO(3) spline
/// or tilt-into-acceleration with the file's heading). The curve is shifted so its mean height
/// is params.height_m and starts at t = 0.
Result<std::shared_ptr<const Trajectory>> make_spline_trajectory(
    const std::vector<PoseSample>& samples, const TrajectoryParams& params);

}  // namespace vn::sim
