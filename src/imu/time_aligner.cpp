#include "imu/time_aligner.hpp"

#include <algorithm>
#include <limits>
#include <vector>

#include "core/time.hpp"

namespace vn::imu {
namespace {

// Linear interpolation of a sample pair at t (t0 < t1, t in [t0, t1]).
Vec3 lerp(const Vec3& a, const Vec3& b, int64_t t0, int64_t t1, int64_t t) {
  const double w = static_cast<double>(t - t0) / static_cast<double>(t1 - t0);
  return a + (b - a) * w;
}

}  // namespace

TimeAligner::TimeAligner(TimeAlignerOptions options) : options_(options) {
  options_.capacity = std::max<size_t>(options_.capacity, 2);
  options_.period_window = std::max<size_t>(options_.period_window, 1);
}

Status TimeAligner::push(const ImuSample& sample) {
  const std::lock_guard lock(mutex_);
  if (!ring_.empty() && sample.t_sample_ns <= ring_.back().t_sample_ns) {
    return fail(ErrorCode::kInvalidArgument,
                "imu sample at {} ns is not after the previous one at {} ns", sample.t_sample_ns,
                ring_.back().t_sample_ns);
  }
  ring_.push_back(sample);
  while (ring_.size() > options_.capacity) ring_.pop_front();
  return ok();
}

int64_t TimeAligner::nominal_period_locked() const {
  if (ring_.size() < 2) return 0;
  const size_t n = std::min(options_.period_window, ring_.size() - 1);
  std::vector<int64_t> dts;
  dts.reserve(n);
  for (size_t i = ring_.size() - n; i < ring_.size(); ++i) {
    dts.push_back(ring_[i].t_sample_ns - ring_[i - 1].t_sample_ns);
  }
  const auto mid = dts.begin() + static_cast<std::ptrdiff_t>(dts.size() / 2);
  std::nth_element(dts.begin(), mid, dts.end());
  return *mid;
}

int64_t TimeAligner::gap_limit_locked() const {
  const int64_t period = nominal_period_locked();
  if (period <= 0) return options_.max_gap_ns;
  const auto scaled = static_cast<int64_t>(options_.max_gap_periods * static_cast<double>(period));
  return std::clamp(scaled, options_.min_gap_ns, options_.max_gap_ns);
}

Result<GyroWindow> TimeAligner::integrate_gyro(int64_t t0_cam_ns, int64_t t1_cam_ns,
                                               double timeshift_cam_imu_s) const {
  if (t1_cam_ns <= t0_cam_ns) {
    return fail(ErrorCode::kInvalidArgument, "frame interval [{}, {}] ns is empty or reversed",
                t0_cam_ns, t1_cam_ns);
  }
  const int64_t shift_ns = s_to_ns(timeshift_cam_imu_s);
  const int64_t a = t0_cam_ns + shift_ns;
  const int64_t b = t1_cam_ns + shift_ns;

  const std::lock_guard lock(mutex_);
  if (ring_.empty() || ring_.back().t_sample_ns < b) {
    return fail(ErrorCode::kUnavailable, "imu has not reached the window end {} ns yet (newest {})",
                b, ring_.empty() ? std::numeric_limits<int64_t>::min() : ring_.back().t_sample_ns);
  }
  if (ring_.front().t_sample_ns > a) {
    return fail(ErrorCode::kNotFound,
                "window start {} ns is older than the oldest imu sample {} ns", a,
                ring_.front().t_sample_ns);
  }
  const auto by_time = [](int64_t t, const ImuSample& s) { return t < s.t_sample_ns; };
  // lo: last sample at or before a; hi: first sample at or after b.
  auto lo = std::upper_bound(ring_.begin(), ring_.end(), a, by_time) - 1;
  auto hi = std::lower_bound(ring_.begin(), ring_.end(), b,
                             [](const ImuSample& s, int64_t t) { return s.t_sample_ns < t; });

  const int64_t gap_limit = gap_limit_locked();
  GyroWindow w;
  w.t0_imu_ns = a;
  w.t1_imu_ns = b;
  Vec3 accel_integral = Vec3::Zero();
  for (auto it = lo; it != hi; ++it) {
    const ImuSample& s0 = *it;
    const ImuSample& s1 = *(it + 1);
    const int64_t hole = s1.t_sample_ns - s0.t_sample_ns;
    w.max_hole_ns = std::max(w.max_hole_ns, hole);
    if (hole > gap_limit) {
      return fail(ErrorCode::kNotFound,
                  "imu gap of {:.1f} ms between {} and {} ns inside the window (limit {:.1f} ms)",
                  static_cast<double>(hole) * 1e-6, s0.t_sample_ns, s1.t_sample_ns,
                  static_cast<double>(gap_limit) * 1e-6);
    }
    const int64_t ta = std::max(a, s0.t_sample_ns);
    const int64_t tb = std::min(b, s1.t_sample_ns);
    if (tb <= ta) continue;
    const double dt = ns_to_s(tb - ta);
    const Vec3 ga = lerp(s0.gyro_rad_s, s1.gyro_rad_s, s0.t_sample_ns, s1.t_sample_ns, ta);
    const Vec3 gb = lerp(s0.gyro_rad_s, s1.gyro_rad_s, s0.t_sample_ns, s1.t_sample_ns, tb);
    const Vec3 aa = lerp(s0.accel_m_s2, s1.accel_m_s2, s0.t_sample_ns, s1.t_sample_ns, ta);
    const Vec3 ab = lerp(s0.accel_m_s2, s1.accel_m_s2, s0.t_sample_ns, s1.t_sample_ns, tb);
    w.delta_angle_rad += 0.5 * (ga + gb) * dt;
    accel_integral += 0.5 * (aa + ab) * dt;
  }
  for (auto it = lo; it != hi + 1; ++it) {
    if (it->t_sample_ns >= a && it->t_sample_ns <= b) ++w.sample_count;
  }
  w.accel_mean_m_s2 = accel_integral / ns_to_s(b - a);
  return w;
}

int64_t TimeAligner::nominal_period_ns() const {
  const std::lock_guard lock(mutex_);
  return nominal_period_locked();
}

int64_t TimeAligner::gap_limit_ns() const {
  const std::lock_guard lock(mutex_);
  return gap_limit_locked();
}

size_t TimeAligner::size() const {
  const std::lock_guard lock(mutex_);
  return ring_.size();
}

int64_t TimeAligner::newest_ns() const {
  const std::lock_guard lock(mutex_);
  return ring_.empty() ? std::numeric_limits<int64_t>::min() : ring_.back().t_sample_ns;
}

void TimeAligner::prune_before(int64_t t_ns) {
  const std::lock_guard lock(mutex_);
  while (ring_.size() >= 2 && ring_[1].t_sample_ns <= t_ns) ring_.pop_front();
}

void TimeAligner::clear() {
  const std::lock_guard lock(mutex_);
  ring_.clear();
}

}  // namespace vn::imu
