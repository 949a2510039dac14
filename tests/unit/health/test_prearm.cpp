#include <gtest/gtest.h>

#include <set>

#include "health/prearm.hpp"

namespace vn::health {
namespace {

constexpr int64_t kSec = 1'000'000'000;

// Inputs where every check of every mode passes; tests break one thing at a time.
PreArmInputs all_good(const std::string& mode) {
  PreArmInputs in;
  in.mode = mode;
  in.now_ns = 100 * kSec;
  in.pipeline_running = true;
  in.last_output_ns = in.now_ns - 50'000'000;
  in.estimator_state = EstimatorState::kConverged;
  in.flow_quality = 200;
  in.rangefinder_healthy = true;
  in.last_range_ns = in.now_ns - 20'000'000;
  in.scale_pick = ScalePick{1.2, 0.7, ScaleSourceKind::kBaro};
  in.scale_pick_ns = in.now_ns - 100'000'000;
  in.intrinsics_loaded = true;
  in.extrinsics_loaded = true;
  in.sync_offset_ms = 4.0;
  in.feature_count = 80;
  in.last_frame_ns = in.now_ns - 40'000'000;
  in.last_imu_ns = in.now_ns - 5'000'000;
  in.last_fc_heartbeat_ns = in.now_ns - 400'000'000;
  in.last_fc_frame_ns = in.now_ns - 10'000'000;
  in.fc_frame_gap_ns = 10'000'000;
  return in;
}

std::vector<std::string> ids_of(const PreArmReport& r) {
  std::vector<std::string> ids;
  for (const auto& c : r.checks) ids.push_back(c.id);
  return ids;
}

const PreArmCheck* find(const PreArmReport& r, const std::string& id) {
  for (const auto& c : r.checks) {
    if (c.id == id) return &c;
  }
  return nullptr;
}

TEST(PreArm, OffHasNoChecksAndIsArmable) {
  PreArmInputs in;  // nothing running at all
  in.mode = "off";
  const auto r = evaluate_prearm(in);
  EXPECT_TRUE(r.checks.empty());
  EXPECT_TRUE(r.armable);
  EXPECT_EQ(r.mode, "off");
}

TEST(PreArm, ChecksPerMode) {
  using V = std::vector<std::string>;
  EXPECT_EQ(ids_of(evaluate_prearm(all_good("optical_flow"))),
            (V{"companion_active", "flow_quality", "rangefinder", "imu", "fc_link"}));
  EXPECT_EQ(ids_of(evaluate_prearm(all_good("optical_flow_degraded"))),
            (V{"companion_active", "flow_quality", "scale_source", "imu", "fc_link"}));
  const V vio{"companion_active",
              "estimator_converged",
              "intrinsics_loaded",
              "extrinsics_loaded",
              "sync_offset",
              "feature_count",
              "imu",
              "fc_link"};
  for (const char* m : {"vio", "vio_openvins", "vio_vins_fusion"})
    EXPECT_EQ(ids_of(evaluate_prearm(all_good(m))), vio) << m;
  const auto hybrid = ids_of(evaluate_prearm(all_good("hybrid_of_plus_vio")));
  EXPECT_EQ(hybrid, (V{"companion_active", "flow_quality", "rangefinder", "imu", "fc_link",
                       "estimator_converged", "intrinsics_loaded", "extrinsics_loaded",
                       "sync_offset", "feature_count"}));
  EXPECT_EQ(std::set<std::string>(hybrid.begin(), hybrid.end()).size(), hybrid.size())
      << "each id once";
  for (const char* m : {"optical_flow", "optical_flow_degraded", "vio", "hybrid_of_plus_vio"}) {
    const auto r = evaluate_prearm(all_good(m));
    EXPECT_TRUE(r.armable) << m;
    for (const auto& c : r.checks)
      EXPECT_EQ(c.severity, CheckSeverity::kOk) << m << " " << c.id << ": " << c.detail;
  }
}

TEST(PreArm, UnknownModeBlocks) {
  const auto r = evaluate_prearm(all_good("warp_drive"));
  ASSERT_EQ(r.checks.size(), 1u);
  EXPECT_EQ(r.checks[0].id, "mode_unknown");
  EXPECT_EQ(r.checks[0].severity, CheckSeverity::kBlocking);
  EXPECT_NE(r.checks[0].detail.find("warp_drive"), std::string::npos);
  EXPECT_FALSE(r.armable);
}

struct Breakage {
  const char* mode;
  const char* check;
  CheckSeverity expect;
  void (*apply)(PreArmInputs&);
};

const Breakage kBreakages[] = {
    {"optical_flow", "companion_active", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.pipeline_running = false; }},
    {"optical_flow", "companion_active", CheckSeverity::kPending,
     [](PreArmInputs& i) { i.last_output_ns.reset(); }},
    {"optical_flow", "companion_active", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_output_ns = i.now_ns - 600'000'000; }},
    {"optical_flow", "flow_quality", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.flow_quality = 49; }},
    {"optical_flow", "flow_quality", CheckSeverity::kPending,
     [](PreArmInputs& i) { i.flow_quality.reset(); }},
    {"optical_flow", "rangefinder", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.rangefinder_healthy = false; }},
    {"optical_flow", "rangefinder", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_range_ns.reset(); }},
    // A rangefinder silent for 0.5 s blocks arming.
    {"optical_flow", "rangefinder", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_range_ns = i.now_ns - 500'000'001; }},
    {"optical_flow_degraded", "scale_source", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.scale_pick.reset(); }},
    {"optical_flow_degraded", "scale_source", CheckSeverity::kBlocking,
     [](PreArmInputs& i) {
       i.scale_pick = ScalePick{1.5, 0.2, ScaleSourceKind::kStatic};
     }},
    {"optical_flow_degraded", "scale_source", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.scale_pick_ns = i.now_ns - 3 * kSec; }},
    {"vio", "estimator_converged", CheckSeverity::kPending,
     [](PreArmInputs& i) { i.estimator_state = EstimatorState::kConverging; }},
    {"vio", "estimator_converged", CheckSeverity::kPending,
     [](PreArmInputs& i) { i.estimator_state = EstimatorState::kInit; }},
    // The same states after a failure (an engine restarted): the failure blocks, by name.
    {"vio", "estimator_converged", CheckSeverity::kBlocking,
     [](PreArmInputs& i) {
       i.estimator_state = EstimatorState::kInit;
       i.estimator_recovering = true;
     }},
    {"vio", "estimator_converged", CheckSeverity::kBlocking,
     [](PreArmInputs& i) {
       i.estimator_state = EstimatorState::kConverging;
       i.estimator_recovering = true;
     }},
    {"vio", "estimator_converged", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.estimator_state = EstimatorState::kDegraded; }},
    {"vio", "estimator_converged", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.estimator_state = EstimatorState::kFailed; }},
    {"vio", "intrinsics_loaded", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.intrinsics_loaded = false; }},
    {"vio", "extrinsics_loaded", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.extrinsics_loaded = false; }},
    {"vio", "sync_offset", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.sync_offset_ms = 30.5; }},
    {"vio", "sync_offset", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.sync_offset_ms = -45.0; }},
    {"vio", "sync_offset", CheckSeverity::kPending,
     [](PreArmInputs& i) { i.sync_offset_ms.reset(); }},
    {"vio", "feature_count", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.feature_count = 19; }},
    {"vio", "feature_count", CheckSeverity::kPending,
     [](PreArmInputs& i) { i.feature_count.reset(); }},
    {"hybrid_of_plus_vio", "rangefinder", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_range_ns = i.now_ns - kSec; }},
    {"hybrid_of_plus_vio", "feature_count", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.feature_count = 3; }},
    {"vio", "imu", CheckSeverity::kBlocking, [](PreArmInputs& i) { i.last_imu_ns.reset(); }},
    {"hybrid_of_plus_vio", "imu", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_imu_ns.reset(); }},
    // IMU silent for just over 0.25 s (a dropout) blocks; so in VIO modes.
    {"optical_flow", "imu", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_imu_ns = i.now_ns - 250'000'001; }},
    // A camera error blocks at once, before frames are overdue.
    {"optical_flow", "companion_active", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.camera_problem = "gone"; }},
    {"vio", "imu", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_imu_ns = i.now_ns - kSec; }},
    {"optical_flow", "fc_link", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_fc_heartbeat_ns.reset(); }},
    // FC heartbeat (1 Hz) missing for over 1.5 s blocks, in every mode.
    {"optical_flow_degraded", "fc_link", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_fc_heartbeat_ns = i.now_ns - 1'500'000'001; }},
    {"vio", "fc_link", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_fc_heartbeat_ns = i.now_ns - 2 * kSec; }},
    // A link streaming at 100 Hz silent for 0.6 s is lost before the heartbeat is overdue.
    {"optical_flow", "fc_link", CheckSeverity::kBlocking,
     [](PreArmInputs& i) { i.last_fc_frame_ns = i.now_ns - 600'000'000; }},
};

