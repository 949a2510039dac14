#pragma once
// In-motion initialisation: velocity and gravity from a short window of feature tracks and the
// IMU between their frames (the closed form of Martinelli 2014, as OpenVINS' dynamic init uses
// it). With the features' positions among the unknowns every observation is linear in them, so
// one least-squares solve gives the state a zero-velocity guess would have to be pulled to.

#include <cstdint>
#include <utility>
#include <vector>

#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::vio {

/// A frame seen before initialisation: its IMU-clock time and its features (id, normalized xy).
struct InitFrame {
  int64_t t_ns{0};
  std::vector<std::pair<uint64_t, Vec2>> features;
};

/// Tuning of the in-motion solve.
struct DynamicInitOptions {
  double gravity_m_s2{9.81};           ///< the magnitude the solved gravity must have
  double gravity_tolerance{0.1};       ///< solved |g| off by more than this fraction = refused
  int min_features{10};                ///< usable features needed
  int min_observations{3};             ///< frames a feature must be seen in to be used
  int max_features{60};                ///< the longest tracks are used (bounds the cost)
  double min_parallax_rad{0.02};       ///< ray-angle spread a feature needs (depth observable)
  double pixel_sigma_norm{0.0025};     ///< image noise, normalized (px / focal): the sigma floor
  double max_rms_norm{0.02};           ///< worse mean fit (normalized) = a wrong model: refused
  double max_velocity_sigma_m_s{0.3};  ///< less certain = not observable (a constant velocity)
  double max_imu_hold_s{0.02};  ///< the IMU may end this long before the last frame (last sample
                                ///< held, as the filter's propagation does); longer = refused
};

/// The state the solve found, at the window's last frame.
struct DynamicInitResult {
  Mat3 R_world_body{Mat3::Identity()};  ///< attitude: roll/pitch solved, yaw 0 at the first frame
  Vec3 v_world_m_s{Vec3::Zero()};       ///< velocity, world axes
  double velocity_sigma_m_s{0.0};       ///< 1 sigma of that velocity (largest axis)
  double attitude_sigma_rad{0.0};       ///< 1 sigma of roll/pitch (gravity direction)
  double gravity_m_s2{0.0};  ///< |g| the window says alone (the constraint's if it can't)
  double rms_norm{0.0};      ///< fit residual RMS, normalized image units
  int features{0};           ///< features used
};

/// Attitude whose body z is along the specific force `f_body` (gravity up), yaw 0: world x is
/// body x projected on the horizontal.
Mat3 attitude_from_specific_force(const Vec3& f_body);

/// Solves velocity and gravity at `frames.back()` from `frames` (oldest first, IMU clock) and
/// `imu` (time-ordered, covering them), with the camera at `T_body_cam`. Biases are neglected
/// (the filter takes them on); an error names why the window cannot say (too few tracks, no
/// parallax, a gravity that does not fit).
Result<DynamicInitResult> solve_dynamic_init(const std::vector<InitFrame>& frames,
                                             const std::vector<ImuSample>& imu,
                                             const Iso3& T_body_cam,
                                             const DynamicInitOptions& options);

}  // namespace vn::vio
