// Fault injection through the real service on the simulator: the camera stalls and unplugs, its
// stamps go backwards or repeat, the IMU drops out or bursts, the rangefinder reads out of range
// or noisy. For each: the service stays up, nothing stale (or from a dead sensor) reaches the
// FC, the API's pre-arm report and the heartbeat say what is wrong, and it recovers by itself.
// Detection and recovery times are printed; they are bounded with slack for loaded CI machines
// (the figures themselves go to docs/reliability.md). Waits are hang guards.

#include "fault_rig.hpp"

namespace vn::app::faults {
namespace {

// TBB's pool is invisible to ThreadSanitizer: render serially.
const bool kSerialOpenCv = [] {
  cv::setNumThreads(0);
  return true;
}();

using C = FaultControls::Camera;

TEST(SensorFaults, CameraStallThenUnplugAndReplug) {
  Rig rig;
  ASSERT_TRUE(rig.up());
  nlohmann::json h;
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);

  // Stall: the source is alive, frames stop.
  const int64_t t_stall = rig.clock.now_ns();
  rig.faults.camera = C::kStall;
  auto d = rig.detect(t_stall, "companion_active", "no camera frame");
  ASSERT_TRUE(Rig::reported_within(d, "camera stall", 1.5))
      << "pre-arm never named the stalled camera";
  std::this_thread::sleep_for(1s);
  EXPECT_EQ(rig.flows_since(t_stall + 300 * kNsPerMs), 0) << "flow sent with no camera frames";
  h = get_health(rig.port);
  EXPECT_EQ(h["mode"], "optical_flow") << "a stall must not change the mode";

  int64_t t_back = rig.clock.now_ns();
  rig.faults.camera = C::kNormal;
  ASSERT_TRUE(rig.recover(t_back, "companion_active", "camera stall cleared"));

  // Unplug: the source reports an error, reopening fails until the device is back.
  const int64_t t_unplug = rig.clock.now_ns();
  rig.faults.camera = C::kUnplugged;
  d = rig.detect(t_unplug, "companion_active", "unplugged");
  ASSERT_TRUE(Rig::reported_within(d, "camera unplug", 1.5))
      << "pre-arm never named the camera error";
  std::this_thread::sleep_for(1500ms);
  EXPECT_EQ(rig.faults.camera_errors.load(), 1);
  EXPECT_GE(rig.faults.camera_open_refusals.load(), 2) << "the service stopped trying to reopen";
  EXPECT_EQ(rig.flows_since(t_unplug + 300 * kNsPerMs), 0);
  ASSERT_TRUE(get_health(rig.port).is_object()) << "the API died with the camera";

  t_back = rig.clock.now_ns();
  rig.faults.camera = C::kNormal;
  ASSERT_TRUE(rig.recover(t_back, "companion_active", "camera replugged"));
  EXPECT_GT(rig.flows_since(t_back), 0);
  const auto a = rig.audit(t_stall, rig.clock.now_ns());
  std::printf("[figure] camera faults: %d OPTICAL_FLOW checked, oldest on arrival %.1f ms\n",
              a.flows, a.max_flow_age_ms);
}

TEST(SensorFaults, FrameStampsBackwardsDuplicatedOrFallenBehind) {
  Rig rig;
  ASSERT_TRUE(rig.up());
  nlohmann::json h;
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);

  // Every third frame stamped 150 ms early, then every frame delivered twice: both are dropped
  // (the estimator needs increasing stamps); flow keeps going out from the good frames.
  const int64_t t0 = rig.clock.now_ns();
  rig.faults.camera = C::kBackwards;
  std::this_thread::sleep_for(2s);
  rig.faults.camera = C::kDuplicate;
  std::this_thread::sleep_for(2s);
  rig.faults.camera = C::kNormal;
  const int64_t t1 = rig.clock.now_ns();
  const auto a = rig.audit(t0, t1);
  std::printf("[figure] stamps backwards/duplicated: %d OPTICAL_FLOW in 4 s, oldest %.1f ms\n",
              a.flows, a.max_flow_age_ms);
  EXPECT_GE(a.flows, 20) << "good frames between the bad ones should still give flow";
  EXPECT_EQ(rig.service->running_mode(), Mode::kOpticalFlow);
  ASSERT_TRUE(rig.wait_healthy(10s, &h)) << h.dump(2);

  // The camera's stamps fall 1 s behind (a driver clock step): every output is older than its
  // window, so none may reach the FC, and the heartbeat and pre-arm must not claim the companion
  // is active.
  const int64_t t_shift = rig.clock.now_ns();
  rig.faults.camera_shift_ns = -1 * kNsPerSec;
  rig.faults.camera = C::kShifted;
  const auto d = rig.detect(t_shift, "companion_active", "");
  EXPECT_TRUE(Rig::reported_within(d, "stamps 1 s behind", 1.5))
      << "pre-arm says active while every output is stale";
  std::this_thread::sleep_for(2s);
  EXPECT_EQ(rig.flows_since(t_shift + 200 * kNsPerMs), 0) << "stale flow reached the FC";
  EXPECT_GT(rig.service->pipeline_stats().refused_stale, 0u);

