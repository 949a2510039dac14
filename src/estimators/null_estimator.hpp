#pragma once
// The `null` estimator: consumes everything, never produces flow or VIO (mode `off`).

#include "estimators/base.hpp"

namespace vn::estimators {

/// Estimator for mode `off`: reports state `off` and an empty output per frame so the pipeline
/// (rate, latency, health) can be exercised without estimating anything.
class NullEstimator final : public Estimator {
 public:
  static constexpr std::string_view kId = "null";

  [[nodiscard]] std::string_view id() const override { return kId; }
  void add_imu(const ImuSample& sample) override;
  void add_range(const RangeReading& reading) override;
  void add_scale(const ScalePick& pick, int64_t t_ns) override;
  std::optional<EstimatorOutput> add_frame(const Frame& frame) override;
  [[nodiscard]] EstimatorState state() const override { return EstimatorState::kOff; }
  void reset() override;

  /// Counters, for tests and diagnostics.
  [[nodiscard]] int64_t frames_seen() const { return frames_; }
  [[nodiscard]] int64_t imu_seen() const { return imu_; }
  [[nodiscard]] int64_t ranges_seen() const { return ranges_; }

 private:
  int64_t frames_{0};
  int64_t imu_{0};
  int64_t ranges_{0};
};

}  // namespace vn::estimators
