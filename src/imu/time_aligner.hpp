#pragma once
// Pairs camera frame intervals with IMU samples (DESIGN §3 step 2, §5): gyro integrated over
// exactly the shifted frame interval, accelerometer mean over it, and gaps reported as errors.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>

#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::imu {

/// Tuning of the time aligner.
struct TimeAlignerOptions {
  size_t capacity{4096};        ///< samples kept (≈10 s at 400 Hz); older ones fall off the ring
  double max_gap_periods{3.5};  ///< a hole longer than this many nominal sample periods is a gap
  int64_t max_gap_ns{100'000'000};  ///< absolute cap on an acceptable hole (even for slow IMUs)
  int64_t min_gap_ns{2'000'000};    ///< floor, so scheduling jitter on fast IMUs is not a "gap"
  size_t period_window{64};         ///< recent intervals whose median is the nominal sample period
};

/// The IMU over one shifted frame interval.
struct GyroWindow {
  int64_t t0_imu_ns{0};                ///< window start on the IMU clock (t_cam + shift)
  int64_t t1_imu_ns{0};                ///< window end on the IMU clock
  Vec3 delta_angle_rad{Vec3::Zero()};  ///< ∫gyro dt over [t0, t1], body frame [rad]
  Vec3 accel_mean_m_s2{Vec3::Zero()};  ///< time-weighted mean specific force, body frame [m/s²]
  int sample_count{0};                 ///< samples with t0 ≤ t ≤ t1
  int64_t max_hole_ns{0};  ///< longest spacing between the samples used (incl. the brackets)
};

/// A ring of IMU samples answering "what did the gyro do between these two frame times".
/// Thread-safe: one thread may push while another queries.
class TimeAligner {
 public:
  explicit TimeAligner(TimeAlignerOptions options = {});

  /// Appends a sample. Samples must arrive in strictly increasing time; an older or equal
  /// stamp is refused (kInvalidArgument) and the ring is unchanged.
  Status push(const ImuSample& sample);

  /// Gyro integrated over [t0_cam_ns + shift, t1_cam_ns + shift] (Kalibr: t_imu = t_cam +
  /// timeshift_cam_imu_s), linearly interpolated at both ends (trapezoid in between).
  /// Errors: kInvalidArgument when t1 ≤ t0; kUnavailable when the newest sample is older than
  /// the window end (retry once more IMU arrives); kNotFound when the window starts before the
  /// oldest kept sample or a hole inside it exceeds the gap limit. Never a stale value.
  [[nodiscard]] Result<GyroWindow> integrate_gyro(int64_t t0_cam_ns, int64_t t1_cam_ns,
                                                  double timeshift_cam_imu_s) const;

  /// Median spacing of recent samples [ns]; 0 with fewer than two samples.
  [[nodiscard]] int64_t nominal_period_ns() const;
  /// The longest hole accepted inside a window right now [ns].
  [[nodiscard]] int64_t gap_limit_ns() const;
  /// Number of samples held.
  [[nodiscard]] size_t size() const;
  /// Time of the newest sample, or INT64_MIN when empty.
  [[nodiscard]] int64_t newest_ns() const;
  /// Drops every sample older than t_ns except the last one before it (still needed to
  /// interpolate a window starting at t_ns).
  void prune_before(int64_t t_ns);
  /// Forgets every sample.
  void clear();

 private:
  [[nodiscard]] int64_t nominal_period_locked() const;
  [[nodiscard]] int64_t gap_limit_locked() const;

  TimeAlignerOptions options_;
  mutable std::mutex mutex_;
  std::deque<ImuSample> ring_;
};

}  // namespace vn::imu
