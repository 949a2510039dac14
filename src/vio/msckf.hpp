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
// Fields stay grouped by topic: one instance per engine, its padding is no cost.
struct MsckfOptions {                  // NOLINT(clang-analyzer-optin.performance.Padding)
  double gyro_noise_density{1.7e-4};   ///< [rad/s/sqrt(Hz)] white gyro noise
  double accel_noise_density{2.0e-3};  ///< [m/s^2/sqrt(Hz)] white accel noise
  double gyro_random_walk{2.0e-5};     ///< [rad/s^2/sqrt(Hz)] gyro bias drift
  double accel_random_walk{3.0e-3};    ///< [m/s^3/sqrt(Hz)] accel bias drift
  double gravity_m_s2{9.81};           ///< gravity magnitude (world -z)
  int max_clones{11};                  ///< sliding window size (cost grows with its square)
  int clone_every_frames{2};  ///< a clone every Nth frame: the window spans N× longer (scale)
  double clone_parallax_px{
      10.0};  ///< ... or sooner once the image moved this much since (fast low flight)
  int max_features_per_update{60};       ///< features used per update (bounds real-time cost)
  int min_track_length{3};               ///< observations needed to triangulate a track
  double pixel_noise_px{1.0};            ///< feature measurement sigma [px]
  double focal_px{400.0};                ///< converts pixel noise to normalized (engine: camera fx)
  double max_triangulation_rms_px{5.0};  ///< tracks whose triangulation fits worse are dropped
  double min_ray_angle_rad{0.01};        ///< tracks with less parallax are not triangulated
  /// A track whose estimated baseline (first to last clone) is below this many of its sigmas
  /// gets its noise grown by that baseline's sigma over its depth, so an update cannot pin the
  /// speed on a baseline whose direction is noise (0 = off; corridor b: worst seed 2.84 → 1.02 m).
  double unresolved_baseline_sigmas{4.0};
  double unresolved_baseline_max_noise_sigmas{4.0};  ///< cap on that growth, in pixel sigmas
  double chi2_multiplier{1.0};                       ///< scales the 95% chi-square gate (>1 looser)
  /// Feature-update passes, each re-triangulating at the state the last one reached (iterated
  /// EKF; 1 = plain EKF): a track linearised at a wrong scale claims a wrong Jacobian (corridor b
  /// worst seed 1.02 → 0.70 m, none past the 2 m line; 2 and 6 passes were worse there).
  int update_iterations{3};
  bool first_estimate_jacobians{
      false};  ///< FEJ: updates add no yaw information (consistency); not better measured yet
  bool ground_plane{true};            ///< with a range floor, downward tracks lie on it
  double ground_plane_sigma_m{0.05};  ///< how flat the floor is assumed to be [m]
  double ground_plane_min_down{0.7};  ///< camera axis·(−world z) needed to use the floor

  /// A camera not looking down (forward) sees the floor too: tracks judged to lie on it
  /// (MsckfFilter::floor_tracks, without the filter's scale) are held to the range's floor,
  /// so their depth, and the scale, is metric.
  bool ground_plane_tracks{true};
  double ground_plane_member_band{0.05};      ///< floor = tracks within this fraction of its k
  double ground_plane_member_parallax{0.02};  ///< baseline across the ray / distance, to judge
  int ground_plane_member_min_tracks{5};      ///< fewer judged floor tracks = no floor this time

