#pragma once
// Simulated calibration sessions (test/bench support, not flight code): renders the rasterised
// aprilgrid as the simulator's radtan camera sees it from a moving camera (antialiased, optical
// and motion blur, noise), with matching gyro samples and a known camera-IMU time offset.
//
// Clocks: the truth runs on the IMU clock; a frame exposed at IMU time τ carries the camera
// stamp τ − shift (Kalibr: t_imu = t_cam + timeshift_cam_imu).

#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "calibration/aprilgrid.hpp"
#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "sim/camera_model.hpp"
#include "sim/imu_model.hpp"
#include "sim/rng.hpp"
#include "sim/trajectory.hpp"

namespace vn::calibration::testing {

/// Image formation beyond the geometry.
struct BoardViewOptions {
  int supersample{3};          ///< s × s rays per pixel (area antialiasing)
  double blur_sigma_px{0.5};   ///< Gaussian optical blur [px], 0 = none
  double noise_std{2.0};       ///< additive pixel noise [gray levels]
  int motion_blur_samples{3};  ///< poses averaged over the exposure, 1 = none
  double exposure_s{0.003};    ///< exposure time for motion blur [s]
  double black_level{35.0};    ///< rendered intensity of the board's black [gray]
  double white_level{215.0};   ///< rendered intensity of the board's white [gray]
  double background{110.0};    ///< what rays missing the board see [gray]
};

/// Renders views of a board raster placed at z = 0 of the board frame.
class BoardViewRenderer {
 public:
  BoardViewRenderer(const sim::CameraModel& camera, BoardRaster board,
                    const BoardViewOptions& options);

  /// Image (CV_8UC1) seen from the camera poses T_board_cam spread over the exposure.
  [[nodiscard]] cv::Mat render(const std::vector<Iso3>& T_board_cam_exposure, sim::Rng& rng) const;

 private:
  sim::CameraModel camera_;
  BoardRaster board_;
  BoardViewOptions opt_;
  std::vector<Vec3> rays_;  // supersample rays (x, y, 1), s² per pixel, row-major
};

/// Motion of the camera in front of the board (board frame, z toward the camera).
struct SweepOptions {
  double distance_m{0.55};  ///< mean camera distance from the board [m]
  double lateral_m{0.22};   ///< amplitude of the sideways sweep [m] (gives board tilt)
  double depth_m{0.12};     ///< amplitude of the distance change [m]
  double look_deg{16.0};    ///< amplitude of the look-direction wobble [deg] (moves the
                            ///< board into the image corners)
  double roll_deg{25.0};    ///< amplitude of roll about the optical axis [deg]
  double base_hz{0.35};     ///< base frequency of the sweep [Hz]; fast motion ≈ 2–4
};

/// Camera(body) trajectory of a sweep; the world frame is the board frame.
class BoardSweepTrajectory final : public sim::Trajectory {
 public:
  BoardSweepTrajectory(const AprilGrid& grid, const SweepOptions& options, const Iso3& T_body_cam,
                       uint64_t seed);
  [[nodiscard]] sim::Pva pva(double t) const override;
  [[nodiscard]] Mat3 rotation(double t) const override;
  [[nodiscard]] double span_s() const override { return 1e9; }
  /// T_board_cam at t.
  [[nodiscard]] Iso3 camera_pose(double t) const;

 private:
  [[nodiscard]] Iso3 cam_pose(double t) const;
  Vec3 centre_;
  SweepOptions opt_;
  Iso3 T_body_cam_;
  Iso3 T_cam_body_;
  std::array<double, 12> phase_{};
  std::array<double, 12> freq_{};
};

/// One simulated capture session.
struct SessionOptions {
  AprilGrid grid{6, 6, 0.05, 0.3, 1};  ///< board (a 0.375 m grid)
  sim::CameraIntrinsics camera;        ///< true intrinsics (radtan)
  BoardViewOptions view;               ///< rendering
  SweepOptions sweep;                  ///< motion
  int frames{25};                      ///< frames rendered
  double frame_interval_s{0.1};        ///< nominal spacing [s]
  double frame_jitter_s{0.002};       ///< uniform jitter of each stamp [s] (real stamps are uneven)
  double timeshift_cam_imu_s{-0.03};  ///< true shift [s]
  double imu_rate_hz{200.0};          ///< gyro rate [Hz]
  double imu_margin_s{0.35};          ///< IMU recorded this long before/after the frames [s]
  sim::ImuNoiseOptions imu_noise;     ///< IMU noise
  int px_per_bit{12};                 ///< board raster resolution
  bool render_images{true};           ///< false: poses and IMU only (fast timeshift tests)
};

/// What a session produced, with the truth.
struct Session {
  std::vector<int64_t> t_cam_ns;      ///< camera stamps [ns]
  std::vector<cv::Mat> images;        ///< rendered frames (empty if render_images is false)
  std::vector<Iso3> T_cam_board;      ///< true board pose per frame
  std::vector<ImuSample> imu;         ///< gyro/accel on the IMU clock
  Iso3 T_body_cam{Iso3::Identity()};  ///< true camera mount
  double timeshift_cam_imu_s{0.0};    ///< true shift [s]
  sim::CameraIntrinsics camera;       ///< true intrinsics
};

/// Simulates a session deterministically from a seed (mount rotation drawn from the seed).
Result<Session> simulate_session(const SessionOptions& options, uint64_t seed);

}  // namespace vn::calibration::testing
