#include "shim/channel.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <utility>

namespace vn::shim {
namespace {

// Bodies never exceed kMaxMessageBytes, so a SEQPACKET datagram is at most this long.
constexpr std::size_t kMaxFrameBytes = kMaxMessageBytes + 4;
// A stream peer that stops reading may leave at most this much of our data pending.
constexpr std::size_t kMaxTxBacklog = kMaxFrameBytes;

std::string errno_text(int err) {
  char buf[128];
  const char* s = strerror_r(err, buf, sizeof buf);  // GNU variant returns the string
  return s;
}

Status set_nonblocking(int fd) {
  const int flags = fcntl(fd, F_GETFL, 0);
  if (flags < 0 || fcntl(fd, F_SETFL, flags | O_NONBLOCK) < 0) {
    return fail(ErrorCode::kIo, "fcntl(O_NONBLOCK): {}", errno_text(errno));
  }
  return ok();
}

int type_of(SocketKind kind) {
  return kind == SocketKind::kSeqPacket ? SOCK_SEQPACKET : SOCK_STREAM;
}

Result<sockaddr_un> make_addr(const std::string& path) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof(addr.sun_path)) {
    return fail(ErrorCode::kInvalidArgument, "socket path '{}': empty or longer than {} bytes",
                path, sizeof(addr.sun_path) - 1);
  }
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  return addr;
}

std::array<uint8_t, 4> be32(std::size_t n) {
  return {static_cast<uint8_t>(n >> 24), static_cast<uint8_t>(n >> 16),
          static_cast<uint8_t>(n >> 8), static_cast<uint8_t>(n)};
}

uint32_t read_be32(const uint8_t* p) {
  return (static_cast<uint32_t>(p[0]) << 24) | (static_cast<uint32_t>(p[1]) << 16) |
         (static_cast<uint32_t>(p[2]) << 8) | static_cast<uint32_t>(p[3]);
}

// Waits until fd is readable; false on timeout.
Result<bool> wait_readable(int fd, int timeout_ms) {
  pollfd p{fd, POLLIN, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) return fail(ErrorCode::kIo, "poll: {}", errno_text(errno));
    return r > 0;
  }
}

}  // namespace

Channel::Channel(int fd, SocketKind kind) : fd_(fd), kind_(kind) {}
Channel::Channel(Channel&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)),
      kind_(other.kind_),
      rx_(std::move(other.rx_)),
      tx_(std::move(other.tx_)) {}
Channel& Channel::operator=(Channel&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = std::exchange(other.fd_, -1);
    kind_ = other.kind_;
    rx_ = std::move(other.rx_);
    tx_ = std::move(other.tx_);
  }
  return *this;
}
Channel::~Channel() {
  close();
}

void Channel::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  rx_.clear();
  tx_.clear();
}

Result<std::pair<Channel, Channel>> Channel::make_pair(SocketKind kind) {
  int fds[2];
  if (::socketpair(AF_UNIX, type_of(kind) | SOCK_CLOEXEC, 0, fds) != 0) {
    return fail(ErrorCode::kIo, "socketpair: {}", errno_text(errno));
  }
  Channel a(fds[0], kind);
  Channel b(fds[1], kind);
  auto s = set_nonblocking(fds[0]);
  if (s) s = set_nonblocking(fds[1]);
  if (!s) return tl::unexpected(s.error());
  return std::make_pair(std::move(a), std::move(b));
}

Result<Channel> Channel::connect(const std::string& path) {
  auto addr = make_addr(path);
  if (!addr) return tl::unexpected(addr.error());
  int last_errno = 0;
  for (SocketKind kind : {SocketKind::kSeqPacket, SocketKind::kStream}) {
    const int fd = ::socket(AF_UNIX, type_of(kind) | SOCK_CLOEXEC, 0);
    if (fd < 0) {
      last_errno = errno;
      continue;  // this kernel lacks the type: try the next
    }
    if (::connect(fd, reinterpret_cast<const sockaddr*>(&*addr), sizeof(*addr)) == 0) {
      Channel ch(fd, kind);
      auto s = set_nonblocking(fd);
      if (!s) return tl::unexpected(s.error());
      return ch;
    }
    last_errno = errno;
    ::close(fd);
    if (last_errno != EPROTOTYPE) break;  // wrong type is the only reason to try stream
  }
  return fail(ErrorCode::kIo, "connect {}: {}", path, errno_text(last_errno));
}

