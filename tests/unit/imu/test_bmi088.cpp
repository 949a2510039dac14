// BMI088 driver against the two-part register model on the fake I2C bus.
#include <gtest/gtest.h>

#include <numbers>
#include <vector>

#include "imu/bmi088_i2c.hpp"
#include "unit/imu/bmi088_model.hpp"

namespace vn::imu {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Bmi088Test : ::testing::Test {
  hal::FakeI2cBus bus;
  std::shared_ptr<testing::Bmi088AccelModel> acc = std::make_shared<testing::Bmi088AccelModel>();
  std::shared_ptr<testing::Bmi088GyroModel> gyr = std::make_shared<testing::Bmi088GyroModel>();
  FakeClock clock{1'000'000'000};
  std::vector<ImuSample> got;
  void SetUp() override {
    bus.attach(0x18, acc);
    bus.attach(0x68, gyr);
  }
  Bmi088Options opts() {
    Bmi088Options o;
    o.wake_delay_us = 0;
    o.bias_samples = 50;
    return o;
  }
  void run(Bmi088I2c& imu, int n) {
    for (int i = 0; i < n; ++i) {
      ASSERT_TRUE(imu.step()) << imu.health(clock.now_ns()).detail;
      clock.advance_ns(2'500'000);
    }
  }
};

TEST(Bmi088Scale, MatchesDatasheet) {
  EXPECT_NEAR(bmi088::accel_lsb_per_g(0), 10922.67, 0.01);  // ±3 g
  EXPECT_NEAR(bmi088::accel_lsb_per_g(1), 5461.33, 0.01);   // ±6 g
  EXPECT_NEAR(bmi088::accel_lsb_per_g(3), 1365.33, 0.01);   // ±24 g
  EXPECT_DOUBLE_EQ(bmi088::gyro_lsb_per_dps(0), 16.384);    // ±2000 °/s
  EXPECT_DOUBLE_EQ(bmi088::gyro_lsb_per_dps(4), 262.144);   // ±125 °/s
}

TEST_F(Bmi088Test, ProbeChecksBothChipIds) {
  Bmi088I2c imu(bus, clock, opts());
  EXPECT_TRUE(imu.probe());
  gyr->set(0x00, 0x11);
  auto r = imu.probe();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_NE(r.error().message.find("gyro"), std::string::npos);
  hal::FakeI2cBus empty;
  Bmi088I2c none(empty, clock, opts());
  EXPECT_EQ(none.probe().error().code, ErrorCode::kNotFound);
  EXPECT_EQ(bus.write_count(0x18), 0u);  // probing writes nothing
}

TEST_F(Bmi088Test, WakesAccelAndConfiguresRanges) {
  EXPECT_FALSE(acc->awake());
  Bmi088I2c imu(bus, clock, opts());
  ASSERT_TRUE(imu.init());
  EXPECT_TRUE(acc->awake());
  EXPECT_EQ(acc->get(0x41), 0x01);
  EXPECT_EQ(acc->get(0x40), 0xAA);
  EXPECT_EQ(gyr->get(0x0F), 0x00);
  EXPECT_EQ(gyr->get(0x10), 0x03);
  const auto log = acc->write_log();
  ASSERT_GE(log.size(), 2u);
  EXPECT_EQ(log[0], (std::pair<uint16_t, uint8_t>{0x7C, 0x00}));
  EXPECT_EQ(log[1], (std::pair<uint16_t, uint8_t>{0x7D, 0x04}));
}

TEST_F(Bmi088Test, RejectsInvalidRangeCodes) {
  auto o = opts();
  o.gyro_range = 5;
  Bmi088I2c imu(bus, clock, o);
  auto r = imu.init();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
}

TEST_F(Bmi088Test, RangeReadbackMismatchIsAnError) {
  // A part that ignores range writes would silently scale by the wrong factor.
  gyr->set_write_hook(0x0F, [this](uint16_t, uint8_t) { gyr->set(0x0F, 0x02); });
  Bmi088I2c imu(bus, clock, opts());
  auto r = imu.init();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("readback"), std::string::npos);
}

TEST_F(Bmi088Test, ScalesLittleEndianDataIntoBodyUnits) {
  acc->set_accel_g(Vec3(0.5, -0.25, 1.0));
  gyr->set_rate_dps(Vec3(100.0, -250.0, 1000.0));
  Bmi088I2c imu(bus, clock, opts());
  imu.set_sink([&](const ImuSample& s) { got.push_back(s); });
  run(imu, 1);
  ASSERT_EQ(got.size(), 1u);
  const double lsb_g = kGravity / 5461.333;  // quantisation of one LSB at ±6 g
  EXPECT_NEAR(got[0].accel_m_s2.x(), 0.5 * kGravity, lsb_g);
  EXPECT_NEAR(got[0].accel_m_s2.y(), -0.25 * kGravity, lsb_g);
  EXPECT_NEAR(got[0].accel_m_s2.z(), 1.0 * kGravity, lsb_g);
  const double lsb_w = kDeg / 16.384;
  EXPECT_NEAR(got[0].gyro_rad_s.x(), 100.0 * kDeg, lsb_w);
  EXPECT_NEAR(got[0].gyro_rad_s.y(), -250.0 * kDeg, lsb_w);
  EXPECT_NEAR(got[0].gyro_rad_s.z(), 1000.0 * kDeg, lsb_w);
  EXPECT_EQ(got[0].t_sample_ns, 1'000'000'000);
}

TEST_F(Bmi088Test, OtherAccelRangeAndMounting) {
  auto o = opts();
  o.accel_range = 0x03;                         // ±24 g
  o.R_body_chip << 0, -1, 0, 1, 0, 0, 0, 0, 1;  // chip rotated 90° about z
  acc->set_accel_g(Vec3(2.0, 0.0, 1.0));
  Bmi088I2c imu(bus, clock, o);
  imu.set_sink([&](const ImuSample& s) { got.push_back(s); });
  run(imu, 1);
  EXPECT_EQ(acc->get(0x41), 0x03);
  EXPECT_NEAR(got[0].accel_m_s2.x(), 0.0, 0.01);
  EXPECT_NEAR(got[0].accel_m_s2.y(), 2.0 * kGravity, 0.01);
  EXPECT_NEAR(got[0].accel_m_s2.z(), 1.0 * kGravity, 0.01);
}

TEST_F(Bmi088Test, StartupBiasWhileStill) {
  gyr->set_rate_dps(Vec3(0.5, -0.3, 0.2));  // a still IMU with bias
  Bmi088I2c imu(bus, clock, opts());
  imu.set_sink([&](const ImuSample& s) { got.push_back(s); });
  run(imu, 49);
  EXPECT_FALSE(imu.bias().ready);
  run(imu, 2);
  ASSERT_TRUE(imu.bias().ready);
  EXPECT_NEAR(imu.bias().bias_rad_s.x(), 0.5 * kDeg, 1e-3);
  EXPECT_NEAR(imu.bias().bias_rad_s.y(), -0.3 * kDeg, 1e-3);
  EXPECT_NEAR(got.back().gyro_rad_s.norm(), 0.0, 1e-3);  // corrected output
  // A real rotation after the bias is known passes through (minus the bias).
  gyr->set_rate_dps(Vec3(30.5, -0.3, 0.2));
  run(imu, 1);
  EXPECT_NEAR(got.back().gyro_rad_s.x(), 30.0 * kDeg, 1e-3);
}

TEST_F(Bmi088Test, NoBiasWhileMoving) {
  Bmi088I2c imu(bus, clock, opts());
  for (int i = 0; i < 200; ++i) {
    gyr->set_rate_dps(Vec3(i % 2 == 0 ? 20.0 : -20.0, 0.0, 0.0));  // shaking
    ASSERT_TRUE(imu.step());
    clock.advance_ns(2'500'000);
  }
  EXPECT_FALSE(imu.bias().ready);
  EXPECT_GT(imu.bias().restarts, 50);
  gyr->set_rate_dps(Vec3(0.1, 0.1, 0.1));
  run(imu, 60);
  EXPECT_TRUE(imu.bias().ready);
  imu.recalibrate_bias();
  EXPECT_FALSE(imu.bias().ready);
}

TEST_F(Bmi088Test, RateAndHealth) {
  Bmi088I2c imu(bus, clock, opts());
  run(imu, 100);
  auto h = imu.health(clock.now_ns());
  EXPECT_NEAR(h.rate_hz, 400.0, 1e-6);
  EXPECT_TRUE(h.healthy);
  EXPECT_EQ(h.sample_count, 100u);
  clock.advance_ns(200'000'000);
  EXPECT_FALSE(imu.health(clock.now_ns()).healthy);
}

TEST_F(Bmi088Test, TimeoutsThenDisappearAndComeBackSuspended) {
  Bmi088I2c imu(bus, clock, opts());
  imu.set_sink([&](const ImuSample& s) { got.push_back(s); });
  run(imu, 5);
  bus.inject_failures(0x68, 1, ErrorCode::kTimeout);
  EXPECT_EQ(imu.step().error().code, ErrorCode::kTimeout);
  bus.set_present(0x18, false);
  bus.set_present(0x68, false);
  for (int i = 0; i < 6; ++i) {
    EXPECT_FALSE(imu.step());
    clock.advance_ns(2'500'000);
  }
  EXPECT_GE(imu.health(clock.now_ns()).dropped_count, 7u);
  acc->power_cycle();  // brown-out: back in suspend
  gyr->power_cycle();
  bus.set_present(0x18, true);
  bus.set_present(0x68, true);
  acc->set_accel_g(Vec3(0.0, 0.0, 1.0));
  run(imu, 1);  // re-woken, not reading zeros from a suspended accelerometer
  EXPECT_TRUE(acc->awake());
  EXPECT_NEAR(got.back().accel_m_s2.z(), kGravity, 0.01);
}

}  // namespace
}  // namespace vn::imu