  double min_depth_m{0.1};                 ///< triangulated points nearer than this are rejected
  double max_depth_m{60.0};                ///< farther than this are rejected (no parallax)
  double init_still_accel_std_m_s2{0.15};  ///< accel std below this over the window = still
  double init_window_s{0.5};               ///< IMU window averaged for init [s]
  bool dynamic_init{true};                 ///< allow in-motion init (gravity from accel mean)
  double init_position_sigma_m{1e-3};      ///< initial position std (world origin is arbitrary)
  double init_yaw_sigma_rad{1e-3};         ///< initial yaw std (yaw 0 defines the world x axis)
  double init_velocity_sigma_m_s{0.05};    ///< initial velocity std when still
  double init_velocity_sigma_moving_m_s{1.0};   ///< initial velocity std for in-motion init
  double init_attitude_sigma_rad{0.02};         ///< initial roll/pitch std when still
  double init_attitude_sigma_moving_rad{0.08};  ///< roll/pitch std in motion (accel not gravity)
  double init_gyro_bias_sigma_rad_s{0.01};      ///< initial gyro bias std (in-motion init)
  double init_image_rotation_sigmas{
      3.0};  ///< still init: image rotation against the gyro fitted out, in bias sigmas
  bool dynamic_init_solve{true};      ///< in motion: solve velocity and gravity from the tracks
  double dynamic_init_window_s{1.0};  ///< frames (and IMU) that solve uses [s]
  // A v = 0 ± 1 m/s guess at speed puts the first update's triangulation on a near-zero baseline
  // (tiny depths) whose Jacobian then pins the speed near zero: a corridor joined at 1.4 m/s flew
  // on a 10× small scale after 10 refusals (0.5 s), and was solved 2 s later with more patience.
  // In IMU time, not refusals: there is one solve per frame, so a count would wait 10 s at
  // 20 Hz but 3.3 s at 60 Hz.
  double dynamic_init_patience_s{
      10.0};  ///< in-motion solves retried this long after the first refusal, then v = 0
  double dynamic_init_sigma_scale{3.0};  ///< its sigmas × this (biases, shutter it neglects)
  double dynamic_init_min_velocity_sigma_m_s{0.05};  ///< floor of that velocity sigma
  double dynamic_init_min_attitude_sigma_rad{0.01};  ///< floor of that roll/pitch sigma
  double init_still_gyro_bias_sigma_rad_s{
      0.006};  ///< same, still init: the window may hold a slow turn (the rate update finds it)
  double init_accel_bias_sigma_m_s2{0.1};  ///< initial accel bias std
  bool zupt{true};                         ///< zero-velocity update in a hover/rest
  double zupt_max_disparity_px{1.0};       ///< mean feature motion below this may be still
  double zupt_max_gyro_rad_s{0.08};        ///< bias-corrected rate above this = moving
  double zupt_max_accel_m_s2{0.4};         ///< specific force minus gravity above = moving
  double zupt_max_mean_accel_m_s2{0.1};    ///< same, averaged over the frame: starts of motion
  int zupt_span_frames{10};  ///< image stillness is judged against the frame this many back
  double zupt_max_span_disparity_px{2.5};  ///< derotated motion over that span below = still
  double zupt_span_quantile{0.9};  ///< which feature is judged: near ones (far ones hide creep)
  double zupt_bias_rotation_sigmas{3.0};  ///< image may show this many gyro-bias sigmas of rotation
  int zupt_min_span_features{10};         ///< features seen at both ends of the span needed
  double zupt_chi2_multiplier{1.0};       ///< gate of the zero-velocity test
  double zupt_velocity_sigma_m_s{
      0.05};                         ///< "still" admits a hover's ±5 cm/s (the image test's size)
  bool zupt_release_clones{true};    ///< a long still spell ends having moved: drop older clones
  int zupt_release_min_frames{100};  ///< "long": ZUPTs in a row (a hover's short spells are not)
  double zupt_release_motion_px{
      5.0};  ///< "moved": derotated feature motion over the spell, at zupt_span_quantile
  int zupt_force_after{10};  ///< gate refusals in a row, image still for 2 spans: velocity is wrong
  bool rate_update{true};    ///< a still image span measures the gyro bias against the raw gyro
  double rate_update_translation_px{
      1.5};  ///< image motion a hover's translation may show over a span (that update's noise)
  double rate_update_chi2_multiplier{1.0};    ///< gate of the gyro-bias measurement
  double rate_update_max_gyro_rad_s{0.5};     ///< faster turns: timing errors, not the bias
  double range_sigma_m{0.03};                 ///< rangefinder noise sigma [m]
  double range_max_tilt_rad{0.5};             ///< ignore range when tilted more than this
  double range_max_age_s{0.1};                ///< range older than this at a frame is unused
  double range_chi2_multiplier{3.0};          ///< range gate (floor steps, obstacles fail it)
  int range_relearn_after{10};                ///< rejections in a row before the floor is relearnt
  double diverge_max_position_sigma_m{50.0};  ///< position std above this = diverged
  double diverge_max_speed_m_s{30.0};         ///< speed above this = diverged
  int diverge_starved_frames{40};  ///< frames without an update and with few features = diverged
  int starved_max_features{10};  ///< tracked features below this make an update-less frame starved
  int degraded_starved_frames{5};   ///< frames without an update before kDegraded
  double diverge_chi2_ratio{5.0};   ///< mean chi2/gate of candidates above this ...
  int diverge_chi2_frames{10};      ///< ... for this many updates in a row = diverged
  int converged_after_updates{30};  ///< feature/ZUPT updates before kConverged
  /// ... and no velocity axis's std above this: an update count alone would call a start the
  /// image could not confirm (v = 0 ± 1 m/s) converged, and pre-arm passes on kConverged.
  double converged_max_velocity_sigma_m_s{0.3};
};

