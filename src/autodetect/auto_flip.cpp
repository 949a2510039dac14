#include "autodetect/auto_flip.hpp"

namespace vn::autodetect {

ModeResolution resolve_mode(Mode requested, const RangeAvailability& ranges) {
  ModeResolution r;
  r.effective = requested;
  if (requested != Mode::kOpticalFlow) return r;
  if (ranges.companion_healthy || ranges.fc_relay_fresh) return r;
  r.effective = Mode::kOpticalFlowDegraded;
  r.flipped = true;
  r.reason =
      "optical_flow needs a rangefinder but none is available (no healthy companion "
      "rangefinder, no fresh DISTANCE_SENSOR from the flight controller): running "
      "optical_flow_degraded, scaled by the MAVLink height ladder";
  return r;
}

}  // namespace vn::autodetect
