#include "core/link_url.hpp"

#include <array>
#include <charconv>

namespace vn {
namespace {

// Exactly the rates hal::baud_constant maps to a termios speed, so a URL that parses can be opened.
constexpr std::array<uint32_t, 15> kBauds = {9600,    19200,   38400,   57600,   115200,
                                             230400,  460800,  500000,  576000,  921600,
                                             1000000, 1500000, 2000000, 3000000, 4000000};

template <class T>
bool parse_uint(std::string_view s, T& out) {
  if (s.empty()) return false;
  const auto* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, out);
  return ec == std::errc() && p == end;
}

Result<LinkUrl> parse_host_port(LinkKind kind, std::string_view url, std::string_view rest) {
  const auto colon = rest.rfind(':');
  if (colon == std::string_view::npos) {
    return fail(ErrorCode::kInvalidArgument, "link url '{}': missing ':port' after the host", url);
  }
  LinkUrl out;
  out.kind = kind;
  out.host = std::string(rest.substr(0, colon));
  if (out.host.empty()) {
    return fail(ErrorCode::kInvalidArgument, "link url '{}': empty host", url);
  }
  if (out.host.find_first_of("/ ") != std::string::npos) {
    return fail(ErrorCode::kInvalidArgument, "link url '{}': host '{}' contains '/' or a space",
                url, out.host);
  }
  const auto port_text = rest.substr(colon + 1);
  uint32_t port = 0;
  if (!parse_uint(port_text, port) || port == 0 || port > 65535) {
    return fail(ErrorCode::kInvalidArgument, "link url '{}': port '{}' is not in [1, 65535]", url,
                port_text);
  }
  out.port = static_cast<uint16_t>(port);
  return out;
}

}  // namespace

bool is_supported_baud(uint32_t baud) {
  for (uint32_t b : kBauds) {
    if (b == baud) return true;
  }
  return false;
}

std::string_view to_string(LinkKind kind) {
  switch (kind) {
    case LinkKind::kSerial:
      return "serial";
    case LinkKind::kUdp:
      return "udp";
    case LinkKind::kUdpIn:
      return "udpin";
    case LinkKind::kTcp:
      return "tcp";
    case LinkKind::kUnix:
      return "unix";
  }
  return "?";
}

std::string LinkUrl::to_string() const {
  switch (kind) {
    case LinkKind::kSerial:
      return fmt::format("serial:{}:{}", path, baud);
    case LinkKind::kUnix:
      return fmt::format("unix:{}", path);
    default:
      return fmt::format("{}://{}:{}", vn::to_string(kind), host, port);
  }
}

Result<LinkUrl> parse_link_url(std::string_view url) {
  auto starts = [&](std::string_view p) { return url.substr(0, p.size()) == p; };
  if (starts("udpin://")) return parse_host_port(LinkKind::kUdpIn, url, url.substr(8));
  if (starts("udp://")) return parse_host_port(LinkKind::kUdp, url, url.substr(6));
  if (starts("tcp://")) return parse_host_port(LinkKind::kTcp, url, url.substr(6));
  if (starts("unix:")) {
    LinkUrl out;
    out.kind = LinkKind::kUnix;
    out.path = std::string(url.substr(5));
    if (out.path.empty() || out.path[0] != '/') {
      return fail(ErrorCode::kInvalidArgument, "link url '{}': unix socket path must be absolute",
                  url);
    }
    if (out.path.size() >= 108) {  // sizeof(sockaddr_un::sun_path)
      return fail(ErrorCode::kInvalidArgument, "link url '{}': unix socket path longer than 107",
                  url);
    }
    return out;
  }
  if (starts("serial:")) {
    const auto rest = url.substr(7);
    const auto colon = rest.rfind(':');
    if (colon == std::string_view::npos) {
      return fail(ErrorCode::kInvalidArgument,
                  "link url '{}': serial needs ':BAUD' after the device", url);
    }
    LinkUrl out;
    out.kind = LinkKind::kSerial;
    out.path = std::string(rest.substr(0, colon));
    if (out.path.empty() || out.path[0] != '/') {
      return fail(ErrorCode::kInvalidArgument,
                  "link url '{}': serial device must be an absolute path", url);
    }
    const auto baud_text = rest.substr(colon + 1);
    if (!parse_uint(baud_text, out.baud)) {
      return fail(ErrorCode::kInvalidArgument, "link url '{}': baud '{}' is not a number", url,
                  baud_text);
    }
    if (!is_supported_baud(out.baud)) {
      return fail(ErrorCode::kInvalidArgument, "link url '{}': baud {} is not supported", url,
                  out.baud);
    }
    return out;
  }
  return fail(ErrorCode::kInvalidArgument,
              "link url '{}': unknown scheme (expected serial:, udp://, udpin://, tcp:// or unix:)",
              url);
}

}  // namespace vn
