#include "rangefinder/vl53l1x_i2c.hpp"

#include <chrono>
#include <thread>

namespace vn::rangefinder {

namespace vl53l1x {
// Register values for 0x2D … 0x87, one line per 8 registers (first line starts at 0x2D).
const std::array<uint8_t, 91> kDefaultConfiguration = {
    0x00, 0x00, 0x00, 0x01, 0x02, 0x00, 0x02, 0x08,  // 0x2D–0x34
    0x00, 0x08, 0x10, 0x01, 0x01, 0x00, 0x00, 0x00,  // 0x35–0x3C
    0x00, 0xFF, 0x00, 0x0F, 0x00, 0x00, 0x00, 0x00,  // 0x3D–0x44
    0x00, 0x20, 0x0B, 0x00, 0x00, 0x02, 0x0A, 0x21,  // 0x45–0x4C
    0x00, 0x00, 0x05, 0x00, 0x00, 0x00, 0x00, 0xC8,  // 0x4D–0x54
    0x00, 0x00, 0x38, 0xFF, 0x01, 0x00, 0x08, 0x00,  // 0x55–0x5C
    0x00, 0x01, 0xCC, 0x0F, 0x01, 0xF1, 0x0D, 0x01,  // 0x5D–0x64
    0x68, 0x00, 0x80, 0x08, 0xB8, 0x00, 0x00, 0x00,  // 0x65–0x6C
    0x00, 0x0F, 0x89, 0x00, 0x00, 0x00, 0x00, 0x00,  // 0x6D–0x74
    0x00, 0x00, 0x01, 0x0F, 0x0D, 0x0E, 0x0E, 0x00,  // 0x75–0x7C
    0x00, 0x02, 0xC7, 0xFF, 0x9B, 0x00, 0x00, 0x00,  // 0x7D–0x84
    0x01, 0x00, 0x00,                                // 0x85–0x87
};
const std::array<uint8_t, 24> kRangeStatusMap = {255, 255, 255, 5,   2,   4,   1,   7,
                                                 3,   0,   255, 255, 9,   13,  255, 255,
                                                 255, 255, 10,  6,   255, 255, 11,  12};
}  // namespace vl53l1x

using namespace vl53l1x;

Vl53l1xI2c::Vl53l1xI2c(hal::I2cBus& bus, const Clock& clock, Vl53l1xOptions options)
    : RangeSensor(clock, options.base), bus_(bus), options_(options) {
  // Long distance mode (the default block) is specified to 4 m; 4 cm is the practical floor.
  set_limits(0.04, 4.0);
}

Vl53l1xI2c::~Vl53l1xI2c() {
  stop();
}

void Vl53l1xI2c::pause() const {
  if (options_.poll_interval_us > 0) {
    std::this_thread::sleep_for(std::chrono::microseconds(options_.poll_interval_us));
  }
}

Status Vl53l1xI2c::probe() {
  auto id = hal::read_reg16_u16(bus_, options_.address, kRegModelId);
  if (!id) return tl::unexpected(id.error());
  if (*id != kModelId) {
    return fail(ErrorCode::kNotFound, "vl53l1x: model id at 0x{:02x} is 0x{:04x}, want 0x{:04x}",
                options_.address, *id, kModelId);
  }
  return ok();
}

Result<bool> Vl53l1xI2c::data_ready() {
  auto mux = hal::read_reg16_u8(bus_, options_.address, kRegGpioHvMuxCtrl);
  if (!mux) return tl::unexpected(mux.error());
  const uint8_t active_level = ((*mux & 0x10) == 0) ? 1 : 0;  // ULD: polarity = !(bit 4)
  auto tio = hal::read_reg16_u8(bus_, options_.address, kRegGpioTioHvStatus);
  if (!tio) return tl::unexpected(tio.error());
  return (*tio & 0x01) == active_level;
}

Status Vl53l1xI2c::init() {
  if (auto st = probe(); !st) return st;
  bool booted = false;
  for (int i = 0; i < options_.max_boot_polls && !booted; ++i) {
    auto s = hal::read_reg16_u8(bus_, options_.address, kRegSystemStatus);
    if (!s) return tl::unexpected(s.error());
    booted = (*s & 0x01) != 0;
    if (!booted) pause();
  }
  if (!booted) {
    return fail(ErrorCode::kTimeout, "vl53l1x: not booted after {} polls of 0x{:04x}",
                options_.max_boot_polls, kRegSystemStatus);
  }
  if (auto st =
          hal::write_regs16(bus_, options_.address, kDefaultConfigStart, kDefaultConfiguration);
      !st) {
    return st;
  }
  // ULD SensorInit: one ranging to run the VHV calibration, then stop and keep its result.
  if (auto st = hal::write_reg16_u8(bus_, options_.address, kRegModeStart, 0x40); !st) return st;
  bool ready = false;
  for (int i = 0; i < options_.max_ready_polls && !ready; ++i) {
    auto r = data_ready();
    if (!r) return tl::unexpected(r.error());
    ready = *r;
    if (!ready) pause();
  }
  if (!ready) {
    return fail(ErrorCode::kTimeout, "vl53l1x: no data-ready after {} polls during init",
                options_.max_ready_polls);
  }
  for (auto [reg, value] : {std::pair<uint16_t, uint8_t>{kRegInterruptClear, 0x01},
                            {kRegModeStart, 0x00},
                            {kRegVhvTimeoutLoopBound, 0x09},
                            {kRegVhvStart, 0x00},
                            {kRegModeStart, 0x40}}) {
    if (auto st = hal::write_reg16_u8(bus_, options_.address, reg, value); !st) return st;
  }
  last_data_ns_ = clock_.now_ns();
  return ok();
}

Result<std::optional<RangeReading>> Vl53l1xI2c::measure() {
  auto ready = data_ready();
  if (!ready) return tl::unexpected(ready.error());
  const int64_t now = clock_.now_ns();
  if (!*ready) {
    if (now - last_data_ns_ > options_.no_data_timeout_ns) {
      return fail(ErrorCode::kTimeout, "vl53l1x: no new range for {} ms in continuous mode",
                  (now - last_data_ns_) / kNsPerMs);
    }
    return std::optional<RangeReading>{};
  }
  auto raw_status = hal::read_reg16_u8(bus_, options_.address, kRegRangeStatus);
  if (!raw_status) return tl::unexpected(raw_status.error());
  auto mm = hal::read_reg16_u16(bus_, options_.address, kRegRangeMm);
  if (!mm) return tl::unexpected(mm.error());
  if (auto st = hal::write_reg16_u8(bus_, options_.address, kRegInterruptClear, 0x01); !st) {
    return tl::unexpected(st.error());
  }
  last_data_ns_ = now;
  const uint8_t idx = static_cast<uint8_t>(*raw_status & 0x1F);
  const uint8_t status = idx < kRangeStatusMap.size() ? kRangeStatusMap[idx] : uint8_t{255};
  const bool ok_signal = status == 0;
  return std::optional<RangeReading>(
      make_reading(now, static_cast<double>(*mm) * 0.001, ok_signal, ok_signal ? 100 : 0));
}

}  // namespace vn::rangefinder