  const int64_t t_back = rig.clock.now_ns();
  rig.faults.camera = C::kNormal;
  ASSERT_TRUE(rig.recover(t_back, "companion_active", "camera stamps on time again"));
  rig.audit(t0, rig.clock.now_ns());
}

TEST(SensorFaults, ImuDropoutAndBurst) {
  Rig rig;
  ASSERT_TRUE(rig.up());
  nlohmann::json h;
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);

  // No samples for 0.5 s.
  const int64_t t_drop = rig.clock.now_ns();
  rig.faults.imu_dropout = true;
  const auto d = rig.detect(t_drop, "imu", "no IMU sample", 500ms);
  rig.faults.imu_dropout = false;
  const int64_t t_end = rig.clock.now_ns();
  std::printf(
      "[figure] IMU dropout 0.5 s: pre-arm blocked after %.2f s (%s), heartbeat left ACTIVE after "
      "%.2f s\n",
      d.prearm_s, d.detail.c_str(), d.heartbeat_s);
  EXPECT_GE(d.prearm_s, 0) << "pre-arm never named the IMU dropout";
  EXPECT_LT(d.prearm_s, 0.5);
  ASSERT_TRUE(rig.recover(t_end, "imu", "IMU dropout over"));

  const auto flows_resume = [&](int64_t t) {
    return wait_for([&] { return rig.flows_since(t) >= 10; }, 15s);
  };
  EXPECT_TRUE(flows_resume(t_end)) << "flow did not resume after the dropout";

  // A burst: 0.4 s of samples held back and delivered in one go, out of cadence.
  const int64_t t_hold = rig.clock.now_ns();
  rig.faults.imu_hold = true;
  const auto d2 = rig.detect(t_hold, "imu", "no IMU sample", 400ms);
  std::this_thread::sleep_until(
      std::chrono::steady_clock::now() +
      std::chrono::nanoseconds(t_hold + 400 * kNsPerMs - rig.clock.now_ns()));
  rig.faults.imu_hold = false;
  const int64_t t_burst = rig.clock.now_ns();
  std::printf("[figure] IMU held 0.4 s: pre-arm blocked after %.2f s (%s)\n", d2.prearm_s,
              d2.detail.c_str());
  EXPECT_GE(d2.prearm_s, 0) << "pre-arm never named the held-back IMU";
  EXPECT_TRUE(flows_resume(t_burst)) << "flow did not resume after the burst";
  std::printf("[figure] IMU burst: 10 OPTICAL_FLOW again %.2f s after the burst\n",
              ns_to_s(rig.clock.now_ns() - t_burst));
  ASSERT_TRUE(rig.recover(t_burst, "imu", "IMU burst delivered"));
  EXPECT_EQ(rig.service->running_mode(), Mode::kOpticalFlow);
  const auto a = rig.audit(t_drop, rig.clock.now_ns());
  std::printf("[figure] IMU faults: %d OPTICAL_FLOW checked, oldest on arrival %.1f ms\n", a.flows,
              a.max_flow_age_ms);
  const auto ps = rig.service->pipeline_stats();
  EXPECT_GT(rig.flows_since(t_hold), 0)
      << "outputs " << ps.outputs << " published " << ps.published << " stale " << ps.refused_stale
      << " imu " << ps.imu_samples << " frames " << ps.frames_estimated << "\n"
      << get_health(rig.port).dump(2);

  // A dropout long enough for the heartbeat to have to say it too (the 0.5 s one above ends
  // as the degraded → CRITICAL hysteresis does).
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);
  const int64_t t_long = rig.clock.now_ns();
  rig.faults.imu_dropout = true;
  const auto dl = rig.detect(t_long, "imu", "no IMU sample", 3s);
  rig.faults.imu_dropout = false;
  ASSERT_TRUE(Rig::reported_within(dl, "IMU dropout (held until both report it)", 1.5));
  ASSERT_TRUE(rig.recover(rig.clock.now_ns(), "imu", "long IMU dropout over"));
  rig.audit(t_long, rig.clock.now_ns());
}