TEST(PreArm, EachCheckFailsOnItsOwnInput) {
  for (const auto& b : kBreakages) {
    auto in = all_good(b.mode);
    b.apply(in);
    const auto r = evaluate_prearm(in);
    EXPECT_FALSE(r.armable) << b.mode << "/" << b.check;
    const auto* c = find(r, b.check);
    ASSERT_NE(c, nullptr) << b.mode << "/" << b.check;
    EXPECT_EQ(c->severity, b.expect) << b.mode << "/" << b.check << ": " << c->detail;
    EXPECT_FALSE(c->detail.empty());
    // Only the broken check changed.
    for (const auto& other : r.checks) {
      if (other.id != b.check) {
        EXPECT_EQ(other.severity, CheckSeverity::kOk)
            << b.mode << "/" << b.check << " broke " << other.id;
      }
    }
  }
}

TEST(PreArm, ThresholdsComeFromOptions) {
  auto in = all_good("optical_flow");
  in.flow_quality = 60;
  PreArmOptions o;
  o.flow_quality_min = 70;
  EXPECT_EQ(find(evaluate_prearm(in, o), "flow_quality")->severity, CheckSeverity::kBlocking);
  o.flow_quality_min = 60;
  EXPECT_EQ(find(evaluate_prearm(in, o), "flow_quality")->severity, CheckSeverity::kOk);
  auto vio = all_good("vio");
  vio.sync_offset_ms = 12.0;
  o.sync_offset_red_ms = 10.0;
  EXPECT_EQ(find(evaluate_prearm(vio, o), "sync_offset")->severity, CheckSeverity::kBlocking);
}

