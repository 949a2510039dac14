#pragma once
// Time is int64_t nanoseconds on CLOCK_MONOTONIC. Clocks are injected so tests control time.

#include <atomic>
#include <cstdint>

namespace vn {

inline constexpr int64_t kNsPerUs = 1'000;
inline constexpr int64_t kNsPerMs = 1'000'000;
inline constexpr int64_t kNsPerSec = 1'000'000'000;

/// Seconds (double) from nanoseconds.
constexpr double ns_to_s(int64_t t_ns) { return static_cast<double>(t_ns) * 1e-9; }
/// Nanoseconds from seconds, rounded to nearest.
constexpr int64_t s_to_ns(double t_s) {
  return static_cast<int64_t>(t_s * 1e9 + (t_s >= 0 ? 0.5 : -0.5));
}
/// Microseconds (truncating toward zero) from nanoseconds, for wire formats in us.
constexpr int64_t ns_to_us(int64_t t_ns) { return t_ns / kNsPerUs; }

/// Source of monotonic time.
class Clock {
 public:
  virtual ~Clock() = default;
  /// Current monotonic time in nanoseconds.
  [[nodiscard]] virtual int64_t now_ns() const = 0;
};

/// CLOCK_MONOTONIC.
class MonotonicClock final : public Clock {
 public:
  [[nodiscard]] int64_t now_ns() const override;
  /// Process-wide instance for code that has no clock injected.
  static MonotonicClock& instance();
};

/// A clock tests move by hand; thread-safe.
class FakeClock final : public Clock {
 public:
  explicit FakeClock(int64_t start_ns = 0) : now_ns_(start_ns) {}
  [[nodiscard]] int64_t now_ns() const override { return now_ns_.load(std::memory_order_acquire); }
  /// Jump to an absolute time (may go backwards, to test time faults).
  void set_ns(int64_t t_ns) { now_ns_.store(t_ns, std::memory_order_release); }
  /// Move forward by dt_ns.
  void advance_ns(int64_t dt_ns) { now_ns_.fetch_add(dt_ns, std::memory_order_acq_rel); }

 private:
  std::atomic<int64_t> now_ns_;
};

}  // namespace vn
