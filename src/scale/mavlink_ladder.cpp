#include "scale/mavlink_ladder.hpp"

#include <algorithm>
#include <cmath>

namespace vn::scale {

void MavlinkLadder::on_global_position_int(int64_t t_ns, double relative_alt_m) {
  if (!std::isfinite(relative_alt_m)) return;
  relative_alt_ = Timed{t_ns, relative_alt_m};
}

void MavlinkLadder::on_vfr_hud(int64_t t_ns, double alt_m) {
  if (!std::isfinite(alt_m)) return;
  vfr_alt_ = Timed{t_ns, alt_m};
  if (!vfr_takeoff_) vfr_takeoff_ = alt_m;
}

void MavlinkLadder::on_gps_raw(int64_t t_ns, int fix_type, double alt_msl_m, double hdop) {
  if (!std::isfinite(alt_msl_m)) return;
  gps_ok_ = fix_type >= 3 && std::isfinite(hdop) && hdop <= options_.max_hdop;
  if (!gps_ok_) return;  // a bad fix never becomes the take-off reference either
  gps_alt_ = Timed{t_ns, alt_msl_m};
  if (!gps_takeoff_) gps_takeoff_ = alt_msl_m;
}

void MavlinkLadder::mark_takeoff() {
  if (vfr_alt_) vfr_takeoff_ = vfr_alt_->value;
  if (gps_alt_) gps_takeoff_ = gps_alt_->value;
}

bool MavlinkLadder::fresh(const std::optional<Timed>& v, int64_t now_ns) const {
  return v && now_ns - v->t_ns < options_.fresh_ns && now_ns >= v->t_ns - options_.fresh_ns;
}

double MavlinkLadder::clamp(double h) const {
  return std::clamp(h, options_.min_height_m, options_.max_height_m);
}

LadderRung MavlinkLadder::rung(int64_t now_ns) const {
  if (fresh(relative_alt_, now_ns)) return LadderRung::kRelativeAlt;
  if (fresh(vfr_alt_, now_ns) && vfr_takeoff_) return LadderRung::kVfrHud;
  if (options_.outdoor && gps_ok_ && fresh(gps_alt_, now_ns) && gps_takeoff_) {
    return LadderRung::kGps;
  }
  return LadderRung::kStatic;
}

ScalePick MavlinkLadder::pick(int64_t now_ns) const {
  switch (rung(now_ns)) {
    case LadderRung::kRelativeAlt:
      return {clamp(relative_alt_->value), options_.relative_alt_multiplier,
              ScaleSourceKind::kBaro};
    case LadderRung::kVfrHud:
      return {clamp(vfr_alt_->value - *vfr_takeoff_), options_.vfr_hud_multiplier,
              ScaleSourceKind::kBaro};
    case LadderRung::kGps:
      return {clamp(gps_alt_->value - *gps_takeoff_), options_.gps_multiplier,
              ScaleSourceKind::kGps};
    case LadderRung::kStatic:
      break;
  }
  return {clamp(options_.static_height_m), options_.static_multiplier, ScaleSourceKind::kStatic};
}

}  // namespace vn::scale
