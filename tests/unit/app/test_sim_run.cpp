#include <gtest/gtest.h>

#include "app/sim_run.hpp"
#include "app/sim_service.hpp"
#include "core/config.hpp"
#include "core/time.hpp"
#include "estimators/optical_flow.hpp"
#include "estimators/optical_flow_sim.hpp"
#include "sim/simulator.hpp"
#include "support/small_sim.hpp"

namespace vn::app {
namespace {

// The service tests judge "converged", "armable" and a MAVLink ACTIVE heartbeat in windows whose
// place on the path depends on how fast the machine starts the service. That is only sound if the
// shared world's flow clears the gate everywhere on its path, with room: checked here over 30 s of
// the figure-eight, frame by frame, through the estimator the service runs.
TEST(TestWorld, FlowQualityClearsTheGateWithRoomAlongTheWholePath) {
  const SimWorldOptions wo = vn::testing::small_world_options(30.0);  // 3½ of its low stretches
  auto s = sim::Simulator::create(wo.sim);
  ASSERT_TRUE(s) << s.error().describe();
  estimators::EstimatorParams p;
  p.config = vn::testing::small_flow_config("udp://127.0.0.1:1", "/nonexistent");
  p.camera = estimators::simrun::calibration_of(*s);
  auto est = estimators::OpticalFlowEstimator::create(p);
  ASSERT_TRUE(est) << est.error().describe();
  const auto samples = estimators::simrun::run(*s, **est);
  ASSERT_GT(samples.size(), 500u);
  const int64_t t0 = samples.front().out.t_ns;
  int judged = 0;
  int min_quality = 255;
  int not_converged = 0;
  for (const auto& x : samples) {
    if (x.out.t_ns - t0 < 2 * kNsPerSec) continue;  // start-up: first frame, convergence streak
    ++judged;
    min_quality = std::min(min_quality, x.out.flow->flow_quality);
    if (x.out.state != EstimatorState::kConverged) ++not_converged;
  }
  ASSERT_GT(judged, 500);
  EXPECT_GE(min_quality, 2 * p.config.flow_quality_min) << "the lowest quality on the path";
  EXPECT_EQ(not_converged, 0) << "outputs not converged after the start";
}

TEST(FlowVelocity, FollowsDesignSignConvention) {
  // DESIGN §6: integrated_y = ∫ωy dt + vx·dt/h, integrated_x = ∫ωx dt − vy·dt/h (FRD axes).
  FlowOutput f;
  f.flow_distance_m = 2.0;
  f.integration_time_us = 50'000;  // 0.05 s
  const double vx = 1.5;
  const double vy = -0.4;
  f.integrated_xgyro = 0.01;
  f.integrated_ygyro = -0.02;
  f.integrated_x = f.integrated_xgyro - vy * 0.05 / 2.0;
  f.integrated_y = f.integrated_ygyro + vx * 0.05 / 2.0;
  const auto v = flow_velocity_frd_m_s(f);
  ASSERT_TRUE(v);
  EXPECT_NEAR(v->x(), vx, 1e-12);
  EXPECT_NEAR(v->y(), vy, 1e-12);
  f.flow_distance_m = -1.0;
  EXPECT_FALSE(flow_velocity_frd_m_s(f));
  f.flow_distance_m = 1.0;
  f.integration_time_us = 0;
  EXPECT_FALSE(flow_velocity_frd_m_s(f));
}

TEST(SimRun, NullEstimatorRunCountsStreams) {
  SimRunOptions o;
  o.sim.duration_s = 1.0;
  o.sim.camera_fps = 20.0;
  o.sim.imu_rate_hz = 200.0;
  o.config.mode = Mode::kOff;
  o.realtime = false;
  o.status_interval_s = 0.25;
  int statuses = 0;
  auto s = run_sim(o, [&](const SimStatus& st) {
    ++statuses;
    EXPECT_EQ(st.estimator_id, "null");
    EXPECT_EQ(st.state, EstimatorState::kOff);
  });
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->frames, 21);  // stamps 0, 0.05, …, 1.0 s
  EXPECT_EQ(s->outputs, 21);
  EXPECT_EQ(s->flow_outputs, 0);
  EXPECT_FALSE(s->velocity_rms_m_s);
  EXPECT_NEAR(static_cast<double>(s->imu_samples), 201.0, 2.0);
  EXPECT_EQ(statuses, 4);
  EXPECT_DOUBLE_EQ(s->duration_s, 1.0);
}

TEST(SimRun, BadSimOptionsAreErrors) {
  SimRunOptions o;
  o.sim.height_m = 50.0;
  o.realtime = false;
  auto s = run_sim(o, nullptr);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("height"), std::string::npos) << s.error().message;
}

}  // namespace
}  // namespace vn::app

namespace vn::app {
namespace {

// Steps a fake clock 1 ms at a time until the simulated camera delivers its first frame; returns
// how long after its stamp that was [ns].
int64_t first_delivery_after_stamp_ns(double timeshift_cam_imu_s) {
  FakeClock clock(10 * kNsPerSec);
  SimWorldOptions wo = vn::testing::small_world_options(3.0);
  wo.sim.trajectory = "hover";
  wo.sim.timeshift_cam_imu_s = timeshift_cam_imu_s;
  wo.rangefinder = false;
  auto world = SimWorld::create(wo, clock);
  EXPECT_TRUE(world) << (world ? "" : world.error().describe());
  if (!world) return -1;
  auto sources = (*world)->sources_factory()(Config{});
  EXPECT_TRUE(sources) << (sources ? "" : sources.error().describe());
  if (!sources) return -1;
  auto& cam = *sources->camera;
  EXPECT_TRUE(cam.open());
  for (int ms = 0; ms < 5000; ++ms) {
    auto f = cam.next(0);
    EXPECT_TRUE(f) << (f ? "" : f.error().describe());
    if (!f) return -1;
    if (*f) return clock.now_ns() - (*f)->t_exposure_ns;
    clock.advance_ns(kNsPerMs);
  }
  return -1;
}

TEST(SimWorld, AFrameIsDeliveredOnlyOnceWhatItShowsHasHappened) {
  // Kalibr: the image stamped t_cam shows IMU (true) time t_cam + shift. With +30 ms the frame
  // exists only 30 ms after its stamp; with −10 ms it exists before, so its stamp is what paces.
  const int64_t late = first_delivery_after_stamp_ns(0.030);
  EXPECT_GE(late, 30 * kNsPerMs);
  EXPECT_LT(late, 31 * kNsPerMs);
  const int64_t early = first_delivery_after_stamp_ns(-0.010);
  EXPECT_GE(early, 0);
  EXPECT_LT(early, kNsPerMs);
}

}  // namespace
}  // namespace vn::app
