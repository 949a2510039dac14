#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <variant>

#include "fill.hpp"
#include "mavlink/codec.hpp"
#include "mavlink/crc.hpp"

namespace vn::mavlink {
namespace {

std::span<const uint8_t> bytes_of(std::string_view s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

TEST(Crc, Mcrf4xxCheckValue) {
  // CRC-16/MCRF4XX catalogue check value.
  EXPECT_EQ(crc16(bytes_of("123456789")), 0x6F91);
}

TEST(Crc, Dvbs2CheckValue) {
  // CRC-8/DVB-S2 catalogue check value.
  EXPECT_EQ(crc8_dvb_s2(bytes_of("123456789")), 0xBC);
}

uint8_t crc_extra_from_table(const MessageInfo& info) {
  CrcExtraBuilder b;
  b.add(info.name);
  b.add(" ");
  for (const FieldInfo& f : info.fields) {
    if (f.extension) continue;
    b.add(f.xml_type);
    b.add(" ");
    b.add(f.xml_name);
    b.add(" ");
    if (f.array_len > 0) b.add_byte(f.array_len);
  }
  return b.value();
}

TEST(CrcExtra, RecomputedFromFieldTablesMatchesDesignList) {
  // DESIGN §6 list of CRC_EXTRA values.
  const std::map<uint32_t, int> design = {{0, 50},   {24, 24},   {27, 144},  {30, 39},   {33, 104},
                                          {74, 20},  {100, 175}, {102, 158}, {103, 208}, {106, 138},
                                          {111, 34}, {116, 76},  {132, 85},  {253, 83},  {331, 91}};
  for (const auto& [id, crc] : design) {
    const MessageInfo* info = find_message_info(id);
    ASSERT_NE(info, nullptr) << id;
    EXPECT_EQ(crc_extra_from_table(*info), crc) << info->name;
    EXPECT_EQ(info->crc_extra, crc) << info->name;
  }
}

TEST(CrcExtra, EveryTableEntryIsSelfConsistent) {
  for (const MessageInfo& info : all_message_infos()) {
    EXPECT_EQ(crc_extra_from_table(info), info.crc_extra) << info.name;
    const CrcEntry* e = find_crc_entry(info.id);
    ASSERT_NE(e, nullptr);
    EXPECT_EQ(e->crc_extra, info.crc_extra);
    EXPECT_EQ(e->min_len, info.min_len);
    EXPECT_EQ(e->max_len, info.max_len);
  }
}

size_t elem_size(FieldType t) {
  switch (t) {
    case FieldType::kU8:
    case FieldType::kI8:
    case FieldType::kChar:
      return 1;
    case FieldType::kU16:
    case FieldType::kI16:
      return 2;
    case FieldType::kU32:
    case FieldType::kI32:
    case FieldType::kF32:
      return 4;
    case FieldType::kU64:
    case FieldType::kI64:
    case FieldType::kF64:
      return 8;
  }
  return 0;
}

TEST(Layout, BaseFieldsSortedBySizeThenExtensionsContiguous) {
  for (const MessageInfo& info : all_message_infos()) {
    size_t offset = 0;
    size_t last_size = 8;
    bool in_ext = false;
    for (const FieldInfo& f : info.fields) {
      EXPECT_EQ(f.offset, offset) << info.name << "." << f.xml_name;
      if (f.extension) {
        in_ext = true;
      } else {
        EXPECT_FALSE(in_ext) << info.name << ": base field after an extension";
        EXPECT_LE(elem_size(f.type), last_size) << info.name << "." << f.xml_name;
        last_size = elem_size(f.type);
      }
      offset += elem_size(f.type) * std::max<size_t>(1, f.array_len);
      if (!f.extension) {
        EXPECT_LE(offset, info.min_len);
      }
    }
    EXPECT_EQ(offset, info.max_len) << info.name;
  }
}

TEST(Layout, KnownLengthsFromTheSpec) {
  EXPECT_EQ(Heartbeat::kMinLen, 9);
  EXPECT_EQ(OpticalFlowRad::kMinLen, 44);
  EXPECT_EQ(OpticalFlow::kMinLen, 26);
  EXPECT_EQ(OpticalFlow::kMaxLen, 34);
  EXPECT_EQ(DistanceSensor::kMinLen, 14);
  EXPECT_EQ(Odometry::kMinLen, 230);
  EXPECT_EQ(Odometry::kMaxLen, 233);
  EXPECT_EQ(Timesync::kMinLen, 16);
  // OPTICAL_FLOW wire order: time_usec(8), flow_comp_m_x, flow_comp_m_y, ground_distance (4 each),
  // flow_x, flow_y (2), sensor_id, quality (1), then extensions flow_rate_x, flow_rate_y.
  const MessageInfo* of = find_message_info(OpticalFlow::kId);
  ASSERT_NE(of, nullptr);
  const char* order[] = {"time_usec",   "flow_comp_m_x", "flow_comp_m_y", "ground_distance",
                         "flow_x",      "flow_y",        "sensor_id",     "quality",
                         "flow_rate_x", "flow_rate_y"};
  ASSERT_EQ(of->fields.size(), std::size(order));
  for (size_t i = 0; i < std::size(order); ++i) EXPECT_EQ(of->fields[i].xml_name, order[i]);
}

template <class M>
void expect_round_trip(uint64_t seed) {
  M in;
  testing::fill(in, seed);
  const auto bytes = encode(Message{in}, FrameHeader{7, 42, 198});
  Parser parser;
  int got = 0;
  parser.feed(bytes, [&](const Frame& f) {
    ++got;
    EXPECT_EQ(f.version, 2);
    EXPECT_EQ(f.msgid, M::kId);
    EXPECT_EQ(f.seq, 7);
    EXPECT_EQ(f.sysid, 42);
    EXPECT_EQ(f.compid, 198);
    auto out = decode_as<M>(f);
    ASSERT_TRUE(out.has_value());
    PayloadBuffer a{}, b{};
    encode_payload(in, a);
    encode_payload(*out, b);
    EXPECT_EQ(a, b) << M::kName;  // byte-compare: NaN-safe and covers every field
  });
  EXPECT_EQ(got, 1) << M::kName;
  EXPECT_EQ(parser.stats().crc_errors, 0u);
}

TEST(Codec, EveryMessageRoundTripsThroughV2) {
  std::apply([](auto... m) { (expect_round_trip<decltype(m)>(0x1234 + decltype(m)::kId), ...); },
             std::tuple<Heartbeat, SystemTime, ParamRequestRead, ParamValue, ParamSet, GpsRawInt,
                        RawImu, Attitude, LocalPositionNed, GlobalPositionInt, SetGpsGlobalOrigin,
                        VfrHud, CommandLong, CommandAck, OpticalFlow, VisionPositionEstimate,
                        VisionSpeedEstimate, OpticalFlowRad, SimState, Timesync, ScaledImu2,
                        DistanceSensor, EkfStatusReport, Statustext, Odometry>{});
}

TEST(Codec, TrailingZerosAreTruncatedButOneByteKept) {
  Odometry odo;
  odo.time_usec = 5;  // everything else zero
  auto bytes = encode(Message{odo}, {});
  EXPECT_EQ(bytes[1], 1);  // only the first byte of time_usec is non-zero
  EXPECT_EQ(bytes.size(), kHeaderLenV2 + 1 + 2);

  Heartbeat zero;
  bytes = encode(Message{zero}, {});
  EXPECT_EQ(bytes[1], 1);  // all-zero payload keeps one byte

  OpticalFlow of;
  of.quality = 200;  // last base byte; extensions zero → stops at the base length
  bytes = encode(Message{of}, {});
  EXPECT_EQ(bytes[1], OpticalFlow::kMinLen);
  of.flow_rate_y_rad_s = 0.5f;
  bytes = encode(Message{of}, {});
  EXPECT_EQ(bytes[1], OpticalFlow::kMaxLen);
}

TEST(Codec, ShortPayloadIsZeroFilledOnReceive) {
  Odometry odo;
  testing::fill(odo, 9);
  odo.reset_counter = 3;
  odo.estimator_type = 0;
  odo.quality_pct = 0;
  auto bytes = encode(Message{odo}, {});
  EXPECT_EQ(bytes[1], Odometry::kMinLen + 1);
  Parser parser;
  bool seen = false;
  parser.feed(bytes, [&](const Frame& f) {
    auto out = decode_as<Odometry>(f);
    ASSERT_TRUE(out);
    EXPECT_EQ(out->reset_counter, 3);
    EXPECT_EQ(out->estimator_type, 0);
    EXPECT_EQ(out->quality_pct, 0);
    EXPECT_EQ(out->x_m, odo.x_m);
    for (size_t i = f.len; i < f.payload.size(); ++i) ASSERT_EQ(f.payload[i], 0);
    seen = true;
  });
  EXPECT_TRUE(seen);
}

TEST(Codec, V1FramesAreParsed) {
  Attitude att;
  testing::fill(att, 3);
  auto v1 = encode_v1(Message{att}, FrameHeader{9, 1, 1});
  ASSERT_TRUE(v1);
  ASSERT_EQ((*v1)[0], kStxV1);
  EXPECT_EQ(v1->size(), kHeaderLenV1 + Attitude::kMinLen + 2);
  Parser parser;
  int n = 0;
  parser.feed(*v1, [&](const Frame& f) {
    ++n;
    EXPECT_EQ(f.version, 1);
    auto out = decode_as<Attitude>(f);
    ASSERT_TRUE(out);
    EXPECT_EQ(out->roll_rad, att.roll_rad);
    EXPECT_EQ(out->yawspeed_rad_s, att.yawspeed_rad_s);
  });
  EXPECT_EQ(n, 1);
  EXPECT_FALSE(encode_v1(Message{Odometry{}}, {}).has_value());  // id 331 needs v2
}

TEST(Codec, DecodeAsRejectsOtherIds) {
  Frame f;
  f.msgid = Heartbeat::kId;
  auto r = decode_as<Attitude>(f);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("ATTITUDE"), std::string::npos);
}

TEST(Parser, ResynchronisesAfterGarbageAndCountsCrcErrors) {
  Heartbeat hb;
  hb.type = 18;
  hb.system_status = 4;
  const auto good = encode(Message{hb}, FrameHeader{0, 1, 1});
  auto corrupt = encode(Message{hb}, FrameHeader{1, 1, 1});
  corrupt[12] ^= 0x40;  // flip a payload bit

  std::vector<uint8_t> stream = {0x00, 0x13, 0xFD, 0x02, 0xFE};  // garbage incl. false STX bytes
  stream.insert(stream.end(), good.begin(), good.end());
  stream.insert(stream.end(), corrupt.begin(), corrupt.end());
  stream.push_back(0x55);
  const auto good2 = encode(Message{hb}, FrameHeader{2, 1, 1});
  stream.insert(stream.end(), good2.begin(), good2.end());
  // The false v1 STX (0xFE) claims a 253-byte payload: the parser waits for it, fails its CRC
  // and rescans, so the good frames behind it arrive late but are not lost.
  stream.insert(stream.end(), 300, 0x00);

  for (size_t chunk : {size_t{1}, size_t{3}, size_t{7}, stream.size()}) {
    Parser parser;
    std::vector<uint8_t> seqs;
    for (size_t i = 0; i < stream.size(); i += chunk) {
      const size_t n = std::min(chunk, stream.size() - i);
      parser.feed(std::span<const uint8_t>(stream).subspan(i, n),
                  [&](const Frame& f) { seqs.push_back(f.seq); });
    }
    EXPECT_EQ(seqs, (std::vector<uint8_t>{0, 2})) << "chunk " << chunk;
    EXPECT_EQ(parser.stats().frames_ok, 2u);
    EXPECT_GE(parser.stats().crc_errors, 1u);
    EXPECT_GE(parser.stats().bytes_discarded, corrupt.size());
    EXPECT_EQ(parser.stats().seq_lost, 1u);  // seq 1 was the corrupt one
  }
}

TEST(Parser, CountsSequenceGapsPerSender) {
  Parser parser;
  auto send = [&](uint8_t seq, uint8_t sysid, uint8_t compid) {
    parser.feed(encode(Message{Heartbeat{}}, FrameHeader{seq, sysid, compid}), [](const Frame&) {});
  };
  send(250, 1, 1);
  send(10, 2, 198);
  send(253, 1, 1);  // 2 lost
  send(11, 2, 198);
  send(1, 1, 1);     // wraps: 254, 255, 0 lost → 3
  send(11, 2, 198);  // duplicate, not 255 lost
  const auto& s = parser.senders();
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s.at((1 << 8) | 1).seq_lost, 5u);
  EXPECT_EQ(s.at((1 << 8) | 1).frames, 3u);
  EXPECT_EQ(s.at((2 << 8) | 198).seq_lost, 0u);
  EXPECT_EQ(parser.stats().seq_lost, 5u);
}

TEST(Parser, SkipsSignatureOfSignedFrames) {
  Heartbeat hb;
  hb.custom_mode = 77;
  auto frame = encode(Message{hb}, {});
  frame[2] = kIncompatSigned;
  // Recompute the CRC over the changed header.
  const size_t body = frame.size() - 2;
  uint16_t crc = crc16(std::span<const uint8_t>(frame).subspan(1, body - 1));
  crc = crc_accumulate(Heartbeat::kCrcExtra, crc);
  frame[body] = static_cast<uint8_t>(crc & 0xFF);
  frame[body + 1] = static_cast<uint8_t>(crc >> 8);
  frame.insert(frame.end(), kSignatureLen, 0xFD);  // signature bytes that look like STX
  const auto next = encode(Message{hb}, FrameHeader{1, 1, 1});
  frame.insert(frame.end(), next.begin(), next.end());
  Parser parser;
  std::vector<bool> signed_flags;
  parser.feed(frame, [&](const Frame& f) { signed_flags.push_back(f.is_signed); });
  EXPECT_EQ(signed_flags, (std::vector<bool>{true, false}));
  EXPECT_EQ(parser.stats().bytes_discarded, 0u);
}

TEST(Parser, RejectsUnknownIncompatFlagsAndUnknownIds) {
  auto frame = encode(Message{Heartbeat{}}, {});
  frame[2] = 0x02;
  Parser parser;
  int n = 0;
  parser.feed(frame, [&](const Frame&) { ++n; });
  EXPECT_EQ(n, 0);
  EXPECT_EQ(parser.stats().incompat_rejected, 1u);

  PayloadBuffer payload{};
  payload[0] = 1;
  const auto unknown = encode_frame_v2(0xABCDEF, 0, payload, 1, {});
  Parser p2;
  p2.feed(unknown, [&](const Frame&) { ++n; });
  EXPECT_EQ(n, 0);
  EXPECT_EQ(p2.stats().unknown_msgid, 1u);
}

TEST(Parser, ChecksCrcOfMessagesItDoesNotDecode) {
  // SYS_STATUS (1) is in the XML but not in our typed set: the frame is valid, decode() says so.
  const CrcEntry* e = find_crc_entry(1);
  ASSERT_NE(e, nullptr);
  PayloadBuffer payload{};
  payload[0] = 0x11;
  const auto frame = encode_frame_v2(1, e->crc_extra, payload, e->min_len, {});
  Parser parser;
  int n = 0;
  parser.feed(frame, [&](const Frame& f) {
    ++n;
    EXPECT_FALSE(decode(f).has_value());
  });
  EXPECT_EQ(n, 1);
  EXPECT_EQ(parser.stats().crc_errors, 0u);
}

}  // namespace
}  // namespace vn::mavlink
