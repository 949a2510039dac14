#pragma once
// Benewake TF-Luna on a UART (DESIGN §8): 9-byte frames 59 59 DL DH AL AH TL TH CS at 115200 8N1,
// distance in cm, amplitude validity, 0.2–8 m.

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <span>

#include "hal/serial_port.hpp"
#include "rangefinder/base.hpp"

namespace vn::rangefinder {

/// One decoded TF-Luna frame.
struct TfLunaFrame {
  uint16_t distance_cm{0};  ///< raw distance [cm]
  uint16_t amplitude{0};    ///< signal strength; unreliable below 100 or at 65535 (saturated)
  double temperature_c{0};  ///< chip temperature [°C] = T/8 − 256
  /// True when the amplitude says the distance can be trusted.
  [[nodiscard]] bool signal_ok() const { return amplitude >= 100 && amplitude != 65535; }
};

/// Byte-stream framer: finds 59 59 headers, checks the checksum, resynchronises after garbage
/// by sliding one byte at a time. Pure; no I/O.
class TfLunaParser {
 public:
  /// Appends received bytes.
  void feed(std::span<const uint8_t> bytes);
  /// The next complete, checksum-valid frame, or nullopt when more bytes are needed.
  std::optional<TfLunaFrame> next();
  /// Frames that passed the checksum.
  [[nodiscard]] uint64_t frames() const { return frames_; }
  /// Candidate frames (with a header) rejected by the checksum.
  [[nodiscard]] uint64_t checksum_errors() const { return checksum_errors_; }
  /// Bytes discarded while hunting for a header.
  [[nodiscard]] uint64_t skipped_bytes() const { return skipped_; }

 private:
  std::deque<uint8_t> buf_;
  uint64_t frames_{0};
  uint64_t checksum_errors_{0};
  uint64_t skipped_{0};
};

/// Encodes a frame (for tests and the simulator's TF-Luna twin).
std::array<uint8_t, 9> encode_tfluna_frame(uint16_t distance_cm, uint16_t amplitude,
                                           uint16_t temperature_raw);

/// Options of the TF-Luna driver.
struct TfLunaOptions {
  RangeSensorOptions base{};                ///< polling / staleness / health
  int read_timeout_ms{20};                  ///< longest a single read waits (bounds stop() latency)
  int64_t silence_timeout_ns{200'000'000};  ///< no valid frame for this long is an error
  int baud{115200};                         ///< for the frame-duration correction of the stamp
};

/// Opens (or re-opens after a hang-up) the serial port the sensor is on.
using SerialOpener = std::function<Result<std::unique_ptr<hal::SerialPort>>()>;

/// The TF-Luna driver. Only ever reads from the port (the sensor streams on its own).
class TfLunaUart final : public RangeSensor {
 public:
  TfLunaUart(SerialOpener opener, const Clock& clock, TfLunaOptions options = {});
  ~TfLunaUart() override;
  [[nodiscard]] std::string_view driver() const override { return "tfluna"; }
  /// Listens (never writes) until a valid frame arrives or the silence timeout passes.
  Status probe() override;
  /// Parser statistics (for logs and tests).
  [[nodiscard]] uint64_t checksum_errors() const;

 protected:
  Status init() override;
  Result<std::optional<RangeReading>> measure() override;

 private:
  SerialOpener opener_;
  TfLunaOptions options_;
  std::unique_ptr<hal::SerialPort> port_;
  TfLunaParser parser_;
  int64_t last_frame_ns_{0};
  mutable std::mutex stats_mutex_;
  uint64_t checksum_errors_{0};
};

}  // namespace vn::rangefinder
