#pragma once
// Link URLs: serial:/dev/X:BAUD, udp://host:port, udpin://addr:port, tcp://host:port, unix:/path.
// The one parser: config validation (core) and the mavlink links both use it. Pure, no I/O.

#include <cstdint>
#include <string>
#include <string_view>

#include "core/result.hpp"

namespace vn {

/// Which transport a link URL names.
enum class LinkKind { kSerial, kUdp, kUdpIn, kTcp, kUnix };

/// Scheme name of a link kind ("serial", "udp", "udpin", "tcp", "unix").
std::string_view to_string(LinkKind kind);

/// A parsed link URL.
struct LinkUrl {
  LinkKind kind{LinkKind::kUdp};  ///< transport
  std::string host;               ///< udp/udpin/tcp: IPv4 address or host name
  uint16_t port{0};               ///< udp/udpin/tcp port
  std::string path;               ///< serial device or unix socket path
  uint32_t baud{0};               ///< serial only

  /// The URL again, canonical form.
  [[nodiscard]] std::string to_string() const;
};

/// Parses a link URL; the error names what is wrong ("serial: baud 12345 is not supported").
Result<LinkUrl> parse_link_url(std::string_view url);

/// True for the baud rates every serial path can set (hal::baud_constant's list, 9600 … 4000000).
bool is_supported_baud(uint32_t baud);

}  // namespace vn
