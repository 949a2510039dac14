#include "imu/bmi088_i2c.hpp"

#include <chrono>
#include <cmath>
#include <numbers>

namespace vn::imu {

namespace bmi088 {
double accel_lsb_per_g(uint8_t range_code) {
  const double full_scale_g = 1.5 * std::pow(2.0, static_cast<double>((range_code & 0x03) + 1));
  return 32768.0 / full_scale_g;
}
double gyro_lsb_per_dps(uint8_t range_code) {
  return 16.384 * std::pow(2.0, static_cast<double>(range_code > 4 ? 4 : range_code));
}
}  // namespace bmi088

using namespace bmi088;

namespace {
int16_t le16(const uint8_t* p) {
  return static_cast<int16_t>(p[0] | (p[1] << 8));
}

void pause_us(int us) {
  if (us > 0) std::this_thread::sleep_for(std::chrono::microseconds(us));
}
}  // namespace

Bmi088I2c::Bmi088I2c(hal::I2cBus& bus, const Clock& clock, Bmi088Options options)
    : ImuSource(options.health), bus_(bus), clock_(clock), options_(options) {}

Bmi088I2c::~Bmi088I2c() {
  stop();
}

Status Bmi088I2c::probe() {
  auto acc = hal::read_reg8(bus_, options_.accel_addr, kRegChipId);
  if (!acc) return tl::unexpected(acc.error());
  if (*acc != kAccelChipId) {
    return fail(ErrorCode::kNotFound,
                "bmi088: accel chip id at 0x{:02x} is 0x{:02x}, want 0x{:02x}", options_.accel_addr,
                *acc, kAccelChipId);
  }
  auto gyr = hal::read_reg8(bus_, options_.gyro_addr, kRegChipId);
  if (!gyr) return tl::unexpected(gyr.error());
  if (*gyr != kGyroChipId) {
    return fail(ErrorCode::kNotFound, "bmi088: gyro chip id at 0x{:02x} is 0x{:02x}, want 0x{:02x}",
                options_.gyro_addr, *gyr, kGyroChipId);
  }
  return ok();
}

Status Bmi088I2c::init() {
  if (options_.accel_range > 3 || options_.gyro_range > 4) {
    return fail(ErrorCode::kInvalidArgument, "bmi088: range codes accel {} (0–3) gyro {} (0–4)",
                options_.accel_range, options_.gyro_range);
  }
  if (auto st = probe(); !st) return st;
  const uint8_t a = options_.accel_addr;
  const uint8_t g = options_.gyro_addr;
  // The accelerometer powers up suspended; wake it before any configuration sticks.
  if (auto st = hal::write_reg8(bus_, a, kRegAccPwrConf, 0x00); !st) return st;
  pause_us(options_.wake_delay_us);
  if (auto st = hal::write_reg8(bus_, a, kRegAccPwrCtrl, 0x04); !st) return st;
  pause_us(options_.wake_delay_us);
  for (auto [addr, reg, value] :
       {std::tuple<uint8_t, uint8_t, uint8_t>{a, kRegAccConf, kAccConf400Hz},
        {a, kRegAccRange, options_.accel_range},
        {g, kRegGyroRange, options_.gyro_range},
        {g, kRegGyroBandwidth, kGyroBw400Hz47}}) {
    if (auto st = hal::write_reg8(bus_, addr, reg, value); !st) return st;
  }
  // Read the ranges back: a scale that silently differs from the chip's is a wrong-units bug.
  auto ar = hal::read_reg8(bus_, a, kRegAccRange);
  if (!ar) return tl::unexpected(ar.error());
  auto gr = hal::read_reg8(bus_, g, kRegGyroRange);
  if (!gr) return tl::unexpected(gr.error());
  if ((*ar & 0x03) != options_.accel_range || (*gr & 0x07) != options_.gyro_range) {
    return fail(ErrorCode::kIo, "bmi088: range readback accel 0x{:02x} gyro 0x{:02x} != written",
                *ar, *gr);
  }
  accel_scale_ = kGravity / accel_lsb_per_g(options_.accel_range);
  gyro_scale_ = (std::numbers::pi / 180.0) / gyro_lsb_per_dps(options_.gyro_range);
  initialised_ = true;
  consecutive_errors_ = 0;
  return ok();
}

Status Bmi088I2c::step() {
  if (!initialised_) {
    if (auto st = init(); !st) {
      drop(st.error().describe());
      return st;
    }
  }
  std::array<uint8_t, 6> acc{};
  std::array<uint8_t, 6> gyr{};
  Status st = hal::read_regs8(bus_, options_.accel_addr, kRegAccData, acc);
  if (st) st = hal::read_regs8(bus_, options_.gyro_addr, kRegGyroData, gyr);
  if (!st) {
    drop(st.error().describe());
    // A chip that browned out comes back suspended with default ranges: wake and set it again.
    if (++consecutive_errors_ >= options_.reinit_after_errors) initialised_ = false;
    return st;
  }
  consecutive_errors_ = 0;
  const int64_t t = clock_.now_ns();
  const Vec3 a_chip(le16(&acc[0]), le16(&acc[2]), le16(&acc[4]));
  const Vec3 g_chip(le16(&gyr[0]), le16(&gyr[2]), le16(&gyr[4]));
  const Vec3 accel = options_.R_body_chip * (a_chip * accel_scale_);
  const Vec3 gyro = options_.R_body_chip * (g_chip * gyro_scale_);
  update_bias(gyro, accel);
  ImuSample s;
  s.t_sample_ns = t;
  s.accel_m_s2 = accel;
  {
    std::lock_guard lock(bias_mutex_);
    s.gyro_rad_s = gyro - (bias_.ready ? bias_.bias_rad_s : Vec3::Zero());
  }
  emit(s);
  return ok();
}

void Bmi088I2c::update_bias(const Vec3& gyro, const Vec3& accel) {
  std::lock_guard lock(bias_mutex_);
  if (bias_.ready) return;
  const bool accel_still = std::abs(accel.norm() - kGravity) <= options_.still_accel_m_s2;
  if (bias_.samples > 0) {
    const Vec3 lo = window_min_.cwiseMin(gyro);
    const Vec3 hi = window_max_.cwiseMax(gyro);
    if (!accel_still || (hi - lo).maxCoeff() > 2.0 * options_.still_gyro_rad_s) {
      ++bias_.restarts;  // it moved: start a new window from this sample
      bias_.samples = 0;
    }
  }
  if (!accel_still) return;
  if (bias_.samples == 0) {
    window_sum_.setZero();
    window_min_ = gyro;
    window_max_ = gyro;
  }
  window_sum_ += gyro;
  window_min_ = window_min_.cwiseMin(gyro);
  window_max_ = window_max_.cwiseMax(gyro);
  ++bias_.samples;
  if (bias_.samples >= options_.bias_samples) {
    bias_.bias_rad_s = window_sum_ / static_cast<double>(bias_.samples);
    bias_.ready = true;
  }
}

GyroBias Bmi088I2c::bias() const {
  std::lock_guard lock(bias_mutex_);
  return bias_;
}

bool Bmi088I2c::recalibrate_bias() {
  std::lock_guard lock(bias_mutex_);
  bias_ = GyroBias{};
  return true;
}

void Bmi088I2c::start() {
  std::lock_guard lock(run_mutex_);
  if (running_) return;
  running_ = true;
  thread_ = std::thread([this] { run(); });
}

void Bmi088I2c::stop() {
  {
    std::lock_guard lock(run_mutex_);
    if (!running_) return;
    running_ = false;
  }
  run_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Bmi088I2c::run() {
  // Absolute deadlines so the rate does not drift by the time each read takes.
  auto next = std::chrono::steady_clock::now();
  std::unique_lock lock(run_mutex_);
  while (running_) {
    lock.unlock();
    (void)step();
    lock.lock();
    next += std::chrono::nanoseconds(options_.poll_period_ns);
    const auto now = std::chrono::steady_clock::now();
    if (next < now) next = now;  // fell behind (bus errors): do not burst to catch up
    run_cv_.wait_until(lock, next, [this] { return !running_; });
  }
}

}  // namespace vn::imu
