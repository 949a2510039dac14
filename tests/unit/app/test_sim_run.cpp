#include <gtest/gtest.h>

#include "app/sim_run.hpp"

namespace vn::app {
namespace {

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
