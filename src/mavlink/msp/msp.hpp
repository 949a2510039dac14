#pragma once
// MSP v2 framing (iNav): "$X" + direction + flag + cmd u16 LE + size u16 LE + payload + crc8
// DVB-S2.

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

namespace vn::mavlink::msp {

inline constexpr uint16_t kSensorRangefinder = 0x1F01;  ///< MSP2_SENSOR_RANGEFINDER
inline constexpr uint16_t kSensorOpticFlow = 0x1F02;    ///< MSP2_SENSOR_OPTIC_FLOW

/// One MSP v2 frame.
struct Frame {
  char direction{'<'};           ///< '<' to the FC, '>' from it, '!' error
  uint8_t flag{0};               ///< MSP v2 flag byte
  uint16_t cmd{0};               ///< command id
  std::vector<uint8_t> payload;  ///< payload bytes
};

/// Serialises a v2 frame.
std::vector<uint8_t> encode(const Frame& frame);

/// MSP2_SENSOR_OPTIC_FLOW payload: quality 0–255, motion in iNav counts.
std::vector<uint8_t> optic_flow_payload(uint8_t quality, int32_t motion_x, int32_t motion_y);
/// MSP2_SENSOR_RANGEFINDER payload: quality 0–255, distance in mm (negative = out of range).
std::vector<uint8_t> rangefinder_payload(uint8_t quality, int32_t distance_mm);

/// Counters of an MSP parser.
struct ParserStats {
  uint64_t frames_ok{0};        ///< valid frames
  uint64_t crc_errors{0};       ///< checksum mismatches
  uint64_t bytes_discarded{0};  ///< bytes skipped while resynchronising
};

/// Streaming MSP v2 parser (for tests and the simulated FC).
class Parser {
 public:
  /// Consumes bytes, calling on_frame for each valid frame.
  void feed(std::span<const uint8_t> bytes, const std::function<void(const Frame&)>& on_frame);
  /// Counters so far.
  [[nodiscard]] const ParserStats& stats() const { return stats_; }

 private:
  std::vector<uint8_t> buf_;
  ParserStats stats_;
};

}  // namespace vn::mavlink::msp
