#pragma once
// The deterministic simulator (DESIGN §9): a camera (downward over a textured ground plane, or
// forward inside a room or corridor: SimOptions::scene), IMU and rangefinder, all from one
// smooth trajectory and one seed.
//
// Clocks. The IMU clock is the truth clock: trajectory time τ = (t_imu_ns − start_ns)·1e-9 s.
// Camera stamps follow Kalibr's timeshift_cam_imu: t_imu = t_cam + shift, i.e. a frame stamped
// t_cam shows the world as it was at IMU time t_cam + shift. IMU and range samples are stamped on
// the IMU clock. Frames are stamped start_ns + k/fps on the camera clock.
//
// Frames. World: gravity-aligned, z up, ground plane z = 0. Body: FLU. Camera: optical (x right,
// y down, z forward); the default mount looks down with the image top toward the nose, so image
// +u = body −y and image +v = body −x (DESIGN §6): flying forward moves the ground toward +v.
//
// Exposure. A frame is the instantaneous (global-shutter) view at its stamp; with motion blur on,
// sub-frames are spread over [stamp − exposure/2, stamp + exposure/2], so the truth at the stamp
// is the blur's centroid. Frame 0's true_flow_px is measured against a virtual frame one period
// before it (there is no previous frame).
//
// File trajectories hold their end poses outside the file's span; the run is shortened so that
// frames (shifted by timeshift_cam_imu_s) stay inside it at the end; with a negative shift the
// first frames show the held start pose.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "sim/camera_model.hpp"
#include "sim/imu_model.hpp"
#include "sim/range_model.hpp"
#include "sim/renderer.hpp"
#include "sim/scene.hpp"
#include "sim/texture.hpp"
#include "sim/trajectory.hpp"

namespace vn::sim {

/// Everything a simulation run depends on; same options (seed included) → identical output.
struct SimOptions {
  uint64_t seed{1};                   ///< seeds IMU, range and image noise streams
  std::string trajectory{"figure8"};  ///< built-in name (make_builtin_trajectory) or file:<path>
  double duration_s{20.0};            ///< run length [s] (file trajectories: clipped to the file)
  double height_m{1.5};               ///< nominal height above ground [m], 0.3..10
  double speed_m_s{1.0};              ///< peak horizontal speed [m/s], 0..5
  double yaw_rate_rad_s{1.0};         ///< yaw_spin rate / aggressive peak yaw rate [rad/s], |.|<=4
  double camera_fps{30.0};            ///< frame rate [Hz]
  CameraIntrinsics camera;            ///< intrinsics and radtan distortion
  Iso3 T_body_cam{default_T_body_cam()};  ///< camera mount; default looks down, top = nose
  double imu_rate_hz{400.0};              ///< IMU rate [Hz], 200..1000
  double timeshift_cam_imu_s{0.0};        ///< Kalibr convention: t_imu = t_cam + shift [s]
  ImuNoiseOptions imu;                    ///< IMU noise densities and initial biases
  RangeOptions range;                     ///< rangefinder model
  TextureOptions texture;                 ///< ground texture (procedural or an image file)
  SceneOptions scene;                     ///< ground plane only (default), room or corridor
  RenderOptions render;                   ///< pixel noise, motion blur
  double file_knot_dt_s{0.05};            ///< file trajectories: spline knot spacing [s]
  bool file_attitude{false};              ///< file: true = file rotations, false = tilt into accel
  int64_t start_ns{1'000'000'000};        ///< first timestamp; nonzero so "0" bugs show
};

/// Checks every field; the error names the first bad one ("camera_fps: ..."). Whether the
/// trajectory stays inside a room / corridor is checked by Simulator::create.
Status validate(const SimOptions& options);

/// True state of the vehicle at one time (plus, for frames, the true image flow).
struct GroundTruth {
  int64_t t_ns{0};                      ///< IMU/truth clock time of this state [ns]
  Iso3 T_world_body{Iso3::Identity()};  ///< pose
  Vec3 v_world_m_s{Vec3::Zero()};       ///< velocity in world [m/s]
  Vec3 omega_body_rad_s{Vec3::Zero()};  ///< angular rate in body [rad/s]
  double height_m{0.0};                 ///< body height above the ground plane [m]
  Vec2 true_flow_px{Vec2::Zero()};      ///< frames: mean image flow since the previous frame
  Vec3 accel_world_m_s2{Vec3::Zero()};  ///< acceleration in world [m/s^2]
};

/// One rendered frame and the truth at the instant it shows.
struct SimFrame {
  Frame frame;        ///< t_exposure_ns is the camera-clock stamp
  GroundTruth truth;  ///< at IMU time frame stamp + timeshift; true_flow_px vs the previous frame
};

/// An IMU sample together with the biases that were in it.
struct ImuTruthSample {
  ImuSample sample;                    ///< what the IMU reported
  Vec3 gyro_bias_rad_s{Vec3::Zero()};  ///< true gyro bias in the sample
  Vec3 accel_bias_m_s2{Vec3::Zero()};  ///< true accel bias in the sample
};

/// Streams frames, IMU and range readings in time order; each stream advances independently.
class Simulator {
 public:
  /// Validates the options (errors name the field), builds the trajectory, texture and scene;
  /// in a room or corridor the trajectory (sampled every 0.05 s) must stay
  /// scene.trajectory_margin_m inside every face (the error names the face's field).
  static Result<Simulator> create(const SimOptions& options);
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;
  ~Simulator();

