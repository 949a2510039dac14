#include "rangefinder/relay.hpp"

#include <algorithm>

namespace vn::rangefinder {

DistanceSensorRelay::DistanceSensorRelay(const hal::FcClockMap* fc_clock, const Clock& clock,
                                         RelayOptions options)
    : RangeSensor(clock, options.base), fc_clock_(fc_clock), options_(options) {}

DistanceSensorRelay::~DistanceSensorRelay() {
  stop();
}

namespace {
constexpr int64_t kFutureToleranceNs = 5 * kNsPerMs;  // clock mapping jitter
}  // namespace

bool DistanceSensorRelay::on_message(const mavlink::DistanceSensor& msg, int64_t arrival_ns) {
  if (msg.orientation != options_.orientation) return false;
  if (options_.sensor_id >= 0 && msg.id != options_.sensor_id) return false;
  int64_t t = arrival_ns;
  if (fc_clock_ != nullptr) {
    // A reading cannot be taken after it arrived: a mapped time in the future means the FC clock
    // jumped and TIMESYNC has not caught up. Kept, it would look fresh for as long as the jump.
    auto mapped = fc_clock_->fc_us_to_local_ns(uint64_t{msg.time_boot_ms} * 1000);
    if (mapped && *mapped <= arrival_ns + kFutureToleranceNs) t = *mapped;
  }
  RangeReading r;
  r.t_sample_ns = t;
  r.range_m = static_cast<double>(msg.current_distance_cm) * 0.01;
  r.min_range_m = static_cast<double>(msg.min_distance_cm) * 0.01;
  r.max_range_m = static_cast<double>(msg.max_distance_cm) * 0.01;
  // signal_quality: 0 = unknown, 1 = invalid … 100 = perfect (MAVLink common.xml).
  r.signal_quality = msg.signal_quality_pct == 0 ? -1 : std::min<int>(msg.signal_quality_pct, 100);
  r.valid = r.max_range_m > r.min_range_m && r.range_m >= r.min_range_m &&
            r.range_m <= r.max_range_m && msg.signal_quality_pct != 1;
  {
    std::lock_guard lock(pending_mutex_);
    last_arrival_ns_ = arrival_ns;
  }
  publish(r);
  return true;
}

Result<std::optional<RangeReading>> DistanceSensorRelay::measure() {
  return std::optional<RangeReading>{};  // readings arrive through on_message
}

Status DistanceSensorRelay::probe() {
  std::lock_guard lock(pending_mutex_);
  const int64_t now = clock_.now_ns();
  if (last_arrival_ns_ && now - *last_arrival_ns_ <= options_.probe_window_ns) return ok();
  return fail(ErrorCode::kNotFound,
              "relay: no downward DISTANCE_SENSOR from the FC in the last {} ms",
              options_.probe_window_ns / kNsPerMs);
}

}  // namespace vn::rangefinder
