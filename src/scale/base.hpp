#pragma once
// A source of height above ground for scaling optical flow when there is no rangefinder.

#include <cstdint>

#include "core/records.hpp"

namespace vn::scale {

/// Anything that can say how high we are, and how much to trust it, at a given time.
class ScaleSource {
 public:
  virtual ~ScaleSource() = default;
  /// The best height pick at monotonic time now_ns (never fails: the last rung is static).
  [[nodiscard]] virtual ScalePick pick(int64_t now_ns) const = 0;
};

}  // namespace vn::scale
