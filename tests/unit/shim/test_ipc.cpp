#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <msgpack.hpp>

#include "shim/ipc.hpp"

namespace vn::shim {
namespace {

template <class T>
T roundtrip(const T& in) {
  auto body = encode(in);
  EXPECT_TRUE(body.has_value());
  auto out = decode(*body);
  EXPECT_TRUE(out.has_value()) << (out ? "" : out.error().message);
  EXPECT_TRUE(std::holds_alternative<T>(*out));
  return std::get<T>(*out);
}

// Packs a map from key/value pairs so tests can build exactly the malformed message they need.
std::vector<uint8_t> pack_map(const std::function<void(msgpack::packer<msgpack::sbuffer>&)>& body,
                              uint32_t n) {
  msgpack::sbuffer buf;
  msgpack::packer<msgpack::sbuffer> pk(&buf);
  pk.pack_map(n);
  body(pk);
  const auto* p = reinterpret_cast<const uint8_t*>(buf.data());
  return {p, p + buf.size()};
}

std::string decode_error(const std::vector<uint8_t>& body) {
  auto r = decode(body);
  EXPECT_FALSE(r.has_value());
  return r ? std::string() : r.error().message;
}

TEST(Ipc, HelloAndAckRoundTrip) {
  auto h = roundtrip(Hello{1, "vision-nav-vio"});
  EXPECT_EQ(h.protocol_version, 1);
  EXPECT_EQ(h.engine, "vision-nav-vio");
  EXPECT_EQ(roundtrip(HelloAck{1}).protocol_version, 1);
}

TEST(Ipc, ConfigRoundTripKeepsEveryField) {
  Config c;
  c.intrinsics = {"radtan", 410.5, 411.25, 320.0, 240.5, 640, 480, {0.1, -0.2, 0.001, 0.002}};
  for (int i = 0; i < 16; ++i) c.T_cam_imu[static_cast<std::size_t>(i)] = i * 0.5 - 3.0;
  c.timeshift_cam_imu_s = -0.0042;
  c.imu_rate_hz = 400.0;
  c.camera_rate_hz = 30.0;
  auto d = roundtrip(c);
  EXPECT_EQ(d.intrinsics.model, "radtan");
  EXPECT_DOUBLE_EQ(d.intrinsics.fy, 411.25);
  EXPECT_DOUBLE_EQ(d.intrinsics.cy, 240.5);
  EXPECT_EQ(d.intrinsics.width, 640u);
  EXPECT_EQ(d.intrinsics.distortion_coeffs, c.intrinsics.distortion_coeffs);
  EXPECT_EQ(d.T_cam_imu, c.T_cam_imu);
  EXPECT_DOUBLE_EQ(d.timeshift_cam_imu_s, -0.0042);
  EXPECT_DOUBLE_EQ(d.imu_rate_hz, 400.0);
}

TEST(Ipc, ImuFramePoseAliveLogShutdownRoundTrip) {
  auto i = roundtrip(Imu{-5, {0.1, 0.2, 0.3}, {0.0, 0.0, 9.81}});
  EXPECT_EQ(i.ts_us, -5);
  EXPECT_DOUBLE_EQ(i.accel[2], 9.81);
  auto f = roundtrip(FrameReady{123456789, 0, 3, 640, 480, 640, PixelFormat::kNv12});
  EXPECT_EQ(f.seq, 0u);
  EXPECT_EQ(f.slot, 3u);
  EXPECT_EQ(f.format, PixelFormat::kNv12);
  Pose p;
  p.ts_us = 42;
  p.position = {1, -2, 3};
  p.orientation_quat = {0.0, 1.0, 0.0, 0.0};
  p.velocity = {0.5, 0, -0.5};
  p.covariance[20] = 0.25;
  p.feature_count = 77;
  p.reset_counter = 2;
  p.state = "converged";
  auto q = roundtrip(p);
  EXPECT_EQ(q.position, p.position);
  EXPECT_EQ(q.orientation_quat, p.orientation_quat);
  EXPECT_DOUBLE_EQ(q.covariance[20], 0.25);
  EXPECT_EQ(q.feature_count, 77u);
  EXPECT_EQ(q.state, "converged");
  EXPECT_FALSE(q.velocity_covariance);  // absent on the wire = unknown
  p.velocity_covariance = std::array<double, 6>{0.01, 0.0, 0.002, 0.02, 0.0, 0.03};
  auto qv = roundtrip(p);
  ASSERT_TRUE(qv.velocity_covariance);
  EXPECT_DOUBLE_EQ((*qv.velocity_covariance)[2], 0.002);
  EXPECT_DOUBLE_EQ((*qv.velocity_covariance)[5], 0.03);
  EXPECT_EQ(roundtrip(Alive{9, 1234}).rss_kb, 1234u);
  EXPECT_EQ(roundtrip(Log{"warn", "lost track"}).msg, "lost track");
  roundtrip(Shutdown{});
}

// msgpack-c writes integral doubles as integers and converts exactly 2^64 to uint64 on the way
// (undefined; fuzz_ipc_decode found it): our encoder writes that value as a float64 and it
// comes back as itself. Its neighbours and the largest exact integers still round-trip.
TEST(Ipc, DoublesAtTheUint64BoundaryRoundTrip) {
  const double two_64 = 0x1p64;
  for (double v :
       {two_64, std::nextafter(two_64, 0.0), std::nextafter(two_64, 1e30), -0x1p63, 0x1p53}) {
    const auto i = roundtrip(Imu{7, {v, 0.0, -v}, {0.0, 0.0, 9.81}});
    EXPECT_EQ(i.gyro[0], v);
    EXPECT_EQ(i.gyro[2], -v);
  }
  // Byte for byte: 2^64 is a float64 (0xcb) on the wire, not an integer.
  auto body = encode(Imu{7, {two_64, 0.0, 0.0}, {0.0, 0.0, 0.0}});
  ASSERT_TRUE(body.has_value());
  const std::vector<uint8_t> float64_two_64{0xcb, 0x43, 0xf0, 0, 0, 0, 0, 0, 0};
  EXPECT_NE(std::search(body->begin(), body->end(), float64_two_64.begin(), float64_two_64.end()),
            body->end());
}

TEST(Ipc, RejectsUnknownProtocolVersion) {
  auto body = encode(Hello{2, "x"});
  ASSERT_TRUE(body);
  const auto msg = decode_error(*body);
  EXPECT_NE(msg.find("hello.protocol_version"), std::string::npos) << msg;
  EXPECT_NE(msg.find("unsupported version 2"), std::string::npos) << msg;
  auto ack = encode(HelloAck{0});
  ASSERT_TRUE(ack);
  EXPECT_NE(decode_error(*ack).find("hello_ack.protocol_version"), std::string::npos);
}

TEST(Ipc, RejectsUnknownTypeAndMissingType) {
  auto unknown = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("teleport");
      },
      1);
  EXPECT_NE(decode_error(unknown).find("unknown type 'teleport'"), std::string::npos);
  auto untyped = pack_map(
      [](auto& pk) {
        pk.pack("ts_us");
        pk.pack(1);
      },
      1);
  EXPECT_NE(decode_error(untyped).find("message.type: missing"), std::string::npos);
  auto int_type = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack(3);
      },
      1);
  EXPECT_NE(decode_error(int_type).find("message.type: expected string, got integer"),
            std::string::npos);
}