/// Mean of the IMU part of the state; body = IMU frame, world gravity-aligned z up.
struct ImuState {
  int64_t t_ns{0};                      ///< IMU-clock time of this state
  Mat3 R_world_body{Mat3::Identity()};  ///< attitude
  Vec3 p_world_m{Vec3::Zero()};         ///< body origin in world [m]
  Vec3 v_world_m_s{Vec3::Zero()};       ///< body velocity in world [m/s]
  Vec3 gyro_bias_rad_s{Vec3::Zero()};   ///< gyro bias (subtracted from the measured rate)
  Vec3 accel_bias_m_s2{Vec3::Zero()};   ///< accel bias (subtracted from the specific force)
};

/// Error-state layout: R = exp(δθ)·R̂ (world-frame rotation error), p, v, bg, ba additive.
inline constexpr int kTheta = 0;
inline constexpr int kPos = 3;
inline constexpr int kVel = 6;
inline constexpr int kBg = 9;
inline constexpr int kBa = 12;
inline constexpr int kImuDim = 15;
inline constexpr int kCloneDim = 6;  ///< per clone: δθ (3) then δp (3)

using Mat15 = Eigen::Matrix<double, kImuDim, kImuDim>;
using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;

/// Mean after integrating one IMU interval of length dt_s with constant body rate and specific
/// force (already bias-corrected): exact for constant rate and body acceleration.
ImuState integrate_imu(const ImuState& state, const Vec3& omega_rad_s, const Vec3& accel_m_s2,
                       double dt_s, double gravity_m_s2);

/// Error-state transition over that interval (closed-form for constant rate, O(dt³) bias terms).
Mat15 imu_transition(const ImuState& state, const Vec3& omega_rad_s, const Vec3& accel_m_s2,
                     double dt_s);

/// Discrete process noise of that interval from the options' noise densities.
Mat15 imu_process_noise(const ImuState& state, const Mat15& phi, double dt_s,
                        const MsckfOptions& options);

/// One stochastic clone: the IMU pose at a camera frame.
struct Clone {
  uint64_t frame_id{0};                 ///< which frame it belongs to
  int64_t t_ns{0};                      ///< IMU-clock time
  Mat3 R_world_body{Mat3::Identity()};  ///< attitude at the frame
  Vec3 p_world_m{Vec3::Zero()};         ///< position at the frame
  Vec3 p_first_world_m{Vec3::Zero()};   ///< position as first estimated (FEJ linearisation)
};

/// Camera pose of a clone: T_world_cam = T_world_body · T_body_cam.
Iso3 camera_pose(const Clone& clone, const Iso3& T_body_cam);

/// Normalized image point of world point p_world seen from clone (fills the Jacobians w.r.t. the
/// clone's [δθ δp] and the point if non-null); nullopt behind the camera.
std::optional<Vec2> project_point(const Clone& clone, const Iso3& T_body_cam, const Vec3& p_world,
                                  Eigen::Matrix<double, 2, 6>* H_clone,
                                  Eigen::Matrix<double, 2, 3>* H_point);

