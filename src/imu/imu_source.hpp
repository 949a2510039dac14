#pragma once
// IMU sources (DESIGN §2, §5): each delivers ImuSample (body FLU, rad/s, m/s², local monotonic
// time of the measurement) to a sink and reports its rate and health.

#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <string_view>

#include "core/records.hpp"

namespace vn::imu {

/// Standard gravity [m/s²], for mG and g conversions.
inline constexpr double kGravity = 9.80665;

/// Health policy of an IMU source.
struct ImuHealthOptions {
  int64_t stale_after_ns{100'000'000};  ///< no sample for this long = unhealthy
  double min_rate_hz{50.0};             ///< slower than this = unhealthy (too coarse to integrate)
  size_t rate_window{200};              ///< samples the rate is measured over
};

/// What a source reports about itself.
struct ImuHealth {
  double rate_hz{0.0};         ///< measured from sample timestamps over the rate window
  uint64_t sample_count{0};    ///< samples delivered
  uint64_t dropped_count{0};   ///< samples refused (unmapped time, out of order, bus errors)
  int64_t last_sample_ns{-1};  ///< newest delivered sample time, -1 when none
  bool healthy{false};         ///< fresh and fast enough
  std::string detail;          ///< why not healthy, or the newest problem
};

/// Base of every IMU source: sink, rate meter, health.
class ImuSource {
 public:
  using Sink = std::function<void(const ImuSample&)>;
  explicit ImuSource(ImuHealthOptions options = {}) : health_options_(options) {}
  virtual ~ImuSource() = default;
  ImuSource(const ImuSource&) = delete;
  ImuSource& operator=(const ImuSource&) = delete;

  /// Config spelling of the source ("mavlink_raw_imu", "mavlink_scaled_imu2", "bmi088_i2c").
  [[nodiscard]] virtual std::string_view name() const = 0;
  /// Where samples go (e.g. TimeAligner::push). Set before samples flow.
  void set_sink(Sink sink);
  /// Starts the source's own thread, if it has one (push-driven sources have none).
  virtual void start() {}
  /// Stops and joins that thread. Idempotent.
  virtual void stop() {}
  /// Forgets the gyro bias and estimates it again; false when the source keeps no bias (the FC
  /// owns the bias of the IMU it streams).
  virtual bool recalibrate_bias() { return false; }
  /// Rate and health as of `now_ns`.
  [[nodiscard]] ImuHealth health(int64_t now_ns) const;

 protected:
  /// Delivers a sample: updates the rate meter and calls the sink. Out-of-order samples are
  /// dropped (the time aligner needs strictly increasing stamps).
  bool emit(const ImuSample& sample);
  /// Counts a refused sample with the reason.
  void drop(std::string reason);

 private:
  ImuHealthOptions health_options_;
  mutable std::mutex mutex_;
  Sink sink_;
  std::deque<int64_t> recent_ns_;
  uint64_t samples_{0};
  uint64_t dropped_{0};
  std::string detail_;
};

}  // namespace vn::imu
