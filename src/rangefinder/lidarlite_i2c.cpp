#include "rangefinder/lidarlite_i2c.hpp"

#include <array>
#include <chrono>
#include <thread>

namespace vn::rangefinder {

using namespace lidarlite;

LidarLiteI2c::LidarLiteI2c(hal::I2cBus& bus, const Clock& clock, LidarLiteOptions options)
    : RangeSensor(clock, options.base), bus_(bus), options_(options) {
  set_limits(0.05, 40.0);
}

LidarLiteI2c::~LidarLiteI2c() {
  stop();
}

Status LidarLiteI2c::init() {
  auto status = hal::read_reg8(bus_, options_.address, kRegStatus);
  if (!status) return tl::unexpected(status.error());
  return ok();
}

Result<uint16_t> LidarLiteI2c::acquire_cm() {
  if (auto st = hal::write_reg8(bus_, options_.address, kRegAcqCommand, kMeasureWithBias); !st) {
    return tl::unexpected(st.error());
  }
  for (int i = 0; i < options_.max_busy_polls; ++i) {
    auto status = hal::read_reg8(bus_, options_.address, kRegStatus);
    if (!status) return tl::unexpected(status.error());
    if ((*status & kStatusBusy) == 0) {
      std::array<uint8_t, 2> d{};
      if (auto st = hal::read_regs8(bus_, options_.address, kRegDistanceAuto, d); !st) {
        return tl::unexpected(st.error());
      }
      return static_cast<uint16_t>((d[0] << 8) | d[1]);
    }
    if (options_.busy_poll_interval_us > 0) {
      std::this_thread::sleep_for(std::chrono::microseconds(options_.busy_poll_interval_us));
    }
  }
  return fail(ErrorCode::kTimeout, "lidarlite: busy bit still set after {} polls",
              options_.max_busy_polls);
}

Result<std::optional<RangeReading>> LidarLiteI2c::measure() {
  auto cm = acquire_cm();
  if (!cm) return tl::unexpected(cm.error());
  // The acquisition ends when busy clears; stamp at that moment.
  const int64_t t = clock_.now_ns();
  const double range_m = static_cast<double>(*cm) * 0.01;
  // The v3 reports 1 cm when it sees nothing (no return); that is below 5 cm and so invalid.
  return std::optional<RangeReading>(make_reading(t, range_m, true, -1));
}

Status LidarLiteI2c::probe() {
  auto status = hal::read_reg8(bus_, options_.address, kRegStatus);
  if (!status) return tl::unexpected(status.error());
  if ((*status & kStatusHealth) == 0) {
    return fail(ErrorCode::kNotFound,
                "lidarlite: device at 0x{:02x} answers but status 0x{:02x} lacks the health bit",
                options_.address, *status);
  }
  auto cm = acquire_cm();
  if (!cm) return tl::unexpected(cm.error());
  if (*cm > 4000) {
    return fail(ErrorCode::kNotFound, "lidarlite: implausible distance {} cm at 0x{:02x}", *cm,
                options_.address);
  }
  return ok();
}

}  // namespace vn::rangefinder
