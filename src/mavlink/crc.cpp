#include "mavlink/crc.hpp"

namespace vn::mavlink {

uint16_t crc16(std::span<const uint8_t> bytes, uint16_t crc) {
  for (const uint8_t b : bytes) crc = crc_accumulate(b, crc);
  return crc;
}

void CrcExtraBuilder::add(std::string_view text) {
  for (const char ch : text) crc = crc_accumulate(static_cast<uint8_t>(ch), crc);
}

uint8_t crc8_dvb_s2(std::span<const uint8_t> bytes, uint8_t crc) {
  for (const uint8_t b : bytes) {
    crc = static_cast<uint8_t>(crc ^ b);
    for (int i = 0; i < 8; ++i) {
      crc = (crc & 0x80) != 0 ? static_cast<uint8_t>((crc << 1) ^ 0xD5)
                              : static_cast<uint8_t>(crc << 1);
    }
  }
  return crc;
}

}  // namespace vn::mavlink
