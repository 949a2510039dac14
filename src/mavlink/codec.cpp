#include "mavlink/codec.hpp"

#include <algorithm>

#include "mavlink/crc.hpp"

namespace vn::mavlink {

size_t truncated_length(const PayloadBuffer& payload, size_t len) {
  while (len > 1 && payload[len - 1] == 0) --len;
  return len;
}

std::vector<uint8_t> encode_frame_v2(uint32_t msgid, uint8_t crc_extra,
                                     const PayloadBuffer& payload, size_t len,
                                     const FrameHeader& header) {
  const size_t n = truncated_length(payload, std::min(len, kMaxPayloadLen));
  std::vector<uint8_t> out;
  out.reserve(kHeaderLenV2 + n + 2);
  out.push_back(kStxV2);
  out.push_back(static_cast<uint8_t>(n));
  out.push_back(0);  // incompat flags: we never sign
  out.push_back(0);  // compat flags
  out.push_back(header.seq);
  out.push_back(header.sysid);
  out.push_back(header.compid);
  out.push_back(static_cast<uint8_t>(msgid & 0xFF));
  out.push_back(static_cast<uint8_t>((msgid >> 8) & 0xFF));
  out.push_back(static_cast<uint8_t>((msgid >> 16) & 0xFF));
  out.insert(out.end(), payload.begin(), payload.begin() + static_cast<std::ptrdiff_t>(n));
  uint16_t crc = crc16(std::span<const uint8_t>(out).subspan(1));
  crc = crc_accumulate(crc_extra, crc);
  out.push_back(static_cast<uint8_t>(crc & 0xFF));
  out.push_back(static_cast<uint8_t>(crc >> 8));
  return out;
}

Result<std::vector<uint8_t>> encode_frame_v1(uint32_t msgid, uint8_t crc_extra,
                                             const PayloadBuffer& payload, size_t min_len,
                                             const FrameHeader& header) {
  if (msgid > 255) {
    return fail(ErrorCode::kInvalidArgument, "mavlink: msgid {} does not fit a MAVLink 1 frame",
                msgid);
  }
  std::vector<uint8_t> out;
  out.reserve(kHeaderLenV1 + min_len + 2);
  out.push_back(kStxV1);
  out.push_back(static_cast<uint8_t>(min_len));
  out.push_back(header.seq);
  out.push_back(header.sysid);
  out.push_back(header.compid);
  out.push_back(static_cast<uint8_t>(msgid));
  out.insert(out.end(), payload.begin(), payload.begin() + static_cast<std::ptrdiff_t>(min_len));
  uint16_t crc = crc16(std::span<const uint8_t>(out).subspan(1));
  crc = crc_accumulate(crc_extra, crc);
  out.push_back(static_cast<uint8_t>(crc & 0xFF));
  out.push_back(static_cast<uint8_t>(crc >> 8));
  return out;
}

std::vector<uint8_t> encode(const Message& msg, const FrameHeader& header) {
  PayloadBuffer payload{};
  uint32_t id = 0;
  const size_t len = encode_message(msg, payload, id);
  const MessageInfo* info = find_message_info(id);
  return encode_frame_v2(id, info->crc_extra, payload, len, header);
}

Result<std::vector<uint8_t>> encode_v1(const Message& msg, const FrameHeader& header) {
  PayloadBuffer payload{};
  uint32_t id = 0;
  (void)encode_message(msg, payload, id);
  const MessageInfo* info = find_message_info(id);
  return encode_frame_v1(id, info->crc_extra, payload, info->min_len, header);
}

Result<Message> decode(const Frame& frame) {
  auto msg = decode_message(frame.msgid, frame.payload);
  if (!msg) {
    return fail(ErrorCode::kNotFound, "mavlink: no decoder for msgid {}", frame.msgid);
  }
  return *msg;
}

void Parser::feed(std::span<const uint8_t> bytes, const FrameHandler& on_frame) {
  if (head_ > 0 && head_ == buf_.size()) {
    buf_.clear();
    head_ = 0;
  }
  buf_.insert(buf_.end(), bytes.begin(), bytes.end());
  while (head_ < buf_.size()) {
    if (try_frame(on_frame) == Step::kNeedMore) break;
  }
  // Compact so the buffer never grows beyond one partial frame plus the last chunk.
  if (head_ > 0) {
    buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(head_));
    head_ = 0;
  }
}

Parser::Step Parser::try_frame(const FrameHandler& on_frame) {
  const uint8_t* p = buf_.data() + head_;
  const size_t avail = buf_.size() - head_;
  auto skip_one = [&] {
    ++head_;
    ++stats_.bytes_discarded;
    return Step::kConsumed;
  };
  if (p[0] != kStxV1 && p[0] != kStxV2) return skip_one();
  const bool v2 = p[0] == kStxV2;
  const size_t header_len = v2 ? kHeaderLenV2 : kHeaderLenV1;
  if (avail < header_len) return Step::kNeedMore;
  const uint8_t len = p[1];
  Frame frame;
  frame.version = v2 ? 2 : 1;
  frame.len = len;
  if (v2) {
    frame.incompat_flags = p[2];
    frame.compat_flags = p[3];
    frame.seq = p[4];
    frame.sysid = p[5];
    frame.compid = p[6];
    frame.msgid = static_cast<uint32_t>(p[7]) | (static_cast<uint32_t>(p[8]) << 8) |
                  (static_cast<uint32_t>(p[9]) << 16);
    if ((frame.incompat_flags & ~kIncompatSigned) != 0) {
      // A flag we do not understand: the spec says drop; resync from the next byte.
      ++stats_.incompat_rejected;
      return skip_one();
    }
    frame.is_signed = (frame.incompat_flags & kIncompatSigned) != 0;
  } else {
    frame.seq = p[2];
    frame.sysid = p[3];
    frame.compid = p[4];
    frame.msgid = p[5];
  }
  const size_t total = header_len + len + 2 + (frame.is_signed ? kSignatureLen : 0);
  const CrcEntry* entry = find_crc_entry(frame.msgid);
  if (entry == nullptr) {
    ++stats_.unknown_msgid;
    return skip_one();
  }
  if (avail < total) return Step::kNeedMore;
  uint16_t crc = crc16(std::span<const uint8_t>(p + 1, header_len - 1 + len));
  crc = crc_accumulate(entry->crc_extra, crc);
  const uint16_t wire_crc =
      static_cast<uint16_t>(p[header_len + len] | (p[header_len + len + 1] << 8));
  if (crc != wire_crc) {
    ++stats_.crc_errors;
    return skip_one();  // the STX may have been garbage; rescan from the next byte
  }
  std::copy(p + header_len, p + header_len + len, frame.payload.begin());
  head_ += total;
  ++stats_.frames_ok;
  note_sender(frame);
  on_frame(frame);
  return Step::kConsumed;
}

void Parser::note_sender(const Frame& frame) {
  const auto key = static_cast<uint16_t>((frame.sysid << 8) | frame.compid);
  auto it = senders_.find(key);
  if (it == senders_.end()) {
    if (senders_.size() >= kMaxTrackedSenders) return;
    senders_.emplace(key, SenderStats{1, 0, frame.seq});
    return;
  }
  SenderStats& s = it->second;
  const auto gap = static_cast<uint8_t>(frame.seq - s.last_seq - 1);
  // A gap of 255 is a duplicate/repeat, not 255 lost frames.
  if (gap != 0 && gap != 255) {
    s.seq_lost += gap;
    stats_.seq_lost += gap;
  }
  s.last_seq = frame.seq;
  ++s.frames;
}

}  // namespace vn::mavlink