Status Channel::flush_tx() {
  while (!tx_.empty()) {
    const ssize_t n = ::send(fd_, tx_.data(), tx_.size(), MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return ok();
    if (n < 0) return fail(ErrorCode::kIo, "send: {}", errno_text(errno));
    tx_.erase(tx_.begin(), tx_.begin() + n);
  }
  return ok();
}

Status Channel::send_raw(const std::vector<uint8_t>& body) {
  if (fd_ < 0) return fail(ErrorCode::kIo, "send: channel closed");
  if (body.size() > kMaxMessageBytes) {
    return fail(ErrorCode::kOutOfRange, "send: {} byte message exceeds the {} byte cap",
                body.size(), kMaxMessageBytes);
  }
  const auto len = be32(body.size());
  if (kind_ == SocketKind::kSeqPacket) {
    std::vector<uint8_t> frame;
    frame.reserve(body.size() + 4);
    frame.insert(frame.end(), len.begin(), len.end());
    frame.insert(frame.end(), body.begin(), body.end());
    for (;;) {
      const ssize_t n = ::send(fd_, frame.data(), frame.size(), MSG_NOSIGNAL);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        return fail(ErrorCode::kUnavailable, "send: peer is not reading (socket buffer full)");
      }
      if (n < 0) return fail(ErrorCode::kIo, "send: {}", errno_text(errno));
      return ok();
    }
  }
  auto s = flush_tx();
  if (!s) return s;
  if (!tx_.empty()) {
    // A partial message is pending; appending is fine while the backlog stays bounded.
    if (tx_.size() + body.size() + 4 > kMaxTxBacklog) {
      return fail(ErrorCode::kUnavailable, "send: peer is not reading ({} bytes pending)",
                  tx_.size());
    }
  }
  tx_.insert(tx_.end(), len.begin(), len.end());
  tx_.insert(tx_.end(), body.begin(), body.end());
  return flush_tx();
}

Status Channel::send(const Message& message) {
  auto body = encode(message);
  if (!body) return tl::unexpected(body.error());
  return send_raw(*body);
}

Result<std::optional<std::vector<uint8_t>>> Channel::receive_body(int timeout_ms) {
  if (fd_ < 0) return fail(ErrorCode::kIo, "receive: channel closed");
  if (kind_ == SocketKind::kStream && !tx_.empty()) {
    auto s = flush_tx();
    if (!s) return tl::unexpected(s.error());
  }
  if (kind_ == SocketKind::kSeqPacket) {
    auto ready = wait_readable(fd_, timeout_ms);
    if (!ready) return tl::unexpected(ready.error());
    if (!*ready) return std::optional<std::vector<uint8_t>>{};
    rx_.resize(kMaxFrameBytes + 1);  // one spare byte detects an oversize datagram
    ssize_t n = 0;
    do {
      n = ::recv(fd_, rx_.data(), rx_.size(), MSG_TRUNC);
    } while (n < 0 && errno == EINTR);
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
      return std::optional<std::vector<uint8_t>>{};
    if (n < 0) return fail(ErrorCode::kIo, "recv: {}", errno_text(errno));
    if (n == 0) return fail(ErrorCode::kIo, "recv: peer closed the channel");
    const auto size = static_cast<std::size_t>(n);
    if (size > kMaxFrameBytes) {
      return fail(ErrorCode::kOutOfRange, "recv: {} byte datagram exceeds the {} byte cap", size,
                  kMaxFrameBytes);
    }
    if (size < 4)
      return fail(ErrorCode::kParse, "recv: {} byte datagram has no length prefix", size);
    const uint32_t len = read_be32(rx_.data());
    if (len != size - 4) {
      return fail(ErrorCode::kParse, "recv: length prefix {} disagrees with datagram body {}", len,
                  size - 4);
    }
    return std::optional<std::vector<uint8_t>>(
        std::vector<uint8_t>(rx_.begin() + 4, rx_.begin() + n));
  }
  // Stream: accumulate until a whole frame is buffered.
  bool waited = false;
  for (;;) {
    if (rx_.size() >= 4) {
      const uint32_t len = read_be32(rx_.data());
      if (len > kMaxMessageBytes) {
        close();  // the stream cannot be resynchronised after a bad length
        return fail(ErrorCode::kOutOfRange, "recv: {} byte message exceeds the {} byte cap", len,
                    kMaxMessageBytes);
      }
      if (rx_.size() >= 4 + static_cast<std::size_t>(len)) {
        std::vector<uint8_t> body(rx_.begin() + 4, rx_.begin() + 4 + len);
        rx_.erase(rx_.begin(), rx_.begin() + 4 + len);
        return std::optional<std::vector<uint8_t>>(std::move(body));
      }
    }
    // Wait once per call; the rest of a frame already in flight is read without blocking.
    auto ready = wait_readable(fd_, waited ? 0 : timeout_ms);
    if (!ready) return tl::unexpected(ready.error());
    if (!*ready) return std::optional<std::vector<uint8_t>>{};
    waited = true;
    uint8_t buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n < 0 && (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)) continue;
    if (n < 0) return fail(ErrorCode::kIo, "recv: {}", errno_text(errno));
    if (n == 0) return fail(ErrorCode::kIo, "recv: peer closed the channel");
    rx_.insert(rx_.end(), buf, buf + n);
  }
}