/// A flat floor the point is known to lie on (downward camera + rangefinder).
struct PlanePrior {
  double z_world_m{0.0};  ///< floor height in world
  double weight{1.0};     ///< normalized-pixel sigma / plane sigma (whitens the plane residual)
};

/// Triangulated world point of a track seen from `poses` (T_world_cam) at normalized `xy`:
/// linear initial guess (or the anchor ray on the plane), then Gauss-Newton on anchored inverse
/// depth; nullopt when the geometry is degenerate (no parallax and no plane), the depth is out
/// of range, or the fit is poor.
std::optional<Vec3> triangulate(const std::vector<Iso3>& T_world_cam, const std::vector<Vec2>& xy,
                                double min_depth_m, double max_depth_m, double max_rms_norm,
                                double min_ray_angle_rad,
                                const std::optional<PlanePrior>& plane = std::nullopt);

/// Why the last zero-velocity update was not applied (the numbers are the trace's column).
enum class ZuptRefusal : int {
  kNone = 0,         ///< applied (or not tried yet)
  kGyro = 1,         ///< a gyro sample above zupt_max_gyro_rad_s
  kAccelSample = 2,  ///< an accelerometer sample above zupt_max_accel_m_s2
  kAccelMean = 3,    ///< the frame's mean acceleration above zupt_max_mean_accel_m_s2
  kGate = 4,         ///< the chi-square gate on the velocity
};

/// 95 % quantile of the chi-square distribution with `dof` degrees of freedom.
double chi2_95(int dof);

/// Counters of what the filter did, for diagnostics and tests.
struct FilterStats {
  int feature_updates{0};          ///< updates with at least one feature
  int features_used{0};            ///< features in the last update
  int features_rejected{0};        ///< features failing triangulation or the gate, last update
  int features_rejected_total{0};  ///< features failing triangulation or the gate since init
  int zupt_updates{0};             ///< zero-velocity updates since init
  int zupt_forced{0};              ///< of those, applied through a failed gate (force)
  int range_updates{0};            ///< rangefinder updates since init
  int rate_updates{0};             ///< gyro-bias measurements (still image vs raw gyro) applied
  int rate_rejected{0};            ///< ... refused by their gate
  int plane_features{0};           ///< features of the last update constrained to the floor
  int range_rejected{0};           ///< rangefinder readings failing the gate since init
  double last_chi2_ratio{0.0};     ///< mean chi2/dof of the last feature update
  Vec3 last_update_dv_m_s{Vec3::Zero()};         ///< world velocity change made by the last one
  ZuptRefusal zupt_refused{ZuptRefusal::kNone};  ///< why the last ZUPT test failed
};

/// Why the filter declared itself diverged (empty when it did not).
enum class Divergence { kNone, kCovariance, kInnovation, kStarvation, kVelocity };

/// The MSCKF: IMU error state + sliding window of clones, feature / ZUPT / range updates.
/// Pure: time is what the samples say.
class MsckfFilter {
 public:
  /// A filter with the camera mount used to turn clones into camera poses.
  MsckfFilter(const MsckfOptions& options, const Iso3& T_body_cam);

