#pragma once
// Optical-flow estimators (DESIGN §3, §4, §6): image motion from flow/, gyro over exactly the
// frame interval from imu/time_aligner, height from a rangefinder (`optical_flow`) or from the
// MAVLink scale ladder (`optical_flow_no_range`), aggregated to the output rate.
//
// Output axes. FlowOutput uses the autopilot's sensor-axis convention, body FRD (x forward,
// y right, z down), as PX4's OPTICAL_FLOW_RAD and ArduPilot's OPTICAL_FLOW expect:
//   integrated_x  = flow about body +x [rad] ≈ ∫ωx dt − vy·dt/h   (image +u = body +y)
//   integrated_y  = flow about body +y [rad] ≈ ∫ωy dt + vx·dt/h   (image +v = body −x)
//   integrated_{x,y,z}gyro = ∫(ω − b) dt about the same FRD axes [rad] (NaN when the gyro is
//                   stale), b the online gyro bias (gyro_bias.hpp); the flow itself stays raw
//   flow_rate_z   = image rotation about the optical axis expressed as a rate about body +z
// so a pure rotation gives integrated_x == integrated_xgyro, moving forward gives +y, right
// gives −x. The camera mount (calibration T_body_cam, or the default downward mount, then the
// config's mount_rpy_deg in FRD: yaw 90° = image top toward the right wing) is applied before.
// flow_distance_m is the distance from the camera to the ground along its optical axis (the
// range, for a camera aligned with the rangefinder; tilt is compensated for any misalignment);
// extras["height_m"] holds the vertical height. Body-frame velocity from an output (FRD, m/s):
//   vx = d·(integrated_y − integrated_ygyro)/dt,  vy = −d·(integrated_x − integrated_xgyro)/dt.
// sync_offset_ms: |camera-IMU timing residual| from the image rotation about the optical axis vs
// the gyro (imu/sync_quality.hpp); empty until that rotation has varied enough to measure it.

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string_view>

#include "estimators/base.hpp"
#include "estimators/gyro_bias.hpp"
#include "flow/flow_processor.hpp"
#include "imu/sync_quality.hpp"
#include "imu/time_aligner.hpp"