Result<std::optional<Message>> Channel::receive(int timeout_ms) {
  auto body = receive_body(timeout_ms);
  if (!body) return tl::unexpected(body.error());
  if (!*body) return std::optional<Message>{};
  auto msg = decode(**body);
  if (!msg) return tl::unexpected(msg.error());
  return std::optional<Message>(std::move(*msg));
}

Listener::Listener(Listener&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)), kind_(other.kind_), path_(std::move(other.path_)) {
  other.path_.clear();
}
Listener& Listener::operator=(Listener&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) {
      ::close(fd_);
      ::unlink(path_.c_str());
    }
    fd_ = std::exchange(other.fd_, -1);
    kind_ = other.kind_;
    path_ = std::move(other.path_);
    other.path_.clear();
  }
  return *this;
}
Listener::~Listener() {
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(path_.c_str());
  }
}

Result<Listener> Listener::bind(const std::string& path, bool force_stream) {
  auto addr = make_addr(path);
  if (!addr) return tl::unexpected(addr.error());
  ::unlink(path.c_str());
  Listener l;
  l.path_ = path;
  for (SocketKind kind : {SocketKind::kSeqPacket, SocketKind::kStream}) {
    if (force_stream && kind == SocketKind::kSeqPacket) continue;
    const int fd = ::socket(AF_UNIX, type_of(kind) | SOCK_CLOEXEC, 0);
    if (fd < 0) continue;
    l.fd_ = fd;
    l.kind_ = kind;
    break;
  }
  if (l.fd_ < 0) return fail(ErrorCode::kIo, "socket(AF_UNIX): {}", errno_text(errno));
  if (::bind(l.fd_, reinterpret_cast<const sockaddr*>(&*addr), sizeof(*addr)) != 0 ||
      ::listen(l.fd_, 4) != 0) {
    const int err = errno;
    ::close(l.fd_);
    l.fd_ = -1;
    return fail(ErrorCode::kIo, "bind/listen {}: {}", path, errno_text(err));
  }
  auto s = set_nonblocking(l.fd_);
  if (!s) return tl::unexpected(s.error());
  return l;
}

Result<std::optional<Channel>> Listener::accept(int timeout_ms) {
  if (fd_ < 0) return fail(ErrorCode::kIo, "accept: listener closed");
  auto ready = wait_readable(fd_, timeout_ms);
  if (!ready) return tl::unexpected(ready.error());
  if (!*ready) return std::optional<Channel>{};
  const int fd = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
  if (fd < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
    return std::optional<Channel>{};
  }
  if (fd < 0) return fail(ErrorCode::kIo, "accept: {}", errno_text(errno));
  return std::optional<Channel>(Channel(fd, kind_));
}

}  // namespace vn::shim
