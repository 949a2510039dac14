#include "rangefinder/base.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

namespace vn::rangefinder {

RangeSensor::RangeSensor(const Clock& clock, RangeSensorOptions options)
    : clock_(clock), options_(options) {}

RangeSensor::~RangeSensor() {
  stop();
}

void RangeSensor::start() {
  std::lock_guard lock(run_mutex_);
  if (running_) return;
  running_ = true;
  thread_ = std::thread([this] { run(); });
}

void RangeSensor::stop() {
  {
    std::lock_guard lock(run_mutex_);
    if (!running_) return;
    running_ = false;
  }
  run_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void RangeSensor::run() {
  std::unique_lock lock(run_mutex_);
  while (running_) {
    lock.unlock();
    (void)step();
    lock.lock();
    run_cv_.wait_for(lock, std::chrono::nanoseconds(options_.poll_period_ns),
                     [this] { return !running_; });
  }
}

Status RangeSensor::step() {
  bool need_init = false;
  {
    std::lock_guard lock(mutex_);
    need_init = !initialised_;
  }
  if (need_init) {
    auto st = init();
    if (!st) {
      record(tl::unexpected(st.error()));
      return st;
    }
    std::lock_guard lock(mutex_);
    initialised_ = true;
  }
  auto r = measure();
  record(r);
  if (!r) return tl::unexpected(r.error());
  return ok();
}

void RangeSensor::record(const Result<std::optional<RangeReading>>& r) {
  std::lock_guard lock(mutex_);
  if (r) {
    consecutive_errors_ = 0;
    if (r->has_value()) store_locked(**r);
    return;
  }
  ++errors_;
  ++consecutive_errors_;
  last_error_ = r.error().describe();
  // A chip that lost power comes back with its default registers; set it up again rather than
  // reading garbage from an unconfigured device.
  if (initialised_ && consecutive_errors_ >= options_.reinit_after_errors) {
    initialised_ = false;
    ++reinits_;
  }
}

void RangeSensor::publish(const RangeReading& reading) {
  std::lock_guard lock(mutex_);
  initialised_ = true;
  consecutive_errors_ = 0;
  store_locked(reading);
}

void RangeSensor::set_noise_limit(double limit_m) {
  std::lock_guard lock(mutex_);
  options_.noise_limit_m = limit_m;
  if (limit_m <= 0.0) noisy_ = false;
}

void RangeSensor::store_locked(const RangeReading& reading) {
  latest_ = reading;
  ++readings_;
  if (!reading.valid || !std::isfinite(reading.range_m)) return;
  recent_valid_.emplace_back(reading.t_sample_ns, reading.range_m);
  while (static_cast<int>(recent_valid_.size()) > options_.noise_window_readings ||
         reading.t_sample_ns - recent_valid_.front().first > options_.noise_window_max_ns) {
    recent_valid_.pop_front();
  }
  noise_limit_m_ =
      std::max(options_.noise_limit_m, options_.noise_limit_fraction * reading.range_m);
  if (static_cast<int>(recent_valid_.size()) < options_.noise_min_readings) {
    noise_sigma_m_ = std::numeric_limits<double>::quiet_NaN();
    noisy_ = false;  // no verdict: not enough recent readings to call it noisy
    return;
  }
  noise_sigma_m_ = robust_noise_sigma_m(recent_valid_);
  if (options_.noise_limit_m <= 0.0) return;  // check off: σ is still reported
  noisy_ = noisy_ ? !(noise_sigma_m_ < options_.noise_clear_ratio * noise_limit_m_)
                  : noise_sigma_m_ > noise_limit_m_;
}

double robust_noise_sigma_m(const std::deque<std::pair<int64_t, double>>& readings) {
  std::vector<double> z;
  z.reserve(readings.size());
  for (size_t i = 1; i + 1 < readings.size(); ++i) {
    const auto [t0, r0] = readings[i - 1];
    const auto [t1, r1] = readings[i];
    const auto [t2, r2] = readings[i + 1];
    if (t2 <= t0) continue;
    const double w2 = static_cast<double>(t1 - t0) / static_cast<double>(t2 - t0);
    const double w0 = 1.0 - w2;
    // With independent noise σ on each reading, this offset has σ·sqrt(1 + w0² + w2²).
    const double offset = r1 - (w0 * r0 + w2 * r2);
    z.push_back(std::abs(offset) / std::sqrt(1.0 + w0 * w0 + w2 * w2));
  }
  if (z.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto mid = z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2);
  std::nth_element(z.begin(), mid, z.end());
  return 1.4826 * *mid;  // median absolute deviation → σ for Gaussian noise
}

RangeStatus RangeSensor::latest(int64_t now_ns) const {
  std::lock_guard lock(mutex_);
  RangeStatus s;
  s.reading = latest_;
  s.healthy = initialised_ && consecutive_errors_ < options_.unhealthy_after_errors;
  s.reading_count = readings_;
  s.error_count = errors_;
  s.reinit_count = reinits_;
  s.last_error = last_error_;
  s.noise_sigma_m = noise_sigma_m_;
  s.noise_limit_m = noise_limit_m_;
  s.noisy = noisy_;
  // A noisy sensor's reading is within its limits but not a height anyone should fly on.
  if (noisy_) s.healthy = false;
  if (latest_) {
    s.age_ns = now_ns - latest_->t_sample_ns;
    s.fresh = s.age_ns <= options_.stale_after_ns;
    if (!s.fresh || noisy_) s.reading->valid = false;
  }
  return s;
}

std::string RangeStatus::problem() const {
  if (noisy) {
    return fmt::format("rangefinder noisy: σ {:.2f} m over its recent readings (limit {:.2f} m)",
                       noise_sigma_m, noise_limit_m);
  }
  if (!healthy) {
    return last_error.empty() ? std::string("rangefinder not initialised")
                              : fmt::format("rangefinder failing: {}", last_error);
  }
  if (!reading) return "no range reading yet";
  if (!fresh)
    return fmt::format("no range reading for {:.2f} s", static_cast<double>(age_ns) * 1e-9);
  if (!reading->valid && reading->range_m >= reading->min_range_m &&
      reading->range_m <= reading->max_range_m) {
    return "rangefinder reports no valid return (weak signal)";
  }
  if (!reading->valid) {
    return fmt::format("rangefinder out of range: reads {:.2f} m, usable {:.2f}–{:.2f} m",
                       reading->range_m, reading->min_range_m, reading->max_range_m);
  }
  return {};
}

RangeReading RangeSensor::make_reading(int64_t t_ns, double range_m, bool signal_ok,
                                       int quality) const {
  RangeReading r;
  r.t_sample_ns = t_ns;
  r.range_m = range_m;
  r.min_range_m = min_m_;
  r.max_range_m = max_m_;
  r.valid = signal_ok && range_m >= min_m_ && range_m <= max_m_;
  r.signal_quality = quality;
  return r;
}

}  // namespace vn::rangefinder
