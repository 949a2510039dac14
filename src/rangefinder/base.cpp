#include "rangefinder/base.hpp"

#include <chrono>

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
    if (r->has_value()) {
      latest_ = **r;
      ++readings_;
    }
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
  latest_ = reading;
  ++readings_;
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
  if (latest_) {
    s.age_ns = now_ns - latest_->t_sample_ns;
    s.fresh = s.age_ns <= options_.stale_after_ns;
    if (!s.fresh) s.reading->valid = false;
  }
  return s;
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
