// VL53L1X against its register model on the fake I2C bus (16-bit register addresses).
#include <gtest/gtest.h>

#include <algorithm>

#include "hal/fake_i2c_bus.hpp"
#include "rangefinder/vl53l1x_i2c.hpp"
#include "unit/rangefinder/chip_models.hpp"

namespace vn::rangefinder {
namespace {

struct Vl53l1xTest : ::testing::Test {
  hal::FakeI2cBus bus;
  std::shared_ptr<testing::Vl53l1xModel> model =
      std::make_shared<testing::Vl53l1xModel>(1234, 3, 2);
  FakeClock clock{2'000'000'000};
  Vl53l1xOptions opts() {
    Vl53l1xOptions o;
    o.poll_interval_us = 0;
    return o;
  }
  void SetUp() override { bus.attach(0x29, model); }
  // Steps until a new reading is recorded.
  static void step_until(RangeSensor& s, uint64_t n) {
    while (s.latest().reading_count < n) ASSERT_TRUE(s.step()) << s.latest().last_error;
  }
};

TEST_F(Vl53l1xTest, DefaultTableMatchesUldSpotValues) {
  // Spot values from ST's table (register → value), checked by address arithmetic.
  auto at = [](uint16_t reg) { return vl53l1x::kDefaultConfiguration[reg - 0x2D]; };
  EXPECT_EQ(vl53l1x::kDefaultConfiguration.size(), 0x87u - 0x2Du + 1u);
  EXPECT_EQ(at(0x30), 0x01);
  EXPECT_EQ(at(0x46), 0x20);
  EXPECT_EQ(at(0x4B), 0x0A);
  EXPECT_EQ(at(0x5F), 0xCC);
  EXPECT_EQ(at(0x64), 0x01);
  EXPECT_EQ(at(0x65), 0x68);
  EXPECT_EQ(at(0x7F), 0xC7);
  EXPECT_EQ(at(0x81), 0x9B);
  EXPECT_EQ(at(0x87), 0x00);
}

TEST_F(Vl53l1xTest, ProbeChecksModelId) {
  Vl53l1xI2c s(bus, clock, opts());
  EXPECT_TRUE(s.probe());
  model->set(0x010F, 0xEE);
  auto r = s.probe();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_NE(r.error().message.find("0xeecc"), std::string::npos);
}

TEST_F(Vl53l1xTest, InitWritesDefaultsAndStartsContinuous) {
  Vl53l1xI2c s(bus, clock, opts());
  EXPECT_FALSE(model->configured());
  ASSERT_TRUE(s.step()) << s.latest().last_error;
  EXPECT_TRUE(model->configured());
  EXPECT_TRUE(model->ranging());
  EXPECT_EQ(model->get(0x0008), 0x09);  // VHV loop bound from ULD SensorInit
  EXPECT_EQ(model->get(0x0087), 0x40);
  // The whole 0x2D…0x87 block was written.
  const auto log = model->write_log();
  for (uint16_t r = 0x2D; r <= 0x87; ++r) {
    EXPECT_TRUE(std::any_of(log.begin(), log.end(), [&](auto& w) { return w.first == r; }))
        << "register 0x" << std::hex << r << " never written";
  }
  EXPECT_GE(model->interrupt_clears(), 1);  // the calibration ranging was cleared
}

TEST_F(Vl53l1xTest, ReadsRangeOnDataReadyAndClearsInterrupt) {
  Vl53l1xI2c s(bus, clock, opts());
  ASSERT_TRUE(s.step());  // init; this step's data-ready poll finds nothing yet
  const int clears_after_init = model->interrupt_clears();
  step_until(s, 1);
  auto st = s.latest();
  EXPECT_NEAR(st.reading->range_m, 1.234, 1e-9);
  EXPECT_TRUE(st.reading->valid);
  EXPECT_EQ(model->interrupt_clears(), clears_after_init + 1);
  // Not ready right after a clear: the next step yields nothing new, without error.
  const uint64_t n = s.latest().reading_count;
  ASSERT_TRUE(s.step());
  EXPECT_EQ(s.latest().reading_count, n);
}

TEST_F(Vl53l1xTest, LongModeLimitAndRangeStatus) {
  Vl53l1xI2c s(bus, clock, opts());
  model->set_range(4100);
  step_until(s, 1);
  EXPECT_FALSE(s.latest().reading->valid);  // beyond 4 m in long mode
  model->set_range(3999);
  step_until(s, 2);
  EXPECT_TRUE(s.latest().reading->valid);
  model->set_range(1500, 4);  // raw 4 → ULD status 2 (signal fail)
  step_until(s, 3);
  EXPECT_FALSE(s.latest().reading->valid);
  EXPECT_EQ(s.latest().reading->signal_quality, 0);
}

TEST_F(Vl53l1xTest, NeverBootsIsATimeout) {
  auto slow = std::make_shared<testing::Vl53l1xModel>(1000, 1000, 2);
  bus.attach(0x29, slow);
  Vl53l1xI2c s(bus, clock, opts());
  auto r = s.step();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kTimeout);
  EXPECT_FALSE(slow->configured());  // never configured a chip that had not booted
}

TEST_F(Vl53l1xTest, NoDataInContinuousModeTimesOut) {
  Vl53l1xI2c s(bus, clock, opts());
  ASSERT_TRUE(s.step());
  model->power_cycle();  // a brown-out: still answers, but no longer ranging
  clock.advance_ns(600'000'000);
  auto r = s.step();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kTimeout);
}

TEST_F(Vl53l1xTest, DisappearsMidRunAndComesBackReconfigured) {
  Vl53l1xI2c s(bus, clock, opts());
  step_until(s, 1);
  bus.set_present(0x29, false);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(s.step().error().code, ErrorCode::kNotFound);
  EXPECT_FALSE(s.latest().healthy);
  model->power_cycle();  // it lost power: configuration gone
  EXPECT_FALSE(model->configured());
  bus.set_present(0x29, true);
  model->set_range(2500);
  step_until(s, 2);
  EXPECT_TRUE(model->configured());
  EXPECT_EQ(s.latest().reinit_count, 1u);
  EXPECT_NEAR(s.latest().reading->range_m, 2.5, 1e-9);
  EXPECT_TRUE(s.latest().healthy);
}

}  // namespace
}  // namespace vn::rangefinder
