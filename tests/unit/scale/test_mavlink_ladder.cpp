#include <gtest/gtest.h>

#include "core/time.hpp"
#include "scale/mavlink_ladder.hpp"

namespace vn::scale {
namespace {

TEST(MavlinkLadder, NothingKnownIsTheStaticRungLabelledStatic) {
  const MavlinkLadder ladder;
  const ScalePick p = ladder.pick(10 * kNsPerSec);
  EXPECT_DOUBLE_EQ(p.distance_m, 1.5);
  EXPECT_DOUBLE_EQ(p.quality_multiplier, 0.2);
  EXPECT_EQ(p.source, ScaleSourceKind::kStatic);  // not "baro"
  EXPECT_EQ(ladder.rung(10 * kNsPerSec), LadderRung::kStatic);
}

TEST(MavlinkLadder, FreshRelativeAltIsTheTopRung) {
  MavlinkLadder ladder;
  ladder.on_vfr_hud(1 * kNsPerSec, 120.0);
  ladder.on_vfr_hud(2 * kNsPerSec, 125.0);
  ladder.on_global_position_int(2 * kNsPerSec, 4.2);
  const ScalePick p = ladder.pick(3 * kNsPerSec);
  EXPECT_DOUBLE_EQ(p.distance_m, 4.2);
  EXPECT_DOUBLE_EQ(p.quality_multiplier, 0.7);
  EXPECT_EQ(p.source, ScaleSourceKind::kBaro);
}

TEST(MavlinkLadder, StaleRelativeAltFallsToVfrHudRelativeToTakeoff) {
  MavlinkLadder ladder;
  ladder.on_vfr_hud(1 * kNsPerSec, 120.0);  // take-off altitude
  ladder.on_global_position_int(1 * kNsPerSec, 0.0);
  ladder.on_vfr_hud(4 * kNsPerSec, 123.5);
  // relative_alt is 3 s old (≥ 2 s): next rung.
  const ScalePick p = ladder.pick(4 * kNsPerSec);
  EXPECT_EQ(ladder.rung(4 * kNsPerSec), LadderRung::kVfrHud);
  EXPECT_DOUBLE_EQ(p.distance_m, 3.5);
  EXPECT_DOUBLE_EQ(p.quality_multiplier, 0.6);
  EXPECT_EQ(p.source, ScaleSourceKind::kBaro);
}

TEST(MavlinkLadder, GpsNeedsA3dFixGoodHdopAndTheOutdoorFlag) {
  LadderOptions indoor;
  MavlinkLadder no_flag(indoor);
  no_flag.on_gps_raw(1 * kNsPerSec, 3, 300.0, 0.9);
  no_flag.on_gps_raw(2 * kNsPerSec, 3, 306.0, 0.9);
  EXPECT_EQ(no_flag.pick(2 * kNsPerSec).source, ScaleSourceKind::kStatic);

  LadderOptions outdoor;
  outdoor.outdoor = true;
  MavlinkLadder ladder(outdoor);
  ladder.on_gps_raw(1 * kNsPerSec, 3, 300.0, 0.9);
  ladder.on_gps_raw(2 * kNsPerSec, 3, 306.0, 0.9);
  ScalePick p = ladder.pick(2 * kNsPerSec);
  EXPECT_EQ(p.source, ScaleSourceKind::kGps);
  EXPECT_DOUBLE_EQ(p.distance_m, 6.0);
  EXPECT_DOUBLE_EQ(p.quality_multiplier, 0.4);
  // HDOP 2.5 or a 2D fix: not trusted.
  ladder.on_gps_raw(3 * kNsPerSec, 3, 306.0, 2.5);
  EXPECT_EQ(ladder.pick(3 * kNsPerSec).source, ScaleSourceKind::kStatic);
  ladder.on_gps_raw(4 * kNsPerSec, 3, 306.0, 1.0);
  EXPECT_EQ(ladder.pick(4 * kNsPerSec).source, ScaleSourceKind::kGps);
  ladder.on_gps_raw(5 * kNsPerSec, 2, 306.0, 1.0);
  EXPECT_EQ(ladder.pick(5 * kNsPerSec).source, ScaleSourceKind::kStatic);
}

TEST(MavlinkLadder, PicksAreClampedToThePointThreeToFiftyMetreRange) {
  MavlinkLadder ladder;
  ladder.on_global_position_int(kNsPerSec, -0.4);  // on the ground, baro noise
  EXPECT_DOUBLE_EQ(ladder.pick(kNsPerSec).distance_m, 0.3);
  ladder.on_global_position_int(kNsPerSec + 1, 80.0);
  EXPECT_DOUBLE_EQ(ladder.pick(kNsPerSec + 1).distance_m, 50.0);
}

TEST(MavlinkLadder, MarkTakeoffResetsTheReference) {
  MavlinkLadder ladder;
  ladder.on_vfr_hud(1 * kNsPerSec, 100.0);
  ladder.on_vfr_hud(2 * kNsPerSec, 110.0);  // carried to a hill before take-off
  ladder.mark_takeoff();
  ladder.on_vfr_hud(3 * kNsPerSec, 112.0);
  EXPECT_DOUBLE_EQ(ladder.pick(3 * kNsPerSec).distance_m, 2.0);
}

TEST(MavlinkLadder, EverythingStaleEndsOnStatic) {
  LadderOptions o;
  o.outdoor = true;
  MavlinkLadder ladder(o);
  ladder.on_global_position_int(1 * kNsPerSec, 3.0);
  ladder.on_vfr_hud(1 * kNsPerSec, 103.0);
  ladder.on_gps_raw(1 * kNsPerSec, 3, 103.0, 1.0);
  EXPECT_EQ(ladder.pick(2 * kNsPerSec).source, ScaleSourceKind::kBaro);
  EXPECT_EQ(ladder.pick(3 * kNsPerSec + 1).source, ScaleSourceKind::kStatic);
}

}  // namespace
}  // namespace vn::scale
