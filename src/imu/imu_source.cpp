#include "imu/imu_source.hpp"

#include <fmt/format.h>

namespace vn::imu {

void ImuSource::set_sink(Sink sink) {
  std::lock_guard lock(mutex_);
  sink_ = std::move(sink);
}

bool ImuSource::emit(const ImuSample& sample) {
  Sink sink;
  {
    std::lock_guard lock(mutex_);
    if (!recent_ns_.empty() && sample.t_sample_ns <= recent_ns_.back()) {
      ++dropped_;
      detail_ = fmt::format("sample at {} ns not after the previous one at {} ns",
                            sample.t_sample_ns, recent_ns_.back());
      return false;
    }
    recent_ns_.push_back(sample.t_sample_ns);
    while (recent_ns_.size() > health_options_.rate_window) recent_ns_.pop_front();
    ++samples_;
    sink = sink_;
  }
  if (sink) sink(sample);
  return true;
}

void ImuSource::drop(std::string reason) {
  std::lock_guard lock(mutex_);
  ++dropped_;
  detail_ = std::move(reason);
}

ImuHealth ImuSource::health(int64_t now_ns) const {
  std::lock_guard lock(mutex_);
  ImuHealth h;
  h.sample_count = samples_;
  h.dropped_count = dropped_;
  h.detail = detail_;
  if (recent_ns_.size() >= 2) {
    const int64_t span = recent_ns_.back() - recent_ns_.front();
    if (span > 0)
      h.rate_hz = static_cast<double>(recent_ns_.size() - 1) * 1e9 / static_cast<double>(span);
  }
  if (recent_ns_.empty()) {
    if (h.detail.empty()) h.detail = "no samples yet";
    return h;
  }
  h.last_sample_ns = recent_ns_.back();
  const int64_t age = now_ns - h.last_sample_ns;
  if (age > health_options_.stale_after_ns) {
    h.detail = fmt::format("no sample for {} ms", age / 1'000'000);
  } else if (recent_ns_.size() >= 2 && h.rate_hz < health_options_.min_rate_hz) {
    h.detail =
        fmt::format("rate {:.1f} Hz below {:.0f} Hz", h.rate_hz, health_options_.min_rate_hz);
  } else {
    h.healthy = recent_ns_.size() >= 2;
    if (!h.healthy) h.detail = "one sample so far";
  }
  return h;
}

}  // namespace vn::imu
