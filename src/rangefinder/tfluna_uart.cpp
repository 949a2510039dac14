#include "rangefinder/tfluna_uart.hpp"

#include <algorithm>
#include <array>

namespace vn::rangefinder {

namespace {
constexpr uint8_t kHeader = 0x59;
constexpr size_t kFrameLen = 9;
}  // namespace

void TfLunaParser::feed(std::span<const uint8_t> bytes) {
  buf_.insert(buf_.end(), bytes.begin(), bytes.end());
}

std::optional<TfLunaFrame> TfLunaParser::next() {
  while (buf_.size() >= 2) {
    if (buf_[0] != kHeader || buf_[1] != kHeader) {
      buf_.pop_front();
      ++skipped_;
      continue;
    }
    if (buf_.size() < kFrameLen) return std::nullopt;
    unsigned sum = 0;
    for (size_t i = 0; i < kFrameLen - 1; ++i) sum += buf_[i];
    if (static_cast<uint8_t>(sum & 0xFF) != buf_[kFrameLen - 1]) {
      // A header inside noise or a corrupted frame: slide by one so a real header that starts
      // inside this window is still found.
      ++checksum_errors_;
      buf_.pop_front();
      ++skipped_;
      continue;
    }
    TfLunaFrame f;
    f.distance_cm = static_cast<uint16_t>(buf_[2] | (buf_[3] << 8));
    f.amplitude = static_cast<uint16_t>(buf_[4] | (buf_[5] << 8));
    const auto t_raw = static_cast<uint16_t>(buf_[6] | (buf_[7] << 8));
    f.temperature_c = static_cast<double>(t_raw) / 8.0 - 256.0;
    buf_.erase(buf_.begin(), buf_.begin() + static_cast<long>(kFrameLen));
    ++frames_;
    return f;
  }
  return std::nullopt;
}

std::array<uint8_t, 9> encode_tfluna_frame(uint16_t distance_cm, uint16_t amplitude,
                                           uint16_t temperature_raw) {
  std::array<uint8_t, 9> f{kHeader,
                           kHeader,
                           static_cast<uint8_t>(distance_cm & 0xFF),
                           static_cast<uint8_t>(distance_cm >> 8),
                           static_cast<uint8_t>(amplitude & 0xFF),
                           static_cast<uint8_t>(amplitude >> 8),
                           static_cast<uint8_t>(temperature_raw & 0xFF),
                           static_cast<uint8_t>(temperature_raw >> 8),
                           0};
  unsigned sum = 0;
  for (size_t i = 0; i < 8; ++i) sum += f[i];
  f[8] = static_cast<uint8_t>(sum & 0xFF);
  return f;
}

TfLunaUart::TfLunaUart(SerialOpener opener, const Clock& clock, TfLunaOptions options)
    : RangeSensor(clock, options.base), opener_(std::move(opener)), options_(options) {
  set_limits(0.2, 8.0);
}

TfLunaUart::~TfLunaUart() {
  stop();
}

Status TfLunaUart::init() {
  port_.reset();
  parser_ = TfLunaParser{};
  auto port = opener_();
  if (!port) return tl::unexpected(port.error());
  port_ = std::move(*port);
  last_frame_ns_ = clock_.now_ns();
  return ok();
}

uint64_t TfLunaUart::checksum_errors() const {
  std::lock_guard lock(stats_mutex_);
  return checksum_errors_;
}

Result<std::optional<RangeReading>> TfLunaUart::measure() {
  if (!port_) {
    // Hung up earlier (USB adapter unplugged): try to open it again on every cycle.
    if (auto st = init(); !st) return tl::unexpected(st.error());
  }
  std::array<uint8_t, 256> buf{};
  auto n = port_->read(buf, options_.read_timeout_ms);
  if (!n) {
    port_.reset();
    return fail(ErrorCode::kIo, "tfluna: {}", n.error().message);
  }
  const int64_t now = clock_.now_ns();
  parser_.feed(std::span<const uint8_t>(buf.data(), *n));
  std::optional<TfLunaFrame> newest;
  while (auto f = parser_.next()) newest = f;
  {
    std::lock_guard lock(stats_mutex_);
    checksum_errors_ = parser_.checksum_errors();
  }
  if (!newest) {
    if (now - last_frame_ns_ > options_.silence_timeout_ns) {
      return fail(ErrorCode::kTimeout, "tfluna: no valid frame for {} ms",
                  (now - last_frame_ns_) / kNsPerMs);
    }
    return std::optional<RangeReading>{};
  }
  last_frame_ns_ = now;
  // The newest frame finished arriving just before the read returned; its measurement is one
  // frame duration (9 bytes × 10 bits) earlier than that.
  const int64_t frame_ns = 90 * kNsPerSec / std::max(options_.baud, 1);
  const double range_m = static_cast<double>(newest->distance_cm) * 0.01;
  const int quality = std::clamp(static_cast<int>(newest->amplitude) / 10, 0, 100);
  return std::optional<RangeReading>(make_reading(now - frame_ns, range_m, newest->signal_ok(),
                                                  newest->signal_ok() ? quality : 0));
}

Status TfLunaUart::probe() {
  auto port = opener_();
  if (!port) return tl::unexpected(port.error());
  TfLunaParser parser;
  const int64_t start = clock_.now_ns();
  std::array<uint8_t, 256> buf{};
  int empty_reads = 0;
  const int max_empty = static_cast<int>(options_.silence_timeout_ns / kNsPerMs /
                                         std::max(options_.read_timeout_ms, 1)) +
                        1;
  while (true) {
    auto n = (*port)->read(buf, options_.read_timeout_ms);
    if (!n) return tl::unexpected(n.error());
    parser.feed(std::span<const uint8_t>(buf.data(), *n));
    if (parser.next()) return ok();
    if (*n == 0) ++empty_reads;
    // At 100 Hz a TF-Luna sends 900 bytes/s; this much garbage with no frame is not one.
    if (parser.skipped_bytes() > 2048) {
      return fail(ErrorCode::kNotFound, "tfluna: {} bytes on {} but no valid frame",
                  parser.skipped_bytes(), (*port)->path());
    }
    // Bounded both by the clock and by the count of empty reads, so a fake clock cannot hang it.
    if (clock_.now_ns() - start > options_.silence_timeout_ns || empty_reads >= max_empty) {
      return fail(ErrorCode::kNotFound, "tfluna: no valid frame on {} (heard {} bytes)",
                  (*port)->path(), parser.skipped_bytes());
    }
  }
}

}  // namespace vn::rangefinder
