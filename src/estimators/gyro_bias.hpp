#pragma once
// Online gyro-bias estimate for the flow estimators. Pure: samples and frame intervals in, a
// bias vector out; no clocks, no I/O.
//
// Why not image stillness alone: x/y rotation and translation give the same image motion
// (flow = ω − v/h), so only a still image (v ≈ 0 and ω ≈ 0) tells the gyro's mean is bias. A
// hovering multirotor drifts by centimetres per second, so at 1 m the image moves tens of mrad/s
// — about ten times a typical bias — and is almost never still. Two references are observable
// in flight instead:
//  - gravity, for the axes perpendicular to it: roll/pitch of a flying vehicle stay bounded, so
//    a gyro that keeps turning the predicted "up" away from the accelerometer's is biased
//    (Mahony's integral term). A real steady rotation about a horizontal axis also turns the
//    specific force in the body and is not absorbed. Learning stops while the body rotates fast
//    (manoeuvres tilt the thrust, which the accelerometer reads as "up") or turns about the
//    vertical (a banked turn has a real, steady horizontal rate component).
//  - the image rotation about the optical axis, which translation does not produce: the gyro
//    about that axis minus the image's rotation rate is bias, used only while that rotation is
//    slow (at a 2 rad/s spin a 1 % scale or sync error would look like 20 mrad/s of bias).
// When the whole image is still (translation and rotation ≈ 0 over several frames) the gyro
// mean is bias on every axis; that is used too, mostly on the ground before take-off.
// The estimate is bounded to a MEMS gyro's plausible zero-rate offset and starts with a short
// time constant that lengthens as it learns, so the first seconds give a usable start-up bias.

#include <cstdint>
#include <optional>

#include "core/geometry.hpp"
#include "core/records.hpp"

namespace vn::estimators {

/// Tuning of the gyro-bias estimate; none of it depends on a particular gyro's bias value.
struct GyroBiasOptions {
  bool enabled{true};               ///< false: the bias stays zero
  double max_bias_rad_s{0.035};     ///< bound per axis (2°/s: above a calibrated MEMS offset)
  double tilt_tau_s{1.0};           ///< predicted "up" follows the accelerometer this fast [s]
  /// Bias time constant = seconds learned so far (a running mean: unbiased from the start),
  /// clamped to [tau_start_s, tau_final_s].
  double tau_start_s{2.0};
  double tau_final_s{30.0};  ///< longest time constant (tracks temperature drift) [s]
  double max_rate_rad_s{0.1};       ///< learn from gravity only while |ω| is below this [rad/s]
  double max_vertical_rate_rad_s{0.05};  ///< ... and |ω about the vertical| below this [rad/s]
  double gravity_tolerance{0.05};   ///< ... and |specific force| within this fraction of g
  double releveling_rad{0.05};      ///< tilt disagreement that re-levels instead of learning
  double axis_tau_s{30.0};  ///< longest time constant of the optical-axis term (same schedule)
  double axis_max_rate_rad_s{0.5};  ///< image-rotation term only below this rate [rad/s]
  double still_rate_rad_s{0.01};    ///< image translation and rotation rate below this = still
  double still_min_s{0.5};          ///< stillness must last this long before it is used [s]
  double still_tau_s{0.5};  ///< time constant of the stillness term (its input is the run mean) [s]
  double min_learned_s{1.0};        ///< bias() is zero until this much learning [s]
};

/// Estimates the gyro bias (body FLU, rad/s) from gravity, the image's rotation about the optical
/// axis and image stillness. Not thread-safe.
class GyroBiasEstimator {
 public:
  explicit GyroBiasEstimator(GyroBiasOptions options = {});

  /// Feeds one IMU sample (strictly increasing time; others are ignored).
  void add_imu(const ImuSample& sample);
  /// Feeds one frame interval: gyro integral over it (body FLU, raw, rad), the image-measured
  /// camera rotation about the optical axis (rad, right-handed about +axis) and the image
  /// translation (rad, camera x/y); `axis_body` is the optical axis in body FLU. Invalid image
  /// measurements must not be passed (call still_break() instead).
  void add_frame_interval(double dt_s, const Vec3& gyro_delta_rad, double image_axis_rot_rad,
                          const Vec2& image_shift_rad, const Vec3& axis_body);
  /// An interval without a usable image measurement: ends any stillness run.
  void still_break();
  /// Current bias [rad/s], body FLU; zero until enough has been learned.
  [[nodiscard]] Vec3 bias() const;
  /// Seconds of learning so far (gravity + stillness), for diagnostics.
  [[nodiscard]] double learned_s() const { return learned_s_; }
  /// Forgets everything.
  void reset();

 private:
  void clamp_bias();

  GyroBiasOptions options_;
  Vec3 bias_{Vec3::Zero()};
  Vec3 up_est_{Vec3::UnitZ()};  // world up in body FLU, propagated with the corrected gyro
  bool up_init_{false};
  std::optional<int64_t> last_imu_ns_;
  double learned_s_{0.0};
  double axis_learned_s_{0.0};
  // Stillness run: gyro and time summed over consecutive still intervals.
  Vec3 still_gyro_rad_{Vec3::Zero()};
  double still_s_{0.0};
};

}  // namespace vn::estimators