TEST(Ipc, RejectsMissingFieldNamingIt) {
  auto imu = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("imu");
        pk.pack("ts_us");
        pk.pack(10);
        pk.pack("gyro");
        pk.pack(std::vector<double>{0, 0, 0});
      },
      3);
  EXPECT_EQ(decode_error(imu), "imu.accel: missing field");
}

TEST(Ipc, RejectsWrongTypesNamingTheField) {
  auto str_ts = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("alive");
        pk.pack("ts_us");
        pk.pack("now");
        pk.pack("rss_kb");
        pk.pack(1);
      },
      3);
  EXPECT_EQ(decode_error(str_ts), "alive.ts_us: expected integer, got string");
  auto neg = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("alive");
        pk.pack("ts_us");
        pk.pack(1);
        pk.pack("rss_kb");
        pk.pack(-4);
      },
      3);
  EXPECT_EQ(decode_error(neg), "alive.rss_kb: must be non-negative, got -4");
  auto short_gyro = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("imu");
        pk.pack("ts_us");
        pk.pack(10);
        pk.pack("gyro");
        pk.pack(std::vector<double>{0, 0});
        pk.pack("accel");
        pk.pack(std::vector<double>{0, 0, 0});
      },
      4);
  EXPECT_EQ(decode_error(short_gyro), "imu.gyro: expected 3 numbers, got 2");
  auto str_elem = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("imu");
        pk.pack("ts_us");
        pk.pack(10);
        pk.pack("gyro");
        pk.pack_array(3);
        pk.pack(0.0);
        pk.pack("x");
        pk.pack(0.0);
        pk.pack("accel");
        pk.pack(std::vector<double>{0, 0, 0});
      },
      4);
  EXPECT_EQ(decode_error(str_elem), "imu.gyro[1]: expected number, got string");
  auto big_slot = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("frame_ready");
        pk.pack("ts_us");
        pk.pack(1);
        pk.pack("seq");
        pk.pack(0);
        pk.pack("slot");
        pk.pack(uint64_t{1} << 33);
        pk.pack("width");
        pk.pack(1);
        pk.pack("height");
        pk.pack(1);
        pk.pack("stride");
        pk.pack(1);
        pk.pack("format");
        pk.pack(0);
      },
      8);
  EXPECT_NE(decode_error(big_slot).find("frame_ready.slot"), std::string::npos);
  auto bad_format = encode(FrameReady{1, 0, 0, 1, 1, 1, PixelFormat::kGray8});
  ASSERT_TRUE(bad_format);
  // Patch the format value (last byte, a positive fixint) to 7.
  bad_format->back() = 7;
  EXPECT_EQ(decode_error(*bad_format), "frame_ready.format: unknown format 7");
}

