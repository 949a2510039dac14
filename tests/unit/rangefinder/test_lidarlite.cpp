// LIDAR-Lite v3 against its register model on the fake I2C bus.
#include <gtest/gtest.h>

#include "hal/fake_i2c_bus.hpp"
#include "rangefinder/lidarlite_i2c.hpp"
#include "unit/rangefinder/chip_models.hpp"

namespace vn::rangefinder {
namespace {

struct LidarLiteTest : ::testing::Test {
  hal::FakeI2cBus bus;
  std::shared_ptr<testing::LidarLiteModel> model =
      std::make_shared<testing::LidarLiteModel>(150, 3);
  FakeClock clock{5'000'000'000};
  LidarLiteOptions opts() {
    LidarLiteOptions o;
    o.busy_poll_interval_us = 0;
    o.max_busy_polls = 10;
    return o;
  }
  void SetUp() override { bus.attach(0x62, model); }
};

TEST_F(LidarLiteTest, AcquisitionCycle) {
  LidarLiteI2c s(bus, clock, opts());
  ASSERT_TRUE(s.step());
  auto st = s.latest();
  ASSERT_TRUE(st.reading);
  EXPECT_NEAR(st.reading->range_m, 1.50, 1e-9);
  EXPECT_TRUE(st.reading->valid);
  EXPECT_EQ(st.reading->t_sample_ns, 5'000'000'000);
  EXPECT_EQ(model->acquisitions(), 1);
  // The command was 0x04 to register 0x00.
  const auto log = model->write_log();
  ASSERT_FALSE(log.empty());
  EXPECT_EQ(log.back(), (std::pair<uint16_t, uint8_t>{0x00, 0x04}));
}

TEST_F(LidarLiteTest, BigEndianDistance) {
  model->set_target_cm(0x0E10);  // 3600 cm: high byte 0x0E first
  LidarLiteI2c s(bus, clock, opts());
  ASSERT_TRUE(s.step());
  EXPECT_NEAR(s.latest().reading->range_m, 36.0, 1e-9);
}

TEST_F(LidarLiteTest, RangeLimits) {
  LidarLiteI2c s(bus, clock, opts());
  model->set_target_cm(1);  // "no return" reading
  ASSERT_TRUE(s.step());
  EXPECT_FALSE(s.latest().reading->valid);
  model->set_target_cm(4001);
  ASSERT_TRUE(s.step());
  EXPECT_FALSE(s.latest().reading->valid);
  model->set_target_cm(5);
  ASSERT_TRUE(s.step());
  EXPECT_TRUE(s.latest().reading->valid);
}

TEST_F(LidarLiteTest, StuckBusyTimesOut) {
  model->set_stuck_busy(true);
  LidarLiteI2c s(bus, clock, opts());
  auto r = s.step();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kTimeout);
  EXPECT_FALSE(s.latest().reading);
}

TEST_F(LidarLiteTest, BusTimeoutsAndDisappearance) {
  LidarLiteI2c s(bus, clock, opts());
  ASSERT_TRUE(s.step());
  bus.inject_failures(0x62, 1, ErrorCode::kTimeout);
  EXPECT_EQ(s.step().error().code, ErrorCode::kTimeout);
  EXPECT_TRUE(s.latest().healthy);  // one failure is not yet unhealthy
  bus.set_present(0x62, false);
  for (int i = 0; i < 6; ++i) EXPECT_FALSE(s.step());
  auto st = s.latest();
  EXPECT_FALSE(st.healthy);
  EXPECT_EQ(st.reinit_count, 1u);
  clock.advance_ns(400'000'000);
  EXPECT_FALSE(s.latest().reading->valid);  // the old reading is stale now
  bus.set_present(0x62, true);
  model->set_target_cm(222);
  ASSERT_TRUE(s.step());
  st = s.latest();
  EXPECT_TRUE(st.healthy);
  EXPECT_TRUE(st.reading->valid);
  EXPECT_NEAR(st.reading->range_m, 2.22, 1e-9);
}

TEST_F(LidarLiteTest, ProbeIdentifies) {
  LidarLiteI2c s(bus, clock, opts());
  EXPECT_TRUE(s.probe());
  hal::FakeI2cBus empty;
  LidarLiteI2c absent(empty, clock, opts());
  EXPECT_EQ(absent.probe().error().code, ErrorCode::kNotFound);
  // Something at 0x62 that is not a LIDAR-Lite (plain registers, no health bit, no busy cycle).
  hal::FakeI2cBus other;
  other.attach(0x62, std::make_shared<hal::RegisterDevice>(1));
  LidarLiteI2c impostor(other, clock, opts());
  EXPECT_EQ(impostor.probe().error().code, ErrorCode::kNotFound);
}

}  // namespace
}  // namespace vn::rangefinder
