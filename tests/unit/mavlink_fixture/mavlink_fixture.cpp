// mavlink_fixture emit            one JSON line per frame we encode: hex bytes + expected fields
// mavlink_fixture decode < hex    one JSON line per input line: the fields our parser decoded
// Field keys are the XML names so the node side can look them up in mavlink-mappings.

#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <tuple>
#include <type_traits>

#include "fill.hpp"
#include "mavlink/codec.hpp"

namespace vn::mavlink {
namespace {

using AllMessages =
    std::tuple<Heartbeat, SystemTime, ParamRequestRead, ParamValue, ParamSet, GpsRawInt, RawImu,
               Attitude, LocalPositionNed, GlobalPositionInt, SetGpsGlobalOrigin, VfrHud,
               CommandLong, CommandAck, OpticalFlow, VisionPositionEstimate, VisionSpeedEstimate,
               OpticalFlowRad, SimState, Timesync, ScaledImu2, DistanceSensor, EkfStatusReport,
               Statustext, Odometry>;

template <class T>
nlohmann::json scalar_json(T v) {
  if constexpr (std::is_floating_point_v<T>) {
    if (std::isnan(v)) return "NaN";
    if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
    return static_cast<double>(v);
  } else if constexpr (std::is_same_v<T, uint64_t> || std::is_same_v<T, int64_t>) {
    return std::to_string(v);  // exact: JSON numbers are doubles on the node side
  } else if constexpr (std::is_same_v<T, char>) {
    return std::string(1, v);
  } else {
    return static_cast<int64_t>(v);
  }
}

template <class M>
nlohmann::json fields_json(const M& m) {
  nlohmann::json j = nlohmann::json::object();
  for_each_field(m, [&](const FieldInfo& f, const auto& member) {
    using V = std::remove_cvref_t<decltype(member)>;
    if constexpr (requires { member.size(); }) {
      if constexpr (std::is_same_v<typename V::value_type, char>) {
        std::string s;
        for (char c : member) {
          if (c == '\0') break;
          s.push_back(c);
        }
        j[std::string(f.xml_name)] = s;
      } else {
        nlohmann::json a = nlohmann::json::array();
        for (auto e : member) a.push_back(scalar_json(e));
        j[std::string(f.xml_name)] = a;
      }
    } else {
      j[std::string(f.xml_name)] = scalar_json(member);
    }
  });
  return j;
}

std::string to_hex(const std::vector<uint8_t>& bytes) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  for (uint8_t b : bytes) {
    s.push_back(digits[b >> 4]);
    s.push_back(digits[b & 0xF]);
  }
  return s;
}

void print(const std::string& name, uint32_t id, int version, const FrameHeader& h,
           const std::vector<uint8_t>& bytes, const nlohmann::json& fields) {
  nlohmann::json line = {{"name", name},         {"id", id},         {"version", version},
                         {"seq", h.seq},         {"sysid", h.sysid}, {"compid", h.compid},
                         {"hex", to_hex(bytes)}, {"fields", fields}};
  std::cout << line.dump() << "\n";
}

template <class M>
void emit_one(uint8_t& seq) {
  const FrameHeader h{seq++, 42, 198};
  M full;
  testing::fill(full, 1000 + M::kId);
  print(std::string(M::kName), M::kId, 2, h, encode(Message{full}, h), fields_json(full));

  // Extensions (and the last base fields) zero: exercises truncation on both sides.
  M sparse;
  testing::fill(sparse, 2000 + M::kId);
  for_each_field(sparse, [&](const FieldInfo& f, auto& member) {
    if (f.extension || f.offset + 4 >= M::kMinLen)
      member = std::remove_reference_t<decltype(member)>{};
  });
  const FrameHeader h2{seq++, 42, 197};
  print(std::string(M::kName), M::kId, 2, h2, encode(Message{sparse}, h2), fields_json(sparse));

  if constexpr (M::kId <= 255) {
    // v1 carries base fields only: expected extension values are zero.
    M v1 = full;
    for_each_field(v1, [&](const FieldInfo& f, auto& member) {
      if (f.extension) member = std::remove_reference_t<decltype(member)>{};
    });
    const FrameHeader h3{seq++, 1, 1};
    auto bytes = encode_v1(Message{full}, h3);
    if (bytes) print(std::string(M::kName), M::kId, 1, h3, *bytes, fields_json(v1));
  }
}

bool from_hex(const std::string& s, std::vector<uint8_t>& out) {
  if (s.size() % 2 != 0) return false;
  out.clear();
  for (size_t i = 0; i < s.size(); i += 2) {
    auto nib = [](char c) -> int {
      if (c >= '0' && c <= '9') return c - '0';
      if (c >= 'a' && c <= 'f') return c - 'a' + 10;
      if (c >= 'A' && c <= 'F') return c - 'A' + 10;
      return -1;
    };
    const int hi = nib(s[i]), lo = nib(s[i + 1]);
    if (hi < 0 || lo < 0) return false;
    out.push_back(static_cast<uint8_t>(hi * 16 + lo));
  }
  return true;
}

int decode_lines() {
  std::string line;
  int bad = 0;
  while (std::getline(std::cin, line)) {
    if (line.empty()) continue;
    std::vector<uint8_t> bytes;
    nlohmann::json out;
    if (!from_hex(line, bytes)) {
      out = {{"error", "bad hex"}};
      ++bad;
    } else {
      Parser parser;
      int frames = 0;
      parser.feed(bytes, [&](const Frame& f) {
        ++frames;
        auto msg = decode(f);
        if (!msg) {
          out = {{"error", msg.error().describe()}};
          return;
        }
        std::visit(
            [&](const auto& m) {
              using M = std::decay_t<decltype(m)>;
              out = {{"name", std::string(M::kName)},
                     {"id", M::kId},
                     {"version", f.version},
                     {"seq", f.seq},
                     {"sysid", f.sysid},
                     {"compid", f.compid},
                     {"len", f.len},
                     {"fields", fields_json(m)}};
            },
            *msg);
      });
      if (frames != 1) {
        out = {{"error", "expected exactly one frame"},
               {"frames", frames},
               {"crc_errors", parser.stats().crc_errors},
               {"bytes_discarded", parser.stats().bytes_discarded}};
        ++bad;
      }
    }
    std::cout << out.dump() << "\n";
  }
  return bad == 0 ? 0 : 1;
}

}  // namespace
}  // namespace vn::mavlink

int main(int argc, char** argv) try {
  const std::string cmd = argc > 1 ? argv[1] : "";
  if (cmd == "emit") {
    uint8_t seq = 0;
    std::apply([&](auto... m) { (vn::mavlink::emit_one<decltype(m)>(seq), ...); },
               vn::mavlink::AllMessages{});
    return 0;
  }
  if (cmd == "decode") return vn::mavlink::decode_lines();
  std::fprintf(stderr, "usage: mavlink_fixture emit | decode < hex-lines\n");
  return 2;
} catch (const std::exception& e) {
  std::fprintf(stderr, "mavlink_fixture: %s\n", e.what());
  return 3;
}