TEST(Ipc, NestedConfigErrorsNameThePath) {
  Config c;
  c.intrinsics.model = "radtan";
  auto body = encode(c);
  ASSERT_TRUE(body);
  auto ok_decode = decode(*body);
  ASSERT_TRUE(ok_decode);
  auto no_fx = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("config");
        pk.pack("intrinsics");
        pk.pack_map(1);
        pk.pack("model");
        pk.pack("radtan");
      },
      2);
  EXPECT_EQ(decode_error(no_fx), "config.intrinsics.fx: missing field");
}

TEST(Ipc, RejectsBadPoseStateNonFiniteAndNonUnitQuaternion) {
  Pose p;
  p.state = "flying";
  EXPECT_EQ(decode_error(*encode(p)), "pose.state: unknown state 'flying'");
  p.state = "init";
  p.position[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(decode_error(*encode(p)), "pose.position[1]: not finite");
  p.position[1] = 0.0;
  p.orientation_quat = {0.5, 0.0, 0.0, 0.0};
  EXPECT_NE(decode_error(*encode(p)).find("pose.orientation_quat: not a unit quaternion"),
            std::string::npos);
  p.orientation_quat = {1.0, 0.0, 0.0, 0.0};
  p.velocity_covariance = std::array<double, 6>{};
  (*p.velocity_covariance)[4] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(decode_error(*encode(p)), "pose.velocity_covariance[4]: not finite");
}

TEST(Ipc, RejectsGarbageNonMapTrailingBytesAndOversize) {
  std::vector<uint8_t> garbage{0xc1, 0x00, 0x01};  // 0xc1 is never valid msgpack
  EXPECT_NE(decode_error(garbage).find("malformed msgpack"), std::string::npos);
  msgpack::sbuffer buf;
  msgpack::packer<msgpack::sbuffer> pk(&buf);
  pk.pack(std::vector<int>{1, 2});
  const auto* d = reinterpret_cast<const uint8_t*>(buf.data());
  EXPECT_EQ(decode_error({d, d + buf.size()}), "message: expected a map, got array");
  auto body = *encode(Shutdown{});
  body.push_back(0x00);
  EXPECT_EQ(decode_error(body), "message: 1 trailing bytes after the map");
  std::vector<uint8_t> huge(kMaxMessageBytes + 1, 0);
  EXPECT_NE(decode_error(huge).find("exceeds"), std::string::npos);
  // A 5-byte header claiming 2^32-1 array elements must fail cleanly, not allocate.
  std::vector<uint8_t> bomb{0x81, 0xa4, 't', 'y', 'p', 'e', 0xdd, 0xff, 0xff, 0xff, 0xff};
  EXPECT_NE(decode_error(bomb).find("malformed msgpack"), std::string::npos);
  Log big{"info", std::string(kMaxMessageBytes, 'x')};
  auto enc = encode(big);
  ASSERT_FALSE(enc);
  EXPECT_NE(enc.error().message.find("log: message of"), std::string::npos);
}

TEST(Ipc, IntegersAcceptedWhereFloatsExpected) {
  auto imu = pack_map(
      [](auto& pk) {
        pk.pack("type");
        pk.pack("imu");
        pk.pack("ts_us");
        pk.pack(10);
        pk.pack("gyro");
        pk.pack(std::vector<int>{1, 0, -1});
        pk.pack("accel");
        pk.pack(std::vector<double>{0, 0, 9.8});
        pk.pack("future_field");
        pk.pack("ignored");
      },
      5);
  auto r = decode(imu);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_DOUBLE_EQ(std::get<Imu>(*r).gyro[2], -1.0);
}

}  // namespace
}  // namespace vn::shim