namespace vn::estimators {

/// Tuning of the flow estimators (config fields are copied in by from_params()).
struct OpticalFlowOptions {
  flow::FlowOptions flow;           ///< the image processor
  imu::TimeAlignerOptions aligner;  ///< the IMU ring
  GyroBiasOptions gyro_bias;        ///< online gyro bias removed from the reported gyro
  imu::SyncQualityOptions sync;     ///< camera-IMU sync meter (image vs gyro rotation)
  /// The sync meter is evaluated this often (it costs a few ms; the offset changes slowly).
  int64_t sync_measure_period_ns{2'000'000'000};
  int64_t imu_history_ns{5'000'000'000};   ///< IMU kept for the sync meter's observations
  double sync_max_cross_rate_rad_s{0.15};  ///< sync meter skips frames rotating faster off-axis
  double output_rate_hz{20.0};             ///< config output_rate_hz: target rate of outputs [Hz]
  /// Shortest output window [ns]: ArduPilot's EKF3 drops flow samples closer than 50 ms
  /// (sensorIntervalMin_ms); from_params() sets 0 for PX4/iNav, which accumulate any rate.
  int64_t min_output_spacing_ns{50'000'000};
  double frame_jitter_allowance{0.03};    ///< frames may run this fraction fast against the floor
  int flow_quality_min{50};               ///< config flow_quality_min: below → degraded
  int64_t range_timeout_ns{500'000'000};  ///< no valid range for this long → stale (degraded)
  int64_t range_invalid_hold_ns{100'000'000};  ///< sensor saying invalid this long → stale now
  int64_t scale_timeout_ns{2'000'000'000};  ///< no-range mode: pick older than this → static rung
  int64_t gyro_wait_ns{70'000'000};         ///< a frame waits this long (frame clock) for late IMU
  int64_t max_frame_gap_ns{250'000'000};    ///< longer gap between frames → processor restarts
  int good_windows_to_converge{5};          ///< consecutive good windows for init → converged
  int good_windows_to_recover{3};           ///< consecutive good windows for degraded → converged
  double max_tilt_rad{0.87};                ///< beyond ~50° tilt the range is not used (stale)
  double attitude_gain{0.5};  ///< complementary filter accel gain [1/s] (tilt for range)
  int64_t attitude_timeout_ns{500'000'000};  ///< external attitude older than this is ignored
  double static_height_m{1.5};               ///< the ladder's static rung (DESIGN §4)
  double static_quality_multiplier{0.2};     ///< its quality multiplier
};

/// Rotation from the camera optical frame to body FLU for flow: the calibration's T_body_cam
/// (or the default downward mount while the calibration is a placeholder), then the config's
/// mount_rpy_deg (roll, pitch, yaw in degrees about body FRD x, y, z).
Mat3 flow_R_body_cam(const EstimatorParams& params);

/// Frames per output (windows are whole frame intervals): of the counts whose window is at least
/// min_spacing_s (less the jitter allowance), the one whose rate is closest to output_rate_hz;
/// ties go to the longer window. E.g. 30 fps at 20 Hz → 2 (15 Hz: one frame, 30 Hz, is both
/// farther and, for ArduPilot, under 50 ms); 60 fps → 3; 25 fps → 1 for PX4 (25 Hz), 2 for
/// ArduPilot (40 ms would be dropped).
int flow_frames_per_output(double frame_period_s, double output_rate_hz, double min_spacing_s,
                           double jitter_allowance = 0.03);

/// Shared machinery of `optical_flow` and `optical_flow_no_range`.
class FlowEstimatorBase : public Estimator {
 public:
  void add_imu(const ImuSample& sample) override;
  void add_range(const RangeReading& reading) override;
  void add_scale(const ScalePick& pick, int64_t t_ns) override;
  /// Processes the frame now; the IMU for its interval should have been fed already (else the
  /// frame waits up to gyro_wait_ns and its output comes one frame later).
  std::optional<EstimatorOutput> add_frame(const Frame& frame) override;
  [[nodiscard]] EstimatorState state() const override { return state_; }
  void reset() override;
  /// The flow processor's current features, in the newest frame it processed.
  [[nodiscard]] std::optional<FeatureView> tracked_features() const override;

  /// Optional attitude from the flight controller (q_world_body, FLU body, world z up), used
  /// for range tilt compensation instead of the internal gyro/accel filter while fresh.
  void add_attitude(int64_t t_ns, const Quat& q_world_body);
  /// Tilt-compensation attitude currently used (internal filter or the latest external one).
  [[nodiscard]] Quat attitude() const { return q_world_body_; }
  /// Rotation applied to camera-derived flow into FRD (identity for the default mount).
  [[nodiscard]] const Mat3& R_frd_sensor() const { return R_frd_sensor_; }
  /// The options in use.
  [[nodiscard]] const OpticalFlowOptions& options() const { return options_; }
  /// Gyro bias currently removed from integrated_{x,y,z}gyro [rad/s], body FLU.
  [[nodiscard]] Vec3 gyro_bias() const { return gyro_bias_.bias(); }

 protected:
  FlowEstimatorBase(bool use_rangefinder, const CameraCalibration& camera, const Mat3& R_body_cam,
                    OpticalFlowOptions options, flow::FlowProcessor processor);
  /// Reads output_rate_hz, flow_quality_min from the config.
  static OpticalFlowOptions from_params(const EstimatorParams& params, OpticalFlowOptions base);

 private:
  struct PendingFrame {
    int64_t t0_cam_ns{0};
    int64_t t1_cam_ns{0};
    flow::FlowMeasurement m;
  };
  struct Window {
    int64_t t0_cam_ns{0};
    int64_t t1_cam_ns{0};
    int64_t dt_ns{0};
    Vec3 flow_frd{Vec3::Zero()};  // integrated flow about FRD axes [rad]
    Vec3 gyro_frd{Vec3::Zero()};  // integrated gyro about FRD axes [rad]
    Vec2 flow_px{Vec2::Zero()};   // summed image motion (u, v) [px]
    bool gyro_ok{true};
    int quality{255};
    int frames{0};
    int inliers_min{0};
    int tracked_min{0};
  };
  void drain_pending(int64_t now_cam_ns);
  void accumulate(const PendingFrame& f, const std::optional<imu::GyroWindow>& gyro);
  EstimatorOutput emit();
  void update_attitude(const ImuSample& s);
  struct Height {
    double distance_m{-1.0};  // along the optical axis to the ground (the flow scale)
    double height_m{-1.0};    // vertical height above ground
    double quality_multiplier{1.0};
    ScaleSourceKind source{ScaleSourceKind::kRangefinder};
    bool fresh{false};
    bool degraded_source{false};
  };
  [[nodiscard]] Height height_at(int64_t t_imu_ns) const;

  bool use_rangefinder_;
  CameraCalibration camera_;
  OpticalFlowOptions options_;
  flow::FlowProcessor processor_;
  imu::TimeAligner aligner_;
  GyroBiasEstimator gyro_bias_;
  imu::SyncQualityMeter sync_meter_;
  std::optional<int64_t> last_sync_measure_ns_;
  std::optional<imu::SyncQuality> sync_;  // latest measurement (kept until a new one)
  Mat3 R_frd_sensor_;                     // camera-derived flow (sensor axes) → body FRD
  Mat3 R_frd_flu_;
  Mat3 R_body_cam_;  // camera optical frame → body FLU

  EstimatorState state_{EstimatorState::kInit};
  int good_streak_{0};
  std::optional<int64_t> prev_frame_ns_;
  int features_camera_id_{0};    // camera of the frame at prev_frame_ns_ (the live view's points)
  double frame_period_ns_{0.0};  // smoothed frame interval (0 = none yet)
  std::deque<PendingFrame> pending_;
  std::optional<Window> window_;

  std::optional<RangeReading> last_range_;
  std::optional<int64_t> range_invalid_since_ns_;  // first invalid reading after last_range_
  std::optional<std::pair<ScalePick, int64_t>> last_scale_;
  Quat q_world_body_{Quat::Identity()};
  bool attitude_init_{false};
  int64_t last_imu_ns_{0};
  std::optional<int64_t> external_attitude_ns_;
};

/// `optical_flow`: flow scaled by a rangefinder (mode optical_flow).
class OpticalFlowEstimator final : public FlowEstimatorBase {
 public:
  static constexpr std::string_view kId = "optical_flow";
  /// Builds it from the config and camera calibration; errors name a bad calibration.
  static Result<std::unique_ptr<OpticalFlowEstimator>> create(const EstimatorParams& params,
                                                              OpticalFlowOptions options = {});
  [[nodiscard]] std::string_view id() const override { return kId; }

 private:
  using FlowEstimatorBase::FlowEstimatorBase;
};

/// `optical_flow_no_range`: flow scaled by the MAVLink height ladder (mode
/// optical_flow_degraded); quality × the rung's multiplier; the static rung → degraded.
class OpticalFlowNoRangeEstimator final : public FlowEstimatorBase {
 public:
  static constexpr std::string_view kId = "optical_flow_no_range";
  /// Builds it from the config and camera calibration; errors name a bad calibration.
  static Result<std::unique_ptr<OpticalFlowNoRangeEstimator>> create(
      const EstimatorParams& params, OpticalFlowOptions options = {});
  [[nodiscard]] std::string_view id() const override { return kId; }

 private:
  using FlowEstimatorBase::FlowEstimatorBase;
};

}  // namespace vn::estimators
