#pragma once
// The simulated twin of a rangefinder: reads a height function of time (the simulator's world)
// with configurable noise, dropouts and limits, through the same base as the real drivers.

#include <functional>
#include <random>

#include "rangefinder/base.hpp"

namespace vn::rangefinder {

/// Options of the simulated rangefinder.
struct SimRangeOptions {
  RangeSensorOptions base{};   ///< polling / staleness / health
  double min_m{0.2};           ///< usable minimum [m] (TF-Luna-like by default)
  double max_m{8.0};           ///< usable maximum [m]
  double noise_sigma_m{0.01};  ///< Gaussian noise on each reading [m]
  double dropout_prob{0.0};    ///< probability a reading is flagged invalid (weak return)
  uint32_t seed{1};            ///< noise seed, for reproducible runs
};

/// A rangefinder that measures `truth_m(t_ns)`.
class SimRangeSensor final : public RangeSensor {
 public:
  SimRangeSensor(std::function<double(int64_t)> truth_m, const Clock& clock,
                 SimRangeOptions options = {});
  ~SimRangeSensor() override;
  [[nodiscard]] std::string_view driver() const override { return "sim"; }
  Status probe() override { return ok(); }
  /// Makes the next measurements fail (true) or succeed again (false), like an unplugged sensor.
  void set_failing(bool failing);

 protected:
  Status init() override;
  Result<std::optional<RangeReading>> measure() override;

 private:
  std::function<double(int64_t)> truth_m_;
  SimRangeOptions options_;
  std::mt19937 rng_;
  std::atomic<bool> failing_{false};
};

}  // namespace vn::rangefinder
