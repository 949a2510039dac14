#pragma once
// Camera-IMU time offset (Kalibr timeshift_cam_imu: t_imu = t_cam + shift) and rotation, from
// per-frame board rotations at their real timestamps and the gyro of the same window.
//
// For consecutive frames k, k+1 the camera's mean angular velocity is log(R_ck_ck+1)/dt; the
// gyro integrated over [t_k + s, t_k+1 + s] gives the body's. At each candidate shift s the
// rotation R_cam_imu is solved by Kabsch (with centroids, which absorbs gyro bias) and the cost
// is the RMS of the full-vector residual. Search: a coarse grid then golden-section refine.

#include <cstdint>
#include <vector>

#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::calibration {

/// Orientation of the camera at one frame, on the camera clock.
struct CameraRotationSample {
  int64_t t_ns{0};                     ///< frame capture time (camera clock) [ns]
  Mat3 R_cam_board{Mat3::Identity()};  ///< board-to-camera rotation from the frame's pose
};

/// Search settings.
struct TimeshiftOptions {
  double search_range_s{0.2};    ///< shifts searched in [−range, +range] [s]
  double coarse_step_s{0.002};   ///< grid step before the refine [s]; must be below the cost's
                                 ///< feature width (fast motion ⇒ narrow minima)
  double refine_tol_s{1e-6};     ///< golden-section stops at this bracket width [s]
  bool coarse_grid{true};        ///< false = golden-section over the whole range (the
                                 ///< reference's approach; kept as a baseline, it fails on
                                 ///< fast motion)
  bool remove_gyro_bias{true};   ///< Kabsch with centroids (bias-free); false = pure rotation
  int min_pairs{6};              ///< frame pairs needed [count]
  double min_motion_rad_s{0.2};  ///< RMS camera rate below this cannot observe the shift
  double max_pair_dt_s{0.5};     ///< longer gaps between frames are skipped [s]
};

/// The estimate.
struct TimeshiftResult {
  double timeshift_cam_imu_s{0.0};     ///< t_imu = t_cam + shift [s]
  Mat3 R_cam_imu{Mat3::Identity()};    ///< rotation from the IMU (body) to the camera frame
  Vec3 gyro_bias_rad_s{Vec3::Zero()};  ///< bias the Kabsch centroid implied (body) [rad/s]
  double residual_rad_s{0.0};          ///< RMS of |ω_cam − R ω_imu| at the optimum [rad/s]
  double camera_rate_rms_rad_s{0.0};   ///< RMS camera angular rate (how much motion there was)
  int pairs{0};                        ///< frame pairs used
  int cost_evaluations{0};             ///< how many shifts were scored
};

/// Estimates the shift; errors name what is missing (IMU coverage, motion, pairs).
Result<TimeshiftResult> estimate_timeshift(const std::vector<CameraRotationSample>& frames,
                                           const std::vector<ImuSample>& imu,
                                           const TimeshiftOptions& options);

/// Cost (RMS full-vector residual [rad/s]) at one shift, for diagnostics and tests.
Result<double> timeshift_cost(const std::vector<CameraRotationSample>& frames,
                              const std::vector<ImuSample>& imu, double shift_s,
                              const TimeshiftOptions& options);

/// Rotation integrated from the gyro over [t0_ns, t1_ns] (IMU clock), gyro linearly
/// interpolated between samples: R_b(t0)_b(t1). Error if the samples do not cover the interval.
Result<Mat3> integrate_gyro(const std::vector<ImuSample>& imu, double t0_ns, double t1_ns);

}  // namespace vn::calibration
