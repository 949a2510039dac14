#include "rangefinder/sim.hpp"

namespace vn::rangefinder {

SimRangeSensor::SimRangeSensor(std::function<double(int64_t)> truth_m, const Clock& clock,
                               SimRangeOptions options)
    : RangeSensor(clock, options.base),
      truth_m_(std::move(truth_m)),
      options_(options),
      rng_(options.seed) {
  set_limits(options.min_m, options.max_m);
}

SimRangeSensor::~SimRangeSensor() {
  stop();
}

void SimRangeSensor::set_failing(bool failing) {
  failing_.store(failing);
}

Status SimRangeSensor::init() {
  if (failing_.load()) return fail(ErrorCode::kUnavailable, "sim rangefinder: unplugged");
  return ok();
}

Result<std::optional<RangeReading>> SimRangeSensor::measure() {
  if (failing_.load()) return fail(ErrorCode::kIo, "sim rangefinder: no answer");
  const int64_t t = clock_.now_ns();
  std::normal_distribution<double> noise(0.0, options_.noise_sigma_m);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const bool dropped = u(rng_) < options_.dropout_prob;
  const double range = truth_m_(t) + (options_.noise_sigma_m > 0 ? noise(rng_) : 0.0);
  return std::optional<RangeReading>(make_reading(t, range, !dropped, dropped ? 0 : 100));
}

}  // namespace vn::rangefinder
