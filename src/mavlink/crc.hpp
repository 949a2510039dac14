#pragma once
// CRC-16/MCRF4XX (the MAVLink "X.25" checksum) and CRC-8/DVB-S2 (MSP v2).

#include <cstdint>
#include <span>
#include <string_view>

namespace vn::mavlink {

/// Initial value of the MAVLink checksum.
inline constexpr uint16_t kCrcInit = 0xFFFF;

/// Folds one byte into a CRC-16/MCRF4XX.
constexpr uint16_t crc_accumulate(uint8_t byte, uint16_t crc) {
  auto tmp = static_cast<uint8_t>(byte ^ static_cast<uint8_t>(crc & 0xFF));
  tmp = static_cast<uint8_t>(tmp ^ static_cast<uint8_t>(tmp << 4));
  return static_cast<uint16_t>((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4));
}

/// CRC-16/MCRF4XX over bytes, continuing from crc.
uint16_t crc16(std::span<const uint8_t> bytes, uint16_t crc = kCrcInit);

/// CRC_EXTRA of a message from its name and base fields, the way the MAVLink generator computes
/// it: "NAME " then "type name " per base field in wire order (+ array length byte).
struct CrcExtraBuilder {
  uint16_t crc{kCrcInit};
  /// Adds text bytes.
  void add(std::string_view text);
  /// Adds one raw byte (the array length).
  void add_byte(uint8_t byte) { crc = crc_accumulate(byte, crc); }
  /// The folded 8-bit value.
  [[nodiscard]] uint8_t value() const { return static_cast<uint8_t>((crc & 0xFF) ^ (crc >> 8)); }
};

/// CRC-8/DVB-S2 (poly 0xD5, init 0) over bytes, continuing from crc; MSP v2's checksum.
uint8_t crc8_dvb_s2(std::span<const uint8_t> bytes, uint8_t crc = 0);

}  // namespace vn::mavlink
