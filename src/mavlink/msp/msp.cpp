#include "mavlink/msp/msp.hpp"

#include "mavlink/crc.hpp"

namespace vn::mavlink::msp {
namespace {

void put_i32(std::vector<uint8_t>& out, int32_t v) {
  const auto u = static_cast<uint32_t>(v);
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<uint8_t>(u >> (8 * i)));
}

constexpr size_t kHeaderLen = 8;  // '$' 'X' dir flag cmd(2) size(2)
constexpr size_t kMaxPayload = 1024;

}  // namespace

std::vector<uint8_t> encode(const Frame& frame) {
  // Reserved up front and appended: GCC 12 at -O1 with TSan reports a false -Warray-bounds on
  // insert() after an initializer-list construction.
  std::vector<uint8_t> out;
  out.reserve(kHeaderLen + frame.payload.size() + 1);
  for (const uint8_t b : {static_cast<uint8_t>('$'), static_cast<uint8_t>('X'), static_cast<uint8_t>(frame.direction),
                          frame.flag, static_cast<uint8_t>(frame.cmd & 0xFF), static_cast<uint8_t>(frame.cmd >> 8),
                          static_cast<uint8_t>(frame.payload.size() & 0xFF),
                          static_cast<uint8_t>(frame.payload.size() >> 8)}) {
    out.push_back(b);
  }
  for (const uint8_t b : frame.payload) out.push_back(b);
  out.push_back(crc8_dvb_s2(std::span<const uint8_t>(out).subspan(3)));
  return out;
}

std::vector<uint8_t> optic_flow_payload(uint8_t quality, int32_t motion_x, int32_t motion_y) {
  std::vector<uint8_t> p = {quality};
  put_i32(p, motion_x);
  put_i32(p, motion_y);
  return p;
}

std::vector<uint8_t> rangefinder_payload(uint8_t quality, int32_t distance_mm) {
  std::vector<uint8_t> p = {quality};
  put_i32(p, distance_mm);
  return p;
}

void Parser::feed(std::span<const uint8_t> bytes,
                  const std::function<void(const Frame&)>& on_frame) {
  buf_.insert(buf_.end(), bytes.begin(), bytes.end());
  size_t pos = 0;
  while (buf_.size() - pos >= 3) {
    const uint8_t* p = buf_.data() + pos;
    if (p[0] != '$' || p[1] != 'X' || (p[2] != '<' && p[2] != '>' && p[2] != '!')) {
      ++pos;
      ++stats_.bytes_discarded;
      continue;
    }
    if (buf_.size() - pos < kHeaderLen) break;
    const size_t size = static_cast<size_t>(p[6] | (p[7] << 8));
    if (size > kMaxPayload) {
      ++pos;
      ++stats_.bytes_discarded;
      continue;
    }
    if (buf_.size() - pos < kHeaderLen + size + 1) break;
    const uint8_t crc = crc8_dvb_s2(std::span<const uint8_t>(p + 3, 5 + size));
    if (crc != p[kHeaderLen + size]) {
      ++stats_.crc_errors;
      ++pos;
      ++stats_.bytes_discarded;
      continue;
    }
    Frame f;
    f.direction = static_cast<char>(p[2]);
    f.flag = p[3];
    f.cmd = static_cast<uint16_t>(p[4] | (p[5] << 8));
    f.payload.assign(p + kHeaderLen, p + kHeaderLen + size);
    pos += kHeaderLen + size + 1;
    ++stats_.frames_ok;
    on_frame(f);
  }
  buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(pos));
}

}  // namespace vn::mavlink::msp