  /// Sets the state and IMU covariance (drops clones and tracks).
  void initialize(const ImuState& state, const Mat15& covariance);
  /// True once initialize() ran.
  [[nodiscard]] bool initialized() const { return initialized_; }
  /// Integrates the IMU from the state's time up to t_ns (holding the last sample beyond it).
  void propagate(const std::vector<ImuSample>& imu, int64_t t_ns);
  /// Clones the current pose for frame `frame_id` (marginalising the oldest beyond the window).
  void augment(uint64_t frame_id);
  /// Adds this frame's observations, updates with finished tracks (lost, or seen by the clone
  /// about to leave the window); `clone_added` says whether augment() ran for this frame.
  void update_features(uint64_t frame_id, const std::vector<uint64_t>& ids,
                       const std::vector<Vec2>& xy_norm, bool clone_added);
  /// Zero-velocity pseudo-measurement; returns whether it passed its gate and was applied.
  /// With `force`, a gate failure means the filter's velocity is overconfident (the IMU and a
  /// long still image say rest): its covariance is widened along the residual and it is applied.
  bool zero_velocity_update(const std::vector<ImuSample>& imu_since_last_frame, bool force = false);
  /// Gyro bias measured outside the filter (a still image span against the raw gyro), with an
  /// isotropic sigma; returns whether it passed its gate and was applied.
  bool gyro_bias_update(const Vec3& gyro_bias_rad_s, double sigma_rad_s);
  /// Marginalises every clone (and the tracks' observations in them): their relation to the
  /// current pose rests on updates that may have been wrong in a correlated way (a still spell).
  void marginalize_all_clones();
  /// Height over a flat floor from a downward range reading (floor learnt from the first one).
  bool range_update(const RangeReading& reading);
  /// Divergence test after a frame.
  [[nodiscard]] Divergence check_divergence() const;

  /// Current IMU state.
  [[nodiscard]] const ImuState& state() const { return state_; }
  /// Full covariance (15 + 6·clones).
  [[nodiscard]] const MatX& covariance() const { return P_; }
  /// Clones, oldest first.
  [[nodiscard]] const std::deque<Clone>& clones() const { return clones_; }
  /// Counters.
  [[nodiscard]] const FilterStats& stats() const { return stats_; }
  /// Frames in a row without a feature or zero-velocity update.
  [[nodiscard]] int starved_frames() const { return starved_frames_; }
  /// Of those, frames in a row that also had fewer than starved_max_features tracks (blind).
  [[nodiscard]] int feature_starved_frames() const { return feature_starved_frames_; }
  /// Applies an error-state correction to the mean (exposed for tests).
  void inject(const VecX& dx);
  /// Generic EKF update with residual r, Jacobian H (rows × dim) and isotropic noise variance.
  void ekf_update(const MatX& H, const VecX& r, double noise_var);

 private:
  struct Track {
    std::vector<uint64_t> frames;  ///< frame ids (only frames with a clone)
    std::vector<Vec2> xy;          ///< normalized observations
  };
  int clone_index(uint64_t frame_id) const;
  void marginalize_oldest();
  /// Builds the nullspace-projected residual/Jacobian of one track; false if unusable.
  bool feature_jacobian(const Track& track, bool use_plane, MatX& H_out, VecX& r_out) const;
  void update_with_tracks(std::vector<Track>& tracks);
  /// Stacks the tracks' residuals and Jacobians at the current state (QR-compressed to at most
  /// the state's dimension); tracks that no longer triangulate are left out.
  void stack_tracks(const std::vector<const Track*>& tracks, const std::vector<bool>& use_plane,
                    MatX& H, VecX& r) const;
  /// Floor known and the camera looking down at it.
  [[nodiscard]] bool plane_usable() const;
  /// Floor known and the camera not looking down: which of the tracks see the floor.
  [[nodiscard]] std::vector<bool> floor_tracks(const std::vector<Track>& tracks) const;

  MsckfOptions options_;
  Iso3 T_body_cam_;
  bool initialized_{false};
  ImuState state_;
  MatX P_;
  std::deque<Clone> clones_;
  std::unordered_map<uint64_t, Track> tracks_;
  std::optional<ImuSample> last_imu_;
  std::optional<double> floor_z_m_;
  FilterStats stats_;
  int starved_frames_{0};
  int feature_starved_frames_{0};  // update-less frames in a row that also lacked features
  int high_chi2_frames_{0};
  int range_rejected_in_row_{0};
  bool zupt_this_frame_{false};
  // Position and velocity as propagated, before any update: the FEJ linearisation point.
  Vec3 fej_p_world_m_{Vec3::Zero()};
  Vec3 fej_v_world_m_s_{Vec3::Zero()};
};

}  // namespace vn::vio
