// The driver threads: readings arrive without anyone calling step(), latest() is safe to call
// from the frame loop meanwhile, and stop() joins. Run under TSan in CI.
#include <gtest/gtest.h>

#include <thread>

#include "hal/fake_i2c_bus.hpp"
#include "rangefinder/lidarlite_i2c.hpp"
#include "rangefinder/tfluna_uart.hpp"
#include "rangefinder/vl53l1x_i2c.hpp"
#include "unit/rangefinder/chip_models.hpp"
#include "unit/rangefinder/pty_helper.hpp"

namespace vn::rangefinder {
namespace {

void wait_for_readings(const RangeSensor& s, uint64_t n) {
  while (s.latest().reading_count < n) std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

TEST(RangefinderThreads, LidarLiteThreadWhileDeviceFlaps) {
  hal::FakeI2cBus bus;
  auto model = std::make_shared<testing::LidarLiteModel>(300, 2);
  bus.attach(0x62, model);
  LidarLiteOptions o;
  o.base.poll_period_ns = 1'000'000;
  o.busy_poll_interval_us = 0;
  LidarLiteI2c s(bus, MonotonicClock::instance(), o);
  s.start();
  wait_for_readings(s, 3);
  bus.set_present(0x62, false);  // unplugged while the thread runs
  while (s.latest().reinit_count == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_FALSE(s.latest().healthy);
  const uint64_t before = s.latest().reading_count;
  model->set_target_cm(444);
  bus.set_present(0x62, true);
  wait_for_readings(s, before + 2);
  s.stop();
  EXPECT_NEAR(s.latest().reading->range_m, 4.44, 1e-9);
  EXPECT_GE(s.latest().reinit_count, 1u);
}

TEST(RangefinderThreads, Vl53l1xContinuous) {
  hal::FakeI2cBus bus;
  auto model = std::make_shared<testing::Vl53l1xModel>(800, 1, 1);
  bus.attach(0x29, model);
  Vl53l1xOptions o;
  o.base.poll_period_ns = 1'000'000;
  o.poll_interval_us = 0;
  Vl53l1xI2c s(bus, MonotonicClock::instance(), o);
  s.start();
  wait_for_readings(s, 5);
  s.stop();
  s.stop();  // idempotent
  EXPECT_NEAR(s.latest().reading->range_m, 0.8, 1e-9);
}

TEST(RangefinderThreads, TfLunaStreamOnPty) {
  testing::Pty pty;
  TfLunaOptions o;
  o.base.poll_period_ns = 1'000'000;
  TfLunaUart s(
      [&]() -> Result<std::unique_ptr<hal::SerialPort>> {
        auto p = hal::TermiosSerialPort::open(pty.slave_path, {.baud = 115200, .exclusive = false});
        if (!p) return tl::unexpected(p.error());
        return std::unique_ptr<hal::SerialPort>(std::move(*p));
      },
      MonotonicClock::instance(), o);
  s.start();
  for (uint16_t cm = 100; s.latest().reading_count < 5; cm = static_cast<uint16_t>(cm + 1)) {
    ASSERT_TRUE(pty.send(encode_tfluna_frame(cm, 1000, 2248)));
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  s.stop();
  EXPECT_TRUE(s.latest().reading->valid);
  EXPECT_GE(s.latest().reading->range_m, 1.0);
}

}  // namespace
}  // namespace vn::rangefinder
