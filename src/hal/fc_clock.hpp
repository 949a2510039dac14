#pragma once
// The flight controller's clock as seen from here: maps FC timestamps (time_usec /
// time_boot_ms) to local monotonic ns. Implemented by the MAVLink TIMESYNC filter; drivers that
// stamp FC-originated samples (RAW_IMU, DISTANCE_SENSOR) only depend on this interface.

#include <cstdint>
#include <mutex>
#include <optional>

namespace vn::hal {

/// FC time → local time.
class FcClockMap {
 public:
  virtual ~FcClockMap() = default;
  /// Local monotonic ns of an FC timestamp in microseconds since FC boot, or nullopt while the
  /// offset is not known (no TIMESYNC converged yet).
  [[nodiscard]] virtual std::optional<int64_t> fc_us_to_local_ns(uint64_t fc_us) const = 0;
};

/// A fixed offset (local_ns = fc_us·1000 + offset_ns), settable at run time; for tests and for
/// wiring before the real TIMESYNC filter exists. Thread-safe.
class FixedFcClockMap final : public FcClockMap {
 public:
  FixedFcClockMap() = default;
  explicit FixedFcClockMap(int64_t offset_ns) : offset_ns_(offset_ns) {}
  /// Sets the offset [ns]; nullopt makes the map unknown again.
  void set_offset_ns(std::optional<int64_t> offset_ns) {
    std::lock_guard lock(mutex_);
    offset_ns_ = offset_ns;
  }
  [[nodiscard]] std::optional<int64_t> fc_us_to_local_ns(uint64_t fc_us) const override {
    std::lock_guard lock(mutex_);
    if (!offset_ns_) return std::nullopt;
    return static_cast<int64_t>(fc_us) * 1000 + *offset_ns_;
  }

 private:
  mutable std::mutex mutex_;
  std::optional<int64_t> offset_ns_;
};

}  // namespace vn::hal
