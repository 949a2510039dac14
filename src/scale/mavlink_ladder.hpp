#pragma once
// The MAVLink height ladder (DESIGN §4): the rangefinder-free flow scale from flight-controller
// telemetry, best rung first. Pure: the caller passes each message's values with its local
// monotonic receive/measurement time.
//
//   1. GLOBAL_POSITION_INT.relative_alt, fresh (< 2 s)          → × 0.7, source baro
//   2. VFR_HUD.alt relative to the take-off altitude, fresh       → × 0.6, source baro
//   3. GPS altitude relative to take-off, 3D fix, HDOP ≤ 2, and
//      the operator's outdoor flag, fresh                         → × 0.4, source gps
//   4. static 1.5 m                                               → × 0.2, source static
// Picks are clamped to [0.3, 50] m. The take-off altitude of rungs 2 and 3 is the first value
// seen, or the one captured by mark_takeoff().

#include <cstdint>
#include <optional>

#include "scale/base.hpp"

namespace vn::scale {

/// Tuning of the ladder (DESIGN §4 values).
struct LadderOptions {
  int64_t fresh_ns{2'000'000'000};      ///< a rung's data older than this is not used
  double relative_alt_multiplier{0.7};  ///< rung 1 quality multiplier
  double vfr_hud_multiplier{0.6};       ///< rung 2
  double gps_multiplier{0.4};           ///< rung 3
  double static_multiplier{0.2};        ///< rung 4
  double static_height_m{1.5};          ///< rung 4 height
  double max_hdop{2.0};                 ///< rung 3 needs HDOP at or below this
  bool outdoor{false};                  ///< rung 3 is only used when the operator says outdoors
  double min_height_m{0.3};             ///< clamp floor
  double max_height_m{50.0};            ///< clamp ceiling
};

/// Which rung produced a pick (for logs and tests).
enum class LadderRung { kRelativeAlt, kVfrHud, kGps, kStatic };

/// Keeps the latest value of each telemetry source and picks the best fresh rung.
class MavlinkLadder final : public ScaleSource {
 public:
  explicit MavlinkLadder(LadderOptions options = {}) : options_(options) {}

  /// GLOBAL_POSITION_INT.relative_alt [m] (the wire field is mm).
  void on_global_position_int(int64_t t_ns, double relative_alt_m);
  /// VFR_HUD.alt [m, MSL].
  void on_vfr_hud(int64_t t_ns, double alt_m);
  /// GPS_RAW_INT: fix_type (3 = 3D), altitude [m, MSL] and HDOP (the wire's eph / 100).
  void on_gps_raw(int64_t t_ns, int fix_type, double alt_msl_m, double hdop);
  /// Uses the latest VFR_HUD and GPS altitudes as the take-off reference from now on.
  void mark_takeoff();

  [[nodiscard]] ScalePick pick(int64_t now_ns) const override;
  /// The rung pick(now_ns) uses.
  [[nodiscard]] LadderRung rung(int64_t now_ns) const;

 private:
  struct Timed {
    int64_t t_ns{0};
    double value{0.0};
  };
  [[nodiscard]] bool fresh(const std::optional<Timed>& v, int64_t now_ns) const;
  [[nodiscard]] double clamp(double h) const;

  LadderOptions options_;
  std::optional<Timed> relative_alt_;
  std::optional<Timed> vfr_alt_;
  std::optional<double> vfr_takeoff_;
  std::optional<Timed> gps_alt_;
  std::optional<double> gps_takeoff_;
  bool gps_ok_{false};
};

}  // namespace vn::scale
