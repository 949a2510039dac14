#pragma once
// Rangefinders (DESIGN §8): a common base that owns the polling thread, the latest reading, the
// staleness rule and health, so each driver only says how to initialise and measure once.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <limits>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "core/records.hpp"
#include "core/result.hpp"
#include "core/time.hpp"

namespace vn::rangefinder {

/// Timing and health policy shared by every rangefinder.
struct RangeSensorOptions {
  int64_t poll_period_ns{10'000'000};   ///< pause between measurements on the driver thread
  int64_t stale_after_ns{250'000'000};  ///< a reading older than this is reported invalid
  int unhealthy_after_errors{3};        ///< consecutive failures before health goes false
  int reinit_after_errors{5};           ///< consecutive failures before the chip is set up again
  int noise_window_readings{24};        ///< newest valid readings the noise estimate looks at
  int noise_min_readings{12};           ///< fewer (within noise_window_max_ns) give no verdict
  int64_t noise_window_max_ns{2'000'000'000};  ///< older readings are left out of the estimate
  double noise_limit_m{0.10};  ///< robust noise σ above this (and the fraction) = noisy; 0 = off
  double noise_limit_fraction{0.03};  ///< …or above this fraction of the range, if larger
  double noise_clear_ratio{0.7};      ///< noisy clears below this × the limit (hysteresis)
};

/// Robust noise σ [m] of range readings (t_ns, range_m) in time order: each reading's offset
/// from the line through its neighbours (so steady climbs and descents are not noise), scaled
/// to σ and taken as a median (so a step onto a table is not noise either). NaN when fewer than
/// 3 readings.
double robust_noise_sigma_m(const std::deque<std::pair<int64_t, double>>& readings);

/// What the frame loop sees: never blocks, never a stale value presented as valid.
struct RangeStatus {
  std::optional<RangeReading> reading;  ///< newest reading (valid forced false when stale)
  bool fresh{false};                    ///< newest reading exists and is younger than stale_after
  bool healthy{false};                  ///< driver initialised and not failing repeatedly
  int64_t age_ns{-1};                   ///< now − newest t_sample_ns, -1 when none
  uint64_t reading_count{0};            ///< readings produced since start
  uint64_t error_count{0};              ///< failed measurements since start
  uint64_t reinit_count{0};             ///< times the device was set up again after failures
  std::string last_error;               ///< message of the newest failure, empty if none
  double noise_sigma_m{std::numeric_limits<double>::quiet_NaN()};  ///< robust σ, NaN = no verdict
  double noise_limit_m{0.0};  ///< the limit noise_sigma_m was judged against [m]
  bool noisy{false};          ///< noise above the limit: readings are reported invalid

  /// Why the readings cannot be used now (noisy, failing, stale, out of range), or empty.
  [[nodiscard]] std::string problem() const;
};

/// A rangefinder. Drivers implement init() and measure(); the base runs them on its own thread
/// (start/stop) or one step at a time (step) for deterministic tests.
class RangeSensor {
 public:
  RangeSensor(const Clock& clock, RangeSensorOptions options);
  virtual ~RangeSensor();
  RangeSensor(const RangeSensor&) = delete;
  RangeSensor& operator=(const RangeSensor&) = delete;

  /// Short driver name ("tfluna", "lidarlite", "vl53l1x", "relay", "sim").
  [[nodiscard]] virtual std::string_view driver() const = 0;
  /// Positive identification of the device (chip id, valid frames); no configuration writes.
  virtual Status probe() = 0;

  /// Starts the driver thread (init, then measure every poll period). Idempotent.
  void start();
  /// Stops and joins the driver thread. Idempotent; also done by the destructor of subclasses.
  void stop();
  /// Runs one init-if-needed + measure cycle on the caller's thread and records the outcome.
  /// Returns the measurement's error, if any. Do not mix with start().
  Status step();
  /// The newest reading and health as of `now_ns`. Never blocks on I/O.
  [[nodiscard]] RangeStatus latest(int64_t now_ns) const;
  /// Sets the noise limit [m] (RangeSensorOptions::noise_limit_m; 0 = no noise check). Thread-safe.
  void set_noise_limit(double limit_m);
  /// latest() at the injected clock's now.
  [[nodiscard]] RangeStatus latest() const { return latest(clock_.now_ns()); }

 protected:
  /// Sets the device up (called before the first measure and after repeated failures).
  virtual Status init() = 0;
  /// One measurement: a reading, nullopt when nothing new is ready yet, or an error.
  virtual Result<std::optional<RangeReading>> measure() = 0;
  /// Builds a reading with this sensor's limits; valid only when inside [min, max].
  [[nodiscard]] RangeReading make_reading(int64_t t_ns, double range_m, bool signal_ok,
                                          int quality) const;
  /// Records a reading produced outside measure() (push-driven sensors such as the relay).
  void publish(const RangeReading& reading);
  /// Sets the usable limits [m] (drivers call this in their constructor).
  void set_limits(double min_m, double max_m) {
    min_m_ = min_m;
    max_m_ = max_m;
  }

  const Clock& clock_;  ///< time source for stamps and staleness

 private:
  void run();
  void record(const Result<std::optional<RangeReading>>& r);
  void store_locked(const RangeReading& reading);  // newest reading + noise verdict (mutex_ held)

  RangeSensorOptions options_;
  double min_m_{0.0};
  double max_m_{0.0};
  mutable std::mutex mutex_;
  std::optional<RangeReading> latest_;
  bool initialised_{false};
  int consecutive_errors_{0};
  uint64_t readings_{0};
  uint64_t errors_{0};
  uint64_t reinits_{0};
  std::string last_error_;
  std::deque<std::pair<int64_t, double>> recent_valid_;  // (t_sample_ns, range_m), oldest first
  double noise_sigma_m_{std::numeric_limits<double>::quiet_NaN()};
  double noise_limit_m_{0.0};
  bool noisy_{false};

  std::mutex run_mutex_;
  std::condition_variable run_cv_;
  bool running_{false};
  std::thread thread_;
};

}  // namespace vn::rangefinder
