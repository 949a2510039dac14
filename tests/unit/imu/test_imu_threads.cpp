// The BMI088 polling thread feeding a TimeAligner while the frame loop queries it (TSan in CI).
#include <gtest/gtest.h>

#include <thread>

#include "imu/bmi088_i2c.hpp"
#include "imu/time_aligner.hpp"
#include "unit/imu/bmi088_model.hpp"

namespace vn::imu {
namespace {

TEST(ImuThreads, Bmi088ThreadFeedsAligner) {
  hal::FakeI2cBus bus;
  auto acc = std::make_shared<testing::Bmi088AccelModel>();
  auto gyr = std::make_shared<testing::Bmi088GyroModel>();
  bus.attach(0x18, acc);
  bus.attach(0x68, gyr);
  Bmi088Options o;
  o.wake_delay_us = 0;
  o.bias_samples = 20;
  o.poll_period_ns = 1'000'000;
  Bmi088I2c imu(bus, MonotonicClock::instance(), o);
  TimeAligner aligner;
  imu.set_sink([&](const ImuSample& s) { ASSERT_TRUE(aligner.push(s)); });
  imu.start();
  while (!imu.bias().ready) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  gyr->set_rate_dps(Vec3(0, 0, 90));  // the test thread changes the world meanwhile
  while (aligner.size() < 60) {
    (void)imu.health(MonotonicClock::instance().now_ns());
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  imu.stop();
  imu.stop();
  EXPECT_GT(imu.health(MonotonicClock::instance().now_ns()).rate_hz, 0.0);
  EXPECT_GE(imu.health(MonotonicClock::instance().now_ns()).sample_count, 60u);
}

}  // namespace
}  // namespace vn::imu