TEST(SensorFaults, RangefinderOutOfRangeThenNoisy) {
  Rig rig;
  ASSERT_TRUE(rig.up());
  nlohmann::json h;
  ASSERT_TRUE(rig.wait_healthy(30s, &h)) << h.dump(2);

  // The ground falls out of range (20 m, the sensor reads to 8 m): readings are invalid.
  const int64_t t_oor = rig.clock.now_ns();
  rig.faults.range_override_m = 20.0;
  const auto d = rig.detect(t_oor, "rangefinder", "");
  ASSERT_TRUE(Rig::reported_within(d, "rangefinder out of range", 1.5))
      << "pre-arm never blocked on an out-of-range rangefinder";
  std::this_thread::sleep_for(1500ms);
  const int64_t t_oor1 = rig.clock.now_ns();
  for (const auto& r : rig.fc().received()) {
    if (r.t_rx_ns < t_oor + 300 * kNsPerMs || r.t_rx_ns > t_oor1) continue;
    EXPECT_EQ(std::get_if<mavlink::DistanceSensor>(&r.msg), nullptr)
        << "DISTANCE_SENSOR sent from an out-of-range reading";
    if (const auto* f = std::get_if<mavlink::OpticalFlow>(&r.msg)) {
      EXPECT_LE(f->ground_distance_m, 0.0f) << "flow carries a distance the sensor cannot measure";
    }
  }
  int64_t t_back = rig.clock.now_ns();
  rig.faults.range_override_m = std::numeric_limits<double>::quiet_NaN();
  ASSERT_TRUE(rig.recover(t_back, "rangefinder", "rangefinder back in range"));

  // Noisy: ±0.4 m on every reading (σ ≈ 0.23 m), all inside the sensor's 0.2–8 m. The
  // rangefinder's noise check calls it noisy: its readings stop reaching the estimator and the
  // FC, pre-arm names it, the flow runs degraded (heartbeat leaves ACTIVE), and it recovers.
  const int64_t t_noise = rig.clock.now_ns();
  rig.faults.range_noise_m = 0.4;
  const auto dn = rig.detect(t_noise, "rangefinder", "noisy");
  ASSERT_TRUE(Rig::reported_within(dn, "noisy rangefinder (±0.4 m)", 1.5))
      << "pre-arm never named the noisy rangefinder";
  std::this_thread::sleep_for(1500ms);
  const int64_t t_noise1 = rig.clock.now_ns();
  int distances_before = 0;
  int distances_after = 0;
  double max_err = 0;
  // Each message is judged by its own sample time (`sample_ns`), not by when it arrived: a reading
  // taken just before the verdict may reach the FC just after the API shows it, when the estimate
  // between the two is slow (2 busy cores under ASan).
  const int64_t t_detected = t_noise + s_to_ns(dn.prearm_s);
  for (const auto& r : rig.fc().received()) {
    if (r.t_rx_ns < t_noise || r.t_rx_ns > t_noise1) continue;
    if (const auto* ds = std::get_if<mavlink::DistanceSensor>(&r.msg)) {
      const int64_t t_sample = sample_ns(*ds);
      ++(t_sample > t_detected ? distances_after : distances_before);
      EXPECT_GE(ds->current_distance_cm, ds->min_distance_cm);
      EXPECT_LE(ds->current_distance_cm, ds->max_distance_cm);
      const auto t = rig.world->truth_at(t_sample);
      max_err = std::max(max_err, std::abs(ds->current_distance_cm / 100.0 - t.height_m));
    }
    if (const auto* f = std::get_if<mavlink::OpticalFlow>(&r.msg);
        f && sample_ns(*f) > t_detected) {
      EXPECT_LE(f->ground_distance_m, 0.0f) << "flow carries a distance from a noisy sensor";
    }
  }
  std::printf(
      "[figure] noisy rangefinder (±0.4 m): %d DISTANCE_SENSOR before detection (max error "
      "%.2f m), %d after\n",
      distances_before, max_err, distances_after);
  EXPECT_EQ(distances_after, 0) << "DISTANCE_SENSOR relayed from a sensor known to be noisy";
  EXPECT_LT(max_err, 0.5) << "a distance beyond the sensor's noise reached the FC";
  ASSERT_TRUE(get_health(rig.port).is_object()) << "the API died with the noisy rangefinder";
  t_back = rig.clock.now_ns();
  rig.faults.range_noise_m = 0.0;
  ASSERT_TRUE(rig.recover(t_back, "rangefinder", "rangefinder noise gone"));
  rig.audit(t_oor, rig.clock.now_ns());

  // The operator turns the check off (rangefinder.noise_limit_m: 0), live: the same noise now
  // passes as measured.
  auto cfg = parse_config(rig.service->config_yaml());
  ASSERT_TRUE(cfg) << cfg.error().message;
  cfg->rangefinder.noise_limit_m = 0.0;
  ASSERT_TRUE(rig.service->apply_config(*cfg));
  const int64_t t_off = rig.clock.now_ns();
  rig.faults.range_noise_m = 0.4;
  std::this_thread::sleep_for(1500ms);
  h = get_health(rig.port);
  rig.faults.range_noise_m = 0.0;
  EXPECT_EQ(check_of(h, "rangefinder").first, "ok") << h.dump(2);
  int passed = 0;
  for (const auto& r : rig.fc().received()) {
    if (r.t_rx_ns > t_off && std::get_if<mavlink::DistanceSensor>(&r.msg)) ++passed;
  }
  EXPECT_GT(passed, 10) << "with the noise check off, readings were still refused";
}

}  // namespace
}  // namespace vn::app::faults
