#pragma once
// The IPC v1 control channel: a Unix socket (SOCK_SEQPACKET, SOCK_STREAM fallback) carrying
// 4-byte big-endian length + msgpack body messages. Sockets are non-blocking; waits are bounded
// by the caller's timeout so no call stalls a service thread.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/result.hpp"
#include "shim/ipc.hpp"

namespace vn::shim {

/// Socket type actually in use.
enum class SocketKind { kSeqPacket, kStream };

/// One connected end of the control channel; move-only, closes on destruction.
class Channel {
 public:
  Channel() = default;
  /// Adopts a connected socket fd.
  Channel(int fd, SocketKind kind);
  Channel(Channel&& other) noexcept;
  Channel& operator=(Channel&& other) noexcept;
  Channel(const Channel&) = delete;
  Channel& operator=(const Channel&) = delete;
  ~Channel();

  /// A connected pair (socketpair), for tests and in-process use.
  static Result<std::pair<Channel, Channel>> make_pair(SocketKind kind);
  /// Connects to a listening path: SOCK_SEQPACKET first, SOCK_STREAM if the server is a stream
  /// socket or the kernel lacks SEQPACKET.
  static Result<Channel> connect(const std::string& path);

  /// Sends one message. kUnavailable when the peer is not reading (socket buffer full) — the
  /// message is dropped, never queued without bound; kIo when the peer is gone.
  Status send(const Message& message);
  /// Sends an already-encoded body (for tests that need malformed bodies).
  Status send_raw(const std::vector<uint8_t>& body);
  /// Receives one message, waiting at most timeout_ms (0 = poll). nullopt on timeout. A decode
  /// error is returned as an error but the channel stays usable; kIo means the peer closed.
  Result<std::optional<Message>> receive(int timeout_ms);

  [[nodiscard]] bool is_open() const { return fd_ >= 0; }
  [[nodiscard]] SocketKind kind() const { return kind_; }
  [[nodiscard]] int fd() const { return fd_; }
  /// Closes the socket.
  void close();

 private:
  Result<std::optional<std::vector<uint8_t>>> receive_body(int timeout_ms);
  Status flush_tx();

  int fd_{-1};
  SocketKind kind_{SocketKind::kSeqPacket};
  std::vector<uint8_t> rx_;  // stream: bytes received but not yet framed
  std::vector<uint8_t> tx_;  // stream: bytes of a partially written message
};

/// A listening Unix socket at a filesystem path (removed on destruction).
class Listener {
 public:
  Listener() = default;
  Listener(Listener&& other) noexcept;
  Listener& operator=(Listener&& other) noexcept;
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;
  ~Listener();

  /// Binds and listens at `path` (an existing socket file there is replaced). `force_stream`
  /// skips SOCK_SEQPACKET, to exercise the fallback.
  static Result<Listener> bind(const std::string& path, bool force_stream = false);
  /// Accepts one connection, waiting at most timeout_ms; nullopt on timeout.
  Result<std::optional<Channel>> accept(int timeout_ms);

  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] SocketKind kind() const { return kind_; }

 private:
  int fd_{-1};
  SocketKind kind_{SocketKind::kSeqPacket};
  std::string path_;
};

}  // namespace vn::shim
