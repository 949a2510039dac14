#pragma once
// MAVLink framing: v2 encode (with payload truncation), v1/v2 decode, and a streaming parser that
// resynchronises after garbage and counts errors and sequence gaps per sender.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <span>
#include <vector>

#include "core/result.hpp"
#include "mavlink/generated/messages.hpp"

namespace vn::mavlink {

inline constexpr uint8_t kStxV1 = 0xFE;           ///< MAVLink 1 start byte
inline constexpr uint8_t kStxV2 = 0xFD;           ///< MAVLink 2 start byte
inline constexpr uint8_t kIncompatSigned = 0x01;  ///< v2 incompat flag: 13-byte signature follows
inline constexpr size_t kHeaderLenV1 = 6;         ///< STX..msgid
inline constexpr size_t kHeaderLenV2 = 10;        ///< STX..msgid[3]
inline constexpr size_t kSignatureLen = 13;       ///< link id + timestamp + signature
inline constexpr size_t kMaxFrameLen = kHeaderLenV2 + kMaxPayloadLen + 2 + kSignatureLen;

/// Who sends a frame and its sequence number.
struct FrameHeader {
  uint8_t seq{0};     ///< per-sender counter, wraps at 256
  uint8_t sysid{1};   ///< sending system
  uint8_t compid{1};  ///< sending component
};

/// One frame as received (payload zero-filled beyond len).
struct Frame {
  uint8_t version{2};         ///< 1 or 2
  uint8_t incompat_flags{0};  ///< v2 only
  uint8_t compat_flags{0};    ///< v2 only
  uint8_t seq{0};             ///< sender's sequence number
  uint8_t sysid{0};           ///< sending system
  uint8_t compid{0};          ///< sending component
  uint32_t msgid{0};          ///< message id
  uint8_t len{0};             ///< payload bytes on the wire (after truncation)
  bool is_signed{false};      ///< carried a signature (not verified)
  PayloadBuffer payload{};    ///< payload, zero beyond len
};

/// Length of a payload after MAVLink 2 truncation: trailing zeros dropped, at least one byte kept.
size_t truncated_length(const PayloadBuffer& payload, size_t len);

/// Serialises a MAVLink 2 frame from a full payload of len bytes (truncated here).
std::vector<uint8_t> encode_frame_v2(uint32_t msgid, uint8_t crc_extra,
                                     const PayloadBuffer& payload, size_t len,
                                     const FrameHeader& header);
/// Serialises a MAVLink 1 frame (no truncation; base fields only); fails for ids > 255.
Result<std::vector<uint8_t>> encode_frame_v1(uint32_t msgid, uint8_t crc_extra,
                                             const PayloadBuffer& payload, size_t min_len,
                                             const FrameHeader& header);

/// Serialises any known message as a MAVLink 2 frame.
std::vector<uint8_t> encode(const Message& msg, const FrameHeader& header);
/// Serialises a known message (v1 framing, for tests and old peers); fails for ids > 255.
Result<std::vector<uint8_t>> encode_v1(const Message& msg, const FrameHeader& header);

/// Decodes a frame's payload into a known message, or an error naming the id.
Result<Message> decode(const Frame& frame);

/// Decodes a frame as message type M; fails if the id differs.
template <class M>
Result<M> decode_as(const Frame& frame) {
  if (frame.msgid != M::kId) {
    return fail(ErrorCode::kInvalidArgument, "mavlink: frame has msgid {}, expected {} ({})",
                frame.msgid, M::kId, M::kName);
  }
  M m;
  decode_payload(frame.payload, m);
  return m;
}

/// Counters of one sender (sysid, compid) as seen by a parser.
struct SenderStats {
  uint64_t frames{0};    ///< valid frames received
  uint64_t seq_lost{0};  ///< frames missing according to sequence-number gaps
  uint8_t last_seq{0};   ///< last sequence number seen
};

/// Counters of one parser (one link).
struct ParserStats {
  uint64_t frames_ok{0};          ///< valid frames delivered
  uint64_t crc_errors{0};         ///< frames whose checksum did not match
  uint64_t bytes_discarded{0};    ///< bytes skipped while resynchronising
  uint64_t unknown_msgid{0};      ///< frames whose id is in no XML (cannot be checked)
  uint64_t incompat_rejected{0};  ///< v2 frames with incompat flags we do not support
  uint64_t seq_lost{0};           ///< sum of SenderStats::seq_lost
};

/// Streaming MAVLink 1/2 parser; feed it arbitrary chunks of bytes.
class Parser {
 public:
  /// Called for each valid frame.
  using FrameHandler = std::function<void(const Frame&)>;

  /// Consumes bytes, calling on_frame for every complete valid frame.
  void feed(std::span<const uint8_t> bytes, const FrameHandler& on_frame);
  /// Counters so far.
  [[nodiscard]] const ParserStats& stats() const { return stats_; }
  /// Per-sender counters, keyed by (sysid << 8 | compid).
  [[nodiscard]] const std::map<uint16_t, SenderStats>& senders() const { return senders_; }

 private:
  enum class Step { kNeedMore, kConsumed };
  Step try_frame(const FrameHandler& on_frame);
  void note_sender(const Frame& frame);

  std::vector<uint8_t> buf_;
  size_t head_{0};
  ParserStats stats_;
  std::map<uint16_t, SenderStats> senders_;
};

/// Bounded number of senders a parser tracks (extra senders share no stats).
inline constexpr size_t kMaxTrackedSenders = 64;

}  // namespace vn::mavlink
