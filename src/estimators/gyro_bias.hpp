#pragma once
// Online gyro-bias estimate for the flow estimators. Pure: samples and measurements in, a bias
// vector out; no clocks, no I/O.
//
// Why not image stillness or gravity alone. x/y rotation and translation give the same image
// motion (flow = ω − v/h), so only a still image (v ≈ 0 and ω ≈ 0) says the gyro's mean is bias;
// a hovering multirotor drifts by centimetres per second, so at 1 m its image moves tens of
// mrad/s — ten times a typical bias — and is almost never still. The accelerometer of a
// multirotor reads the thrust direction, not gravity, whenever it accelerates, and the small
// tilts of a hover change at mrad/s — the size of the bias — so "gyro vs accelerometer up"
// learns the hover's own tilting as bias (tried: it made the 5 m runs worse).
//
// What is observable instead is the consistency of three sensors through the kinematics:
//   v̇ = f − g·up (body axes, plus the ω × v term),  u̇p = up × (ω_gyro − b),
//   flow velocity d·(ω_gyro − flow) = v + d·(b_y, −b_x)   (body FLU, raw gyro)
// A bias error makes the predicted tilt drift, the tilt makes the accelerometer-integrated
// velocity drift as g·t²/2, and the flow-measured velocity does not: a 1 mrad/s error shows as
// ~2 cm/s within 2 s. A small Kalman filter on [v_x, v_y, up_x, up_y, b_x, b_y] does this (the
// same information an autopilot's EKF uses). A real steady rotation is in the gyro input and the
// model, so it is not absorbed; fast rotation (large timing and scale errors) skips updates.
// About the optical axis the image itself measures the rotation (translation does not rotate the
// image): gyro − image rotation rate is bias there, used only while that rotation is slow (at a
// 2 rad/s spin a 1 % scale or sync error would look like 20 mrad/s of bias).
// The estimate is bounded to a MEMS gyro's plausible zero-rate offset and is applied only once
// the filter's own uncertainty is small, so the first seconds of flow give the start-up bias.

#include <Eigen/Core>
#include <cstdint>
#include <optional>

#include "core/geometry.hpp"
#include "core/records.hpp"

namespace vn::estimators {

/// Tuning of the gyro-bias estimate; none of it depends on a particular gyro's bias value.
struct GyroBiasOptions {
  bool enabled{true};                 ///< false: the bias stays zero
  double max_bias_rad_s{0.035};       ///< bound per axis (2°/s: above a calibrated MEMS offset)
  double prior_bias_std_rad_s{0.01};  ///< initial uncertainty of the horizontal bias
  double apply_std_rad_s{0.006};      ///< horizontal bias applied once its std is below this
  double accel_noise{0.03};  ///< specific-force noise + model error (vibration, drag) [m/s²/√Hz]
  double tilt_noise{0.002};  ///< gyro angle random walk + model error [rad/√s]
  double bias_walk{5e-5};    ///< bias random walk [rad/s/√s] (temperature drift)
  double velocity_noise_m_s{0.005};    ///< flow velocity noise per frame, floor [m/s]
  double velocity_noise_per_m{0.005};  ///< ... plus this per metre of distance (5 mrad/s)
  double max_update_rate_rad_s{0.6};   ///< no velocity update while |ω| exceeds this
  double innovation_gate_sigma{4.0};   ///< velocity updates beyond this many σ are dropped
  double axis_tau_s{30.0};  ///< longest time constant of the optical-axis term (a running mean)
  double axis_tau_start_s{0.2};     ///< its shortest time constant (a running mean from the start)
  double axis_max_rate_rad_s{0.5};  ///< optical-axis term only below this rate [rad/s]
  double axis_min_learned_s{1.0};   ///< optical-axis bias applied after this much learning
};

/// Estimates the gyro bias (body FLU, rad/s): horizontal axes from IMU + flow velocity
/// kinematics, the optical axis from the image rotation. Not thread-safe.
class GyroBiasEstimator {
 public:
  explicit GyroBiasEstimator(GyroBiasOptions options = {});

  /// Feeds one IMU sample (strictly increasing time; others are ignored): prediction.
  void add_imu(const ImuSample& sample);
  /// A velocity measured from one frame interval's flow with the RAW gyro, body FLU x/y [m/s]
  /// (= v + d·(b_y, −b_x)), `distance_m` the flow scale, `lag_s` how long before the newest IMU
  /// sample the interval's middle was (its acceleration over that lag is allowed for).
  void add_flow_velocity(const Vec2& v_raw_flu, double distance_m, double lag_s);
  /// One frame interval's rotation about the optical axis: raw gyro integral over it (body
  /// FLU, rad) and the camera rotation the image measured about +axis (rad).
  void add_axis_rotation(double dt_s, const Vec3& gyro_delta_rad, double image_axis_rot_rad,
                         const Vec3& axis_body);
  /// Current bias [rad/s], body FLU; each part zero until it is known well enough.
  [[nodiscard]] Vec3 bias() const;
  /// Standard deviation of the horizontal bias estimate [rad/s] (x, y).
  [[nodiscard]] Vec2 horizontal_std() const;
  /// Forgets everything.
  void reset();

 private:
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  void init_filter(const Vec3& up);

  GyroBiasOptions options_;
  Vec6 x_{Vec6::Zero()};  // v_x, v_y [m/s], up_x, up_y, b_x, b_y [rad/s]
  Mat6 P_{Mat6::Zero()};
  bool filter_init_{false};
  bool has_velocity_{false};  // v has been measured at least once
  std::optional<int64_t> last_imu_ns_;
  Vec3 last_gyro_{Vec3::Zero()};
  Vec2 last_accel_h_{Vec2::Zero()};  // horizontal body acceleration of the model [m/s²]
  double bias_axis_{0.0};            // along axis_
  Vec3 axis_{Vec3::Zero()};
  double axis_learned_s_{0.0};
};

}  // namespace vn::estimators