  /// Renders the next camera frame; nullopt once its stamp would pass end_ns().
  std::optional<SimFrame> next_frame();
  /// All IMU samples with t <= t_ns (and <= end_ns) not yet returned.
  std::vector<ImuSample> imu_until(int64_t t_ns);
  /// Same as imu_until, with the true biases of each sample (for ground-truth files).
  std::vector<ImuTruthSample> imu_truth_until(int64_t t_ns);
  /// All rangefinder readings with t <= t_ns (and <= end_ns) not yet returned.
  std::vector<RangeReading> range_until(int64_t t_ns);
  /// True state at IMU-clock time t_ns (true_flow_px left zero).
  [[nodiscard]] GroundTruth truth_at(int64_t t_ns) const;

  /// Camera-clock stamp of frame k.
  [[nodiscard]] int64_t frame_stamp_ns(uint64_t k) const;
  /// T_world_cam of the frame stamped t_cam_ns (applies the time shift).
  [[nodiscard]] Iso3 T_world_cam_at(int64_t t_cam_ns) const;
  /// Ground point (z = 0) seen at pixel px (ground plane only: walls of a room or corridor are
  /// ignored, so this and the two flow helpers below are for downward-camera runs) in the frame
  /// stamped t_cam_ns; nullopt above horizon.
  [[nodiscard]] std::optional<Vec3> ground_point(const Vec2& px, int64_t t_cam_ns) const;
  /// True flow of one pixel: where the ground point seen at px at t_from appears at t_to minus
  /// px; nullopt if it is not on the ground or leaves the image.
  [[nodiscard]] std::optional<Vec2> true_flow_at(const Vec2& px, int64_t t_cam_from_ns,
                                                 int64_t t_cam_to_ns) const;
  /// Mean true flow over a 9×9 grid on the image centre half (what truth.true_flow_px holds).
  [[nodiscard]] Vec2 mean_true_flow(int64_t t_cam_from_ns, int64_t t_cam_to_ns) const;
  /// Noise-free render of the frame stamped t_cam_ns (CV_8U), for tests and tools.
  [[nodiscard]] cv::Mat render_clean(int64_t t_cam_ns) const;
  /// What the camera sees from an externally given body pose (autopilot in the loop), with the
  /// configured mount and image noise (seeded by `noise_seed`); CV_8U.
  [[nodiscard]] cv::Mat render_pose(const Iso3& T_world_body, uint64_t noise_seed) const;

  /// Camera intrinsics.
  [[nodiscard]] const CameraIntrinsics& camera() const;
  /// Camera mount.
  [[nodiscard]] Iso3 T_body_cam() const;
  /// First timestamp (frames, IMU and range start here).
  [[nodiscard]] int64_t start_ns() const;
  /// Last timestamp any stream may carry.
  [[nodiscard]] int64_t end_ns() const;
  /// The options this simulator runs.
  [[nodiscard]] const SimOptions& options() const;
  /// The trajectory (time in seconds since start_ns on the IMU clock).
  [[nodiscard]] const Trajectory& trajectory() const;
  /// The scene the camera sees (ray casts for ground-truth feature tracks).
  [[nodiscard]] const Scene& scene() const;

 private:
  struct Impl;
  explicit Simulator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Loads and parses a trajectory file (`t tx ty tz qx qy qz qw` per line).
Result<std::vector<PoseSample>> load_pose_file(const std::filesystem::path& path);

/// Runs the whole simulation into an EuRoC/ASL folder (mav0/cam0, imu0, range0,
/// state_groundtruth_estimate0, sensor.yaml files, sim.yaml with the options).
Status write_dataset(const SimOptions& options, const std::filesystem::path& dir);

}  // namespace vn::sim
