#pragma once
// The auto-flip rule (issue 5 item 6) as a pure function: optical_flow with no rangefinder
// available — neither the companion's nor the FC's relay — runs as optical_flow_degraded, and
// says why. No I/O, no clock: the caller passes what it knows.

#include <string>

#include "core/config.hpp"

namespace vn::autodetect {

/// What the pipeline knows about height sensors right now.
struct RangeAvailability {
  bool companion_healthy{false};  ///< a companion-side rangefinder is healthy and fresh
  bool fc_relay_fresh{false};     ///< the FC's DISTANCE_SENSOR arrives and is fresh
};

/// The mode to actually run.
struct ModeResolution {
  Mode effective{Mode::kOff};  ///< what runs
  bool flipped{false};         ///< effective differs from the requested mode
  std::string reason;          ///< human-readable why (empty when not flipped)
};

/// Applies the auto-flip: only `optical_flow` flips (to `optical_flow_degraded`); every other
/// mode runs as requested. A flipped mode flips back when a rangefinder becomes available.
ModeResolution resolve_mode(Mode requested, const RangeAvailability& ranges);

}  // namespace vn::autodetect
