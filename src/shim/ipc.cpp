#include "shim/ipc.hpp"

#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <msgpack.hpp>
#include <type_traits>

namespace vn::shim {
namespace {

// msgpack-c's pack_double writes an integral double as an integer, after checking
// d <= double(UINT64_MAX) — which rounds to 2^64, so exactly 2^64 passes and its conversion to
// uint64 is undefined (UBSan, found by fuzz_ipc_decode). The packer here writes that one value as
// a float64 itself and leaves every other double to msgpack.
class Packer : public msgpack::packer<msgpack::sbuffer> {
 public:
  explicit Packer(msgpack::sbuffer* buf) : msgpack::packer<msgpack::sbuffer>(buf), buf_(buf) {}
  void pack_real(double d) {
    if (d != 0x1p64) {
      pack_double(d);
      return;
    }
    uint64_t bits = 0;
    std::memcpy(&bits, &d, sizeof bits);
    std::array<char, 9> raw{};
    raw[0] = static_cast<char>(0xcbu);  // float 64, big-endian
    for (size_t i = 0; i < 8; ++i) {
      raw[1 + i] = static_cast<char>((bits >> (56 - 8 * i)) & 0xffu);
    }
    buf_->write(raw.data(), raw.size());
  }

 private:
  msgpack::sbuffer* buf_;
};

void pack_str(Packer& pk, std::string_view s) {
  pk.pack_str(static_cast<uint32_t>(s.size()));
  pk.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

template <std::size_t N>
void pack_doubles(Packer& pk, std::string_view key, const std::array<double, N>& values) {
  pack_str(pk, key);
  pk.pack_array(static_cast<uint32_t>(N));
  for (double v : values) pk.pack_real(v);
}

void pack_kv(Packer& pk, std::string_view key, double v) {
  pack_str(pk, key);
  pk.pack_real(v);
}
void pack_kv_i(Packer& pk, std::string_view key, int64_t v) {
  pack_str(pk, key);
  pk.pack_int64(v);
}
void pack_kv_u(Packer& pk, std::string_view key, uint64_t v) {
  pack_str(pk, key);
  pk.pack_uint64(v);
}
void pack_kv_s(Packer& pk, std::string_view key, std::string_view v) {
  pack_str(pk, key);
  pack_str(pk, v);
}

void pack_body(Packer& pk, const Hello& m) {
  pk.pack_map(3);
  pack_kv_s(pk, "type", "hello");
  pack_kv_i(pk, "protocol_version", m.protocol_version);
  pack_kv_s(pk, "engine", m.engine);
}
void pack_body(Packer& pk, const HelloAck& m) {
  pk.pack_map(2);
  pack_kv_s(pk, "type", "hello_ack");
  pack_kv_i(pk, "protocol_version", m.protocol_version);
}
void pack_body(Packer& pk, const Config& m) {
  pk.pack_map(6);
  pack_kv_s(pk, "type", "config");
  pack_str(pk, "intrinsics");
  pk.pack_map(8);
  pack_kv_s(pk, "model", m.intrinsics.model);
  pack_kv(pk, "fx", m.intrinsics.fx);
  pack_kv(pk, "fy", m.intrinsics.fy);
  pack_kv(pk, "cx", m.intrinsics.cx);
  pack_kv(pk, "cy", m.intrinsics.cy);
  pack_kv_u(pk, "width", m.intrinsics.width);
  pack_kv_u(pk, "height", m.intrinsics.height);
  pack_str(pk, "distortion_coeffs");
  pk.pack_array(static_cast<uint32_t>(m.intrinsics.distortion_coeffs.size()));
  for (double v : m.intrinsics.distortion_coeffs) pk.pack_real(v);
  pack_str(pk, "extrinsics");
  pk.pack_map(1);
  pack_doubles(pk, "T_cam_imu", m.T_cam_imu);
  pack_kv(pk, "timeshift_cam_imu_s", m.timeshift_cam_imu_s);
  pack_kv(pk, "imu_rate_hz", m.imu_rate_hz);
  pack_kv(pk, "camera_rate_hz", m.camera_rate_hz);
}
void pack_body(Packer& pk, const Imu& m) {
  pk.pack_map(4);
  pack_kv_s(pk, "type", "imu");
  pack_kv_i(pk, "ts_us", m.ts_us);
  pack_doubles(pk, "gyro", m.gyro);
  pack_doubles(pk, "accel", m.accel);
}
void pack_body(Packer& pk, const FrameReady& m) {
  pk.pack_map(8);
  pack_kv_s(pk, "type", "frame_ready");
  pack_kv_i(pk, "ts_us", m.ts_us);
  pack_kv_u(pk, "seq", m.seq);
  pack_kv_u(pk, "slot", m.slot);
  pack_kv_u(pk, "width", m.width);
  pack_kv_u(pk, "height", m.height);
  pack_kv_u(pk, "stride", m.stride);
  pack_kv_u(pk, "format", static_cast<uint32_t>(m.format));
}
void pack_body(Packer& pk, const Pose& m) {
  pk.pack_map(m.velocity_covariance ? 10 : 9);
  pack_kv_s(pk, "type", "pose");
  pack_kv_i(pk, "ts_us", m.ts_us);
  pack_doubles(pk, "position", m.position);
  pack_doubles(pk, "orientation_quat", m.orientation_quat);
  pack_doubles(pk, "velocity", m.velocity);
  pack_doubles(pk, "covariance", m.covariance);
  if (m.velocity_covariance) pack_doubles(pk, "velocity_covariance", *m.velocity_covariance);
  pack_kv_u(pk, "feature_count", m.feature_count);
  pack_kv_u(pk, "reset_counter", m.reset_counter);
  pack_kv_s(pk, "state", m.state);
}
void pack_body(Packer& pk, const Alive& m) {
  pk.pack_map(3);
  pack_kv_s(pk, "type", "alive");
  pack_kv_i(pk, "ts_us", m.ts_us);
  pack_kv_u(pk, "rss_kb", m.rss_kb);
}
void pack_body(Packer& pk, const Log& m) {
  pk.pack_map(3);
  pack_kv_s(pk, "type", "log");
  pack_kv_s(pk, "level", m.level);
  pack_kv_s(pk, "msg", m.msg);
}
void pack_body(Packer& pk, const Shutdown& /*m*/) {
  pk.pack_map(1);
  pack_kv_s(pk, "type", "shutdown");
}

std::string_view kind(const msgpack::object& o) {
  switch (o.type) {
    case msgpack::type::NIL:
      return "nil";
    case msgpack::type::BOOLEAN:
      return "bool";
    case msgpack::type::POSITIVE_INTEGER:
    case msgpack::type::NEGATIVE_INTEGER:
      return "integer";
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      return "float";
    case msgpack::type::STR:
      return "string";
    case msgpack::type::BIN:
      return "binary";
    case msgpack::type::ARRAY:
      return "array";
    case msgpack::type::MAP:
      return "map";
    case msgpack::type::EXT:
      return "ext";
  }
  return "unknown";
}

// Typed access to one msgpack map; `ctx` prefixes every error ("config.intrinsics").
class MapView {
 public:
  MapView(const msgpack::object_map& map, std::string ctx) : map_(map), ctx_(std::move(ctx)) {}

  [[nodiscard]] const msgpack::object* find(std::string_view key) const {
    for (uint32_t i = 0; i < map_.size; ++i) {
      const auto& kv = map_.ptr[i];
      if (kv.key.type == msgpack::type::STR &&
          std::string_view(kv.key.via.str.ptr, kv.key.via.str.size) == key) {
        return &kv.val;
      }
    }
    return nullptr;
  }

  [[nodiscard]] Result<const msgpack::object*> require(std::string_view key) const {
    const msgpack::object* o = find(key);
    if (o == nullptr) return fail(ErrorCode::kParse, "{}.{}: missing field", ctx_, key);
    return o;
  }

  template <class Int>
  Status get_int(std::string_view key, Int& out) const {
    auto o = require(key);
    if (!o) return tl::unexpected(o.error());
    const msgpack::object& v = **o;
    if (v.type == msgpack::type::POSITIVE_INTEGER) {
      if (v.via.u64 > static_cast<uint64_t>(std::numeric_limits<Int>::max())) {
        return fail(ErrorCode::kParse, "{}.{}: {} out of range", ctx_, key, v.via.u64);
      }
      out = static_cast<Int>(v.via.u64);
      return ok();
    }
    if (v.type == msgpack::type::NEGATIVE_INTEGER) {
      if constexpr (std::is_signed_v<Int>) {
        if (v.via.i64 < static_cast<int64_t>(std::numeric_limits<Int>::min())) {
          return fail(ErrorCode::kParse, "{}.{}: {} out of range", ctx_, key, v.via.i64);
        }
        out = static_cast<Int>(v.via.i64);
        return ok();
      } else {
        return fail(ErrorCode::kParse, "{}.{}: must be non-negative, got {}", ctx_, key, v.via.i64);
      }
    }
    return fail(ErrorCode::kParse, "{}.{}: expected integer, got {}", ctx_, key, kind(v));
  }

  Status number(const msgpack::object& v, std::string_view what, double& out) const {
    switch (v.type) {
      case msgpack::type::FLOAT32:
      case msgpack::type::FLOAT64:
        out = v.via.f64;
        break;
      case msgpack::type::POSITIVE_INTEGER:
        out = static_cast<double>(v.via.u64);
        break;
      case msgpack::type::NEGATIVE_INTEGER:
        out = static_cast<double>(v.via.i64);
        break;
      default:
        return fail(ErrorCode::kParse, "{}.{}: expected number, got {}", ctx_, what, kind(v));
    }
    if (!std::isfinite(out)) return fail(ErrorCode::kParse, "{}.{}: not finite", ctx_, what);
    return ok();
  }

  Status get_double(std::string_view key, double& out) const {
    auto o = require(key);
    if (!o) return tl::unexpected(o.error());
    return number(**o, key, out);
  }

  Status get_string(std::string_view key, std::string& out) const {
    auto o = require(key);
    if (!o) return tl::unexpected(o.error());
    if ((*o)->type != msgpack::type::STR) {
      return fail(ErrorCode::kParse, "{}.{}: expected string, got {}", ctx_, key, kind(**o));
    }
    out.assign((*o)->via.str.ptr, (*o)->via.str.size);
    return ok();
  }

  Status get_doubles(std::string_view key, std::vector<double>& out, std::size_t min_n,
                     std::size_t max_n) const {
    auto o = require(key);
    if (!o) return tl::unexpected(o.error());
    const msgpack::object& v = **o;
    if (v.type != msgpack::type::ARRAY) {
      return fail(ErrorCode::kParse, "{}.{}: expected array, got {}", ctx_, key, kind(v));
    }
    if (v.via.array.size < min_n || v.via.array.size > max_n) {
      if (min_n == max_n) {
        return fail(ErrorCode::kParse, "{}.{}: expected {} numbers, got {}", ctx_, key, min_n,
                    v.via.array.size);
      }
      return fail(ErrorCode::kParse, "{}.{}: expected {}..{} numbers, got {}", ctx_, key, min_n,
                  max_n, v.via.array.size);
    }
    out.resize(v.via.array.size);
    for (uint32_t i = 0; i < v.via.array.size; ++i) {
      auto s = number(v.via.array.ptr[i], fmt::format("{}[{}]", key, i), out[i]);
      if (!s) return s;
    }
    return ok();
  }

  template <std::size_t N>
  Status get_array(std::string_view key, std::array<double, N>& out) const {
    std::vector<double> tmp;
    auto s = get_doubles(key, tmp, N, N);
    if (!s) return s;
    std::copy(tmp.begin(), tmp.end(), out.begin());
    return ok();
  }

  [[nodiscard]] Result<MapView> get_map(std::string_view key) const {
    auto o = require(key);
    if (!o) return tl::unexpected(o.error());
    if ((*o)->type != msgpack::type::MAP) {
      return fail(ErrorCode::kParse, "{}.{}: expected map, got {}", ctx_, key, kind(**o));
    }
    return MapView((*o)->via.map, fmt::format("{}.{}", ctx_, key));
  }

  [[nodiscard]] const std::string& ctx() const { return ctx_; }

 private:
  const msgpack::object_map& map_;
  std::string ctx_;
};

#define VN_TRY(expr)                                 \
  do {                                               \
    auto vn_try_status_ = (expr);                    \
    if (!vn_try_status_) {                           \
      return tl::unexpected(vn_try_status_.error()); \
    }                                                \
  } while (false)

Status check_version(const MapView& m, int64_t& version) {
  VN_TRY(m.get_int("protocol_version", version));
  if (version != kProtocolVersion) {
    return fail(ErrorCode::kParse,
                "{}.protocol_version: unsupported version {} (this side speaks {})", m.ctx(),
                version, kProtocolVersion);
  }
  return ok();
}

Result<Message> decode_map(const MapView& m, std::string_view type) {
  if (type == "hello") {
    Hello h;
    VN_TRY(check_version(m, h.protocol_version));
    VN_TRY(m.get_string("engine", h.engine));
    return h;
  }
  if (type == "hello_ack") {
    HelloAck h;
    VN_TRY(check_version(m, h.protocol_version));
    return h;
  }
  if (type == "config") {
    Config c;
    auto in = m.get_map("intrinsics");
    if (!in) return tl::unexpected(in.error());
    VN_TRY(in->get_string("model", c.intrinsics.model));
    VN_TRY(in->get_double("fx", c.intrinsics.fx));
    VN_TRY(in->get_double("fy", c.intrinsics.fy));
    VN_TRY(in->get_double("cx", c.intrinsics.cx));
    VN_TRY(in->get_double("cy", c.intrinsics.cy));
    VN_TRY(in->get_int("width", c.intrinsics.width));
    VN_TRY(in->get_int("height", c.intrinsics.height));
    VN_TRY(in->get_doubles("distortion_coeffs", c.intrinsics.distortion_coeffs, 0, 16));
    auto ex = m.get_map("extrinsics");
    if (!ex) return tl::unexpected(ex.error());
    VN_TRY(ex->get_array("T_cam_imu", c.T_cam_imu));
    VN_TRY(m.get_double("timeshift_cam_imu_s", c.timeshift_cam_imu_s));
    VN_TRY(m.get_double("imu_rate_hz", c.imu_rate_hz));
    VN_TRY(m.get_double("camera_rate_hz", c.camera_rate_hz));
    return c;
  }
  if (type == "imu") {
    Imu i;
    VN_TRY(m.get_int("ts_us", i.ts_us));
    VN_TRY(m.get_array("gyro", i.gyro));
    VN_TRY(m.get_array("accel", i.accel));
    return i;
  }
  if (type == "frame_ready") {
    FrameReady f;
    uint32_t format = 0;
    VN_TRY(m.get_int("ts_us", f.ts_us));
    VN_TRY(m.get_int("seq", f.seq));
    VN_TRY(m.get_int("slot", f.slot));
    VN_TRY(m.get_int("width", f.width));
    VN_TRY(m.get_int("height", f.height));
    VN_TRY(m.get_int("stride", f.stride));
    VN_TRY(m.get_int("format", format));
    if (format > 2) return fail(ErrorCode::kParse, "frame_ready.format: unknown format {}", format);
    f.format = static_cast<PixelFormat>(format);
    return f;
  }
  if (type == "pose") {
    Pose p;
    VN_TRY(m.get_int("ts_us", p.ts_us));
    VN_TRY(m.get_array("position", p.position));
    VN_TRY(m.get_array("orientation_quat", p.orientation_quat));
    VN_TRY(m.get_array("velocity", p.velocity));
    VN_TRY(m.get_array("covariance", p.covariance));
    if (m.find("velocity_covariance") != nullptr) {
      VN_TRY(m.get_array("velocity_covariance", p.velocity_covariance.emplace()));
    }
    VN_TRY(m.get_int("feature_count", p.feature_count));
    VN_TRY(m.get_int("reset_counter", p.reset_counter));
    VN_TRY(m.get_string("state", p.state));
    if (!is_valid_pose_state(p.state)) {
      return fail(ErrorCode::kParse, "pose.state: unknown state '{}'", p.state);
    }
    const auto& q = p.orientation_quat;
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (std::abs(norm - 1.0) > 1e-3) {
      return fail(ErrorCode::kParse, "pose.orientation_quat: not a unit quaternion (norm {})",
                  norm);
    }
    return p;
  }
  if (type == "alive") {
    Alive a;
    VN_TRY(m.get_int("ts_us", a.ts_us));
    VN_TRY(m.get_int("rss_kb", a.rss_kb));
    return a;
  }
  if (type == "log") {
    Log l;
    VN_TRY(m.get_string("level", l.level));
    VN_TRY(m.get_string("msg", l.msg));
    return l;
  }
  if (type == "shutdown") return Shutdown{};
  return fail(ErrorCode::kParse, "message.type: unknown type '{}'", type);
}

#undef VN_TRY

}  // namespace

bool is_valid_pose_state(std::string_view state) {
  return state == "off" || state == "init" || state == "converging" || state == "converged" ||
         state == "degraded" || state == "failed";
}

std::string_view type_name(const Message& message) {
  static constexpr std::array<std::string_view, 9> kNames{
      "hello", "hello_ack", "config", "imu", "frame_ready", "pose", "alive", "log", "shutdown"};
  return kNames[message.index()];
}

Result<std::vector<uint8_t>> encode(const Message& message) {
  msgpack::sbuffer buf;
  Packer pk(&buf);
  std::visit([&pk](const auto& m) { pack_body(pk, m); }, message);
  if (buf.size() > kMaxMessageBytes) {
    return fail(ErrorCode::kOutOfRange, "{}: message of {} bytes exceeds the {} byte cap",
                type_name(message), buf.size(), kMaxMessageBytes);
  }
  const auto* p = reinterpret_cast<const uint8_t*>(buf.data());
  return std::vector<uint8_t>(p, p + buf.size());
}

Result<Message> decode(std::span<const uint8_t> body) {
  if (body.size() > kMaxMessageBytes) {
    return fail(ErrorCode::kOutOfRange, "message: {} bytes exceeds the {} byte cap", body.size(),
                kMaxMessageBytes);
  }
  if (body.empty()) return fail(ErrorCode::kParse, "message: empty body");
  // Limits stop a tiny header that claims a huge array from allocating before it is checked.
  const msgpack::unpack_limit limit(/*array=*/4096, /*map=*/64, /*str=*/kMaxMessageBytes,
                                    /*bin=*/kMaxMessageBytes, /*ext=*/kMaxMessageBytes,
                                    /*depth=*/8);
  msgpack::object_handle handle;
  std::size_t offset = 0;
  try {
    handle = msgpack::unpack(reinterpret_cast<const char*>(body.data()), body.size(), offset,
                             nullptr, nullptr, limit);
  } catch (const std::exception& e) {
    return fail(ErrorCode::kParse, "message: malformed msgpack ({})", e.what());
  }
  if (offset != body.size()) {
    return fail(ErrorCode::kParse, "message: {} trailing bytes after the map",
                body.size() - offset);
  }
  const msgpack::object& root = handle.get();
  if (root.type != msgpack::type::MAP) {
    return fail(ErrorCode::kParse, "message: expected a map, got {}", kind(root));
  }
  MapView top(root.via.map, "message");
  std::string type;
  auto s = top.get_string("type", type);
  if (!s) return tl::unexpected(s.error());
  MapView typed(root.via.map, type);
  return decode_map(typed, type);
}

}  // namespace vn::shim
