#pragma once
// MSCKF filter (Mourikis & Roumeliotis 2007, OpenVINS-style): IMU error state, stochastic clones,
// nullspace-projected feature updates, ZUPT, rangefinder height, divergence detection.

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <optional>
#include <unordered_map>
#include <vector>

#include "core/camera.hpp"
#include "core/geometry.hpp"
#include "core/records.hpp"

namespace vn::vio {

/// Filter tuning; defaults suit a consumer MEMS IMU and a 640x480 camera.
struct MsckfOptions {
  double gyro_noise_density{1.7e-4};       ///< [rad/s/sqrt(Hz)] white gyro noise
  double accel_noise_density{2.0e-3};      ///< [m/s^2/sqrt(Hz)] white accel noise
  double gyro_random_walk{2.0e-5};         ///< [rad/s^2/sqrt(Hz)] gyro bias drift
  double accel_random_walk{3.0e-3};        ///< [m/s^3/sqrt(Hz)] accel bias drift
  double gravity_m_s2{9.81};               ///< gravity magnitude (world −z)
  int max_clones{11};                      ///< sliding window size (cost grows with its square)
  int max_features_per_update{60};         ///< features used per update (bounds real-time cost)
  int min_track_length{3};                 ///< observations needed to triangulate a track
  double pixel_noise_px{1.0};              ///< feature measurement sigma [px]
  double focal_px{400.0};                  ///< to convert pixel noise to normalized coords
  double chi2_multiplier{1.0};             ///< scales the 95% chi-square gate (>1 looser)
  double min_depth_m{0.1};                 ///< triangulated points nearer than this are rejected
  double max_depth_m{60.0};                ///< farther than this are rejected (no parallax)
  double init_still_accel_std_m_s2{0.15};  ///< accel std below this over the window = still
  double init_window_s{0.5};               ///< IMU window averaged for static init [s]
  bool dynamic_init{true};                 ///< allow in-motion init (gravity from accel mean)
  double init_position_sigma_m{1e-3};      ///< initial position std (world origin is arbitrary)
  double init_velocity_sigma_m_s{0.1};     ///< initial velocity std when still
  double init_velocity_sigma_moving_m_s{1.0};  ///< initial velocity std for in-motion init
  double init_attitude_sigma_rad{0.02};        ///< initial roll/pitch std
  double init_gyro_bias_sigma_rad_s{0.01};     ///< initial gyro bias std
  double init_accel_bias_sigma_m_s2{0.1};      ///< initial accel bias std
  bool zupt{true};                             ///< zero-velocity update in a hover/rest
  double zupt_max_disparity_px{1.0};           ///< mean feature motion below this may be still
  double zupt_chi2_multiplier{1.0};            ///< gate of the zero-velocity test
  double zupt_velocity_sigma_m_s{0.01};        ///< sigma of the zero-velocity pseudo-measurement
  double range_sigma_m{0.03};                  ///< rangefinder noise sigma [m]
  double range_max_tilt_rad{0.5};              ///< ignore range when tilted more than this
  double range_max_age_s{0.1};                 ///< range older than this at a frame is unused
  double range_chi2_multiplier{3.0};           ///< range gate (floor steps, obstacles fail it)
  double diverge_max_position_sigma_m{50.0};   ///< position std above this = diverged
  double diverge_max_speed_m_s{30.0};          ///< speed above this = diverged
  int diverge_starved_frames{40};              ///< frames without any feature update = diverged
  double diverge_chi2_ratio{10.0};             ///< mean normalised innovation above this ...
  int diverge_chi2_frames{10};                 ///< ... for this many frames in a row = diverged
  int converged_after_updates{30};             ///< feature updates before kConverged
};

}  // namespace vn::vio