TEST(PreArm, DetailsCarryTheNumbers) {
  auto in = all_good("optical_flow");
  in.flow_quality = 12;
  EXPECT_EQ(find(evaluate_prearm(in), "flow_quality")->detail, "flow quality 12 below the gate 50");
  in = all_good("optical_flow");
  in.last_range_ns = in.now_ns - 750'000'000;
  EXPECT_EQ(find(evaluate_prearm(in), "rangefinder")->detail, "no valid range for 0.75 s");
}

TEST(PreArm, RangefinderDetailSaysWhyThereIsNoValidReading) {
  auto in = all_good("optical_flow");
  in.rangefinder_healthy = false;
  in.rangefinder_problem = "rangefinder noisy: σ 0.23 m over its recent readings (limit 0.10 m)";
  const auto report = evaluate_prearm(in);
  const auto* c = find(report, "rangefinder");
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->severity, CheckSeverity::kBlocking);
  EXPECT_EQ(c->detail,
            "rangefinder not healthy: rangefinder noisy: σ 0.23 m over its recent "
            "readings (limit 0.10 m)");
  in = all_good("optical_flow");
  in.last_range_ns = in.now_ns - 600'000'000;
  in.rangefinder_problem = "rangefinder out of range: reads 20.00 m, usable 0.20–8.00 m";
  EXPECT_EQ(find(evaluate_prearm(in), "rangefinder")->detail,
            "no valid range for 0.60 s: rangefinder out of range: reads 20.00 m, usable "
            "0.20–8.00 m");
}

TEST(PreArm, DetailsNameTheFailedPart) {
  auto in = all_good("optical_flow");
  in.pipeline_running = false;
  in.last_frame_ns = in.now_ns - 1'250'000'000;
  EXPECT_EQ(find(evaluate_prearm(in), "companion_active")->detail, "no camera frame for 1.25 s");
  in.camera_problem = "v4l2:/dev/video0: device gone";
  EXPECT_EQ(find(evaluate_prearm(in), "companion_active")->detail,
            "camera: v4l2:/dev/video0: device gone");
  in = all_good("optical_flow");
  in.last_imu_ns = in.now_ns - 600'000'000;
  EXPECT_EQ(find(evaluate_prearm(in), "imu")->detail, "no IMU sample for 0.60 s");
  in = all_good("optical_flow");
  in.last_fc_heartbeat_ns = in.now_ns - 2'000'000'000;
  EXPECT_EQ(find(evaluate_prearm(in), "fc_link")->detail,
            "no heartbeat from the flight controller for 2.00 s");
  in = all_good("optical_flow");
  in.last_fc_frame_ns = in.now_ns - 700'000'000;
  EXPECT_EQ(find(evaluate_prearm(in), "fc_link")->detail,
            "nothing from the flight controller for 0.70 s");
}

TEST(PreArm, FlowWithoutAnyImuIsArmableButAnImuThatStoppedBlocks) {
  auto in = all_good("optical_flow");
  in.last_imu_ns.reset();  // ArduPilot/iNav without an IMU stream: they use their own gyro
  EXPECT_TRUE(evaluate_prearm(in).armable);
  in.last_imu_ns = in.now_ns - 300'000'000;
  EXPECT_FALSE(evaluate_prearm(in).armable);
}

TEST(PreArm, AnMspLinkHasNoHeartbeatToJudge) {
  auto in = all_good("optical_flow");
  in.last_fc_heartbeat_ns.reset();
  in.last_fc_frame_ns.reset();
  in.fc_link_observable = false;
  const auto report = evaluate_prearm(in);
  const auto* c = find(report, "fc_link");
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->severity, CheckSeverity::kOk);
  EXPECT_NE(c->detail.find("iNav"), std::string::npos);
}

TEST(PreArm, AHeartbeatOnlyLinkIsJudgedByItsHeartbeat) {
  // No telemetry stream: frames arrive once a second, so 0.9 s of quiet is normal.
  auto in = all_good("optical_flow");
  in.fc_frame_gap_ns = 1'000'000'000;
  in.last_fc_heartbeat_ns = in.now_ns - 900'000'000;
  in.last_fc_frame_ns = in.last_fc_heartbeat_ns;
  EXPECT_EQ(find(evaluate_prearm(in), "fc_link")->severity, CheckSeverity::kOk);
  in.last_fc_heartbeat_ns = in.now_ns - 1'600'000'000;
  in.last_fc_frame_ns = in.last_fc_heartbeat_ns;
  EXPECT_EQ(find(evaluate_prearm(in), "fc_link")->severity, CheckSeverity::kBlocking);
}

}  // namespace
}  // namespace vn::health
