#include "mavlink/link.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <system_error>

#include "hal/serial_port.hpp"

namespace vn::mavlink {
namespace {

// Thread-safe (strerror is not): the I/O threads of several links format errors concurrently.
std::string errno_text(int err) {
  return std::error_code(err, std::generic_category()).message();
}

Result<sockaddr_in> resolve_ipv4(const std::string& host, uint16_t port) {
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  if (inet_pton(AF_INET, host.c_str(), &addr.sin_addr) == 1) return addr;
  addrinfo hints{};
  hints.ai_family = AF_INET;
  addrinfo* res = nullptr;
  const int rc = getaddrinfo(host.c_str(), nullptr, &hints, &res);
  if (rc != 0 || res == nullptr) {
    return fail(ErrorCode::kNotFound, "cannot resolve host '{}': {}", host, gai_strerror(rc));
  }
  std::memcpy(&addr.sin_addr, &reinterpret_cast<sockaddr_in*>(res->ai_addr)->sin_addr,
              sizeof(addr.sin_addr));
  freeaddrinfo(res);
  return addr;
}

void set_nonblocking(int fd) {
  (void)fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
}

// --- serial -------------------------------------------------------------------------------------
// The termios setup is hal::TermiosSerialPort's (raw 8N1, no flow control, non-blocking); the link
// only polls its descriptor together with the wake-up eventfd.
class SerialLink final : public Link {
 public:
  SerialLink(const LinkUrl& url, const LinkOptions& o, const Clock& c)
      : Link(url.to_string(), o, c), path_(url.path), baud_(url.baud) {}
  ~SerialLink() override { stop(); }

 protected:
  Result<int> open_transport() override {
    // Not exclusive: the link never held TIOCEXCL, and autodetect never probes the FC port.
    auto port = hal::TermiosSerialPort::open(
        path_, hal::SerialOptions{.baud = static_cast<int>(baud_), .exclusive = false});
    if (!port) return tl::unexpected(port.error());
    port_ = std::move(*port);
    return port_->native_handle();
  }
  void close_transport() override { port_.reset(); }
  Result<size_t> read_some(std::span<uint8_t> buf) override {
    // Timeout 0: the I/O thread already waited; EOF or hang-up comes back as an error.
    return port_->read(buf, 0);
  }
  Status write_frame(std::span<const uint8_t> frame) override {
    return port_->write(frame, static_cast<int>(options_.write_stall_ns / kNsPerMs));
  }

 private:
  std::string path_;
  uint32_t baud_;
  std::unique_ptr<hal::TermiosSerialPort> port_;
};

// --- UDP (send to a fixed peer) and UDP-in (listen, answer the last sender) ----------------------
class UdpLink final : public Link {
 public:
  UdpLink(const LinkUrl& url, const LinkOptions& o, const Clock& c)
      : Link(url.to_string(), o, c), url_(url) {}
  ~UdpLink() override { stop(); }

 protected:
  Result<int> open_transport() override {
    auto addr = resolve_ipv4(url_.host, url_.port);
    if (!addr) return tl::unexpected(addr.error());
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd_ < 0) return fail(ErrorCode::kIo, "{}: socket: {}", name(), errno_text(errno));
    if (url_.kind == LinkKind::kUdpIn) {
      const int one = 1;
      (void)setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
      if (::bind(fd_, reinterpret_cast<const sockaddr*>(&*addr), sizeof(*addr)) != 0) {
        const int err = errno;
        close_transport();
        return fail(ErrorCode::kIo, "{}: bind: {}", name(), errno_text(err));
      }
      have_peer_ = false;
    } else {
      peer_ = *addr;
      have_peer_ = true;
    }
    return fd_;
  }
  void close_transport() override {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  Result<size_t> read_some(std::span<uint8_t> buf) override {
    sockaddr_in from{};
    socklen_t len = sizeof(from);
    const ssize_t n =
        ::recvfrom(fd_, buf.data(), buf.size(), 0, reinterpret_cast<sockaddr*>(&from), &len);
    if (n < 0) {
      // ICMP port-unreachable from a peer not yet listening is not a dead link.
      if (errno == EAGAIN || errno == EINTR || errno == ECONNREFUSED) return size_t{0};
      return fail(ErrorCode::kIo, "{}: recv: {}", name(), errno_text(errno));
    }
    if (url_.kind == LinkKind::kUdpIn) {
      peer_ = from;
      have_peer_ = true;
    }
    return static_cast<size_t>(n);
  }
  Status write_frame(std::span<const uint8_t> frame) override {
    if (!have_peer_) {
      count_no_peer_drop();
      return ok();
    }
    const ssize_t n = ::sendto(fd_, frame.data(), frame.size(), 0,
                               reinterpret_cast<const sockaddr*>(&peer_), sizeof(peer_));
    if (n < 0 && errno != ECONNREFUSED && errno != EAGAIN && errno != ENOBUFS) {
      return fail(ErrorCode::kIo, "{}: send: {}", name(), errno_text(errno));
    }
    return ok();
  }

 private:
  LinkUrl url_;
  int fd_{-1};
  sockaddr_in peer_{};
  bool have_peer_{false};
};

// --- TCP client and unix stream socket -----------------------------------------------------------
class StreamLink final : public Link {
 public:
  StreamLink(const LinkUrl& url, const LinkOptions& o, const Clock& c)
      : Link(url.to_string(), o, c), url_(url) {}
  ~StreamLink() override { stop(); }

 protected:
  Result<int> open_transport() override {
    rx_.clear();
    if (url_.kind == LinkKind::kTcp) {
      auto addr = resolve_ipv4(url_.host, url_.port);
      if (!addr) return tl::unexpected(addr.error());
      fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
      if (fd_ < 0) return fail(ErrorCode::kIo, "{}: socket: {}", name(), errno_text(errno));
      const int one = 1;
      (void)setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      return connect_fd(reinterpret_cast<const sockaddr*>(&*addr), sizeof(*addr));
    }
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, url_.path.c_str(), sizeof(addr.sun_path) - 1);
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) return fail(ErrorCode::kIo, "{}: socket: {}", name(), errno_text(errno));
    return connect_fd(reinterpret_cast<const sockaddr*>(&addr), sizeof(addr));
  }
  void close_transport() override {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  Result<size_t> read_some(std::span<uint8_t> buf) override {
    const ssize_t n = ::recv(fd_, buf.data(), buf.size(), 0);
    if (n > 0) return static_cast<size_t>(n);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) return size_t{0};
    return fail(ErrorCode::kIo, "{}: {}", name(), n == 0 ? "peer closed" : errno_text(errno));
  }
  Status write_frame(std::span<const uint8_t> frame) override {
    if (url_.kind == LinkKind::kTcp) return write_all(fd_, frame);
    // unix: 4-byte little-endian length, then the frame.
    std::vector<uint8_t> out(4 + frame.size());
    const auto len = static_cast<uint32_t>(frame.size());
    for (int i = 0; i < 4; ++i) out[static_cast<size_t>(i)] = static_cast<uint8_t>(len >> (8 * i));
    std::copy(frame.begin(), frame.end(), out.begin() + 4);
    return write_all(fd_, out);
  }
  Status deliver(std::span<const uint8_t> bytes) override {
    if (url_.kind == LinkKind::kTcp) {
      emit(bytes);
      return ok();
    }
    rx_.insert(rx_.end(), bytes.begin(), bytes.end());
    size_t pos = 0;
    while (rx_.size() - pos >= 4) {
      const uint32_t len =
          static_cast<uint32_t>(rx_[pos]) | (static_cast<uint32_t>(rx_[pos + 1]) << 8) |
          (static_cast<uint32_t>(rx_[pos + 2]) << 16) | (static_cast<uint32_t>(rx_[pos + 3]) << 24);
      if (len > options_.unix_max_frame_bytes) {
        // Not our framing: a byte stream has no resync point, so reconnect.
        rx_.clear();
        return fail(ErrorCode::kParse, "{}: length prefix {} exceeds {} bytes", name(), len,
                    options_.unix_max_frame_bytes);
      }
      if (rx_.size() - pos - 4 < len) break;
      emit(std::span<const uint8_t>(rx_).subspan(pos + 4, len));
      pos += 4 + len;
    }
    rx_.erase(rx_.begin(), rx_.begin() + static_cast<std::ptrdiff_t>(pos));
    return ok();
  }

 private:
  Result<int> connect_fd(const sockaddr* addr, socklen_t len) {
    set_nonblocking(fd_);
    int err = 0;
    if (::connect(fd_, addr, len) != 0) {
      err = errno;
      if (err == EINPROGRESS) {
        // Bounded wait so stop() is never held up by a peer that does not answer.
        pollfd p{fd_, POLLOUT, 0};
        const int rc = ::poll(&p, 1, 1000);
        socklen_t elen = sizeof(err);
        err = rc <= 0 ? ETIMEDOUT : 0;
        if (rc > 0) (void)getsockopt(fd_, SOL_SOCKET, SO_ERROR, &err, &elen);
      }
    }
    if (err != 0) {
      close_transport();
      return fail(ErrorCode::kUnavailable, "{}: connect: {}", name(), errno_text(err));
    }
    return fd_;
  }

  LinkUrl url_;
  int fd_{-1};
  std::vector<uint8_t> rx_;
};

}  // namespace

Link::Link(std::string name, const LinkOptions& options, const Clock& clock)
    : options_(options), name_(std::move(name)), clock_(clock) {
  wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
}

Link::~Link() {
  // Derived destructors call stop(); by now the thread is gone.
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

void Link::start() {
  if (thread_.joinable()) return;
  stop_.store(false);
  thread_ = std::thread([this] { run(); });
}

void Link::stop() {
  if (!thread_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_.store(true);
  }
  stop_cv_.notify_all();
  const uint64_t one = 1;
  (void)::write(wake_fd_, &one, sizeof(one));
  thread_.join();
}

bool Link::send(std::span<const uint8_t> frame) {
  bool displaced = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (queue_.size() >= options_.send_queue_frames) {
      queue_.pop_front();
      ++stats_.queue_dropped;
      displaced = true;
    }
    queue_.push_back(Queued{std::vector<uint8_t>(frame.begin(), frame.end()), clock_.now_ns()});
  }
  const uint64_t one = 1;
  (void)::write(wake_fd_, &one, sizeof(one));
  return !displaced;
}

LinkStats Link::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

Status Link::deliver(std::span<const uint8_t> bytes) {
  emit(bytes);
  return ok();
}

void Link::emit(std::span<const uint8_t> bytes) {
  if (on_receive_) on_receive_(bytes);
}

void Link::count_no_peer_drop() {
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.no_peer_dropped;
}

void Link::note_error(const std::string& message) {
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.last_error = message;
}

bool Link::wait_or_stop(int64_t duration_ns) {
  std::unique_lock<std::mutex> lock(mutex_);
  return stop_cv_.wait_for(lock, std::chrono::nanoseconds(duration_ns),
                           [&] { return stop_.load(); });
}

Status Link::write_all(int fd, std::span<const uint8_t> bytes) {
  size_t done = 0;
  int64_t waited_ms = 0;
  const int64_t stall_ms = options_.write_stall_ns / kNsPerMs;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n > 0) {
      done += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EINTR) {
      return fail(ErrorCode::kIo, "{}: write: {}", name_, errno_text(errno));
    }
    if (waited_ms >= stall_ms) {
      return fail(ErrorCode::kTimeout, "{}: write stalled for {} ms", name_, waited_ms);
    }
    pollfd p{fd, POLLOUT, 0};
    (void)::poll(&p, 1, 10);
    waited_ms += 10;
  }
  return ok();
}

void Link::run() {
  int64_t backoff_ns = options_.reconnect_min_ns;
  std::array<uint8_t, 4096> buf{};
  while (!stop_.load()) {
    auto fd = open_transport();
    if (!fd) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        ++stats_.open_failures;
        stats_.last_error = fd.error().describe();
      }
      if (wait_or_stop(backoff_ns)) break;
      backoff_ns = std::min(backoff_ns * 2, options_.reconnect_max_ns);
      continue;
    }
    bool got_data = false;  // only a link that carried data resets the backoff
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.opens;
      stats_.connected = true;
    }
    std::string drop_reason;
    while (!stop_.load() && drop_reason.empty()) {
      std::array<pollfd, 2> fds{pollfd{*fd, POLLIN, 0}, pollfd{wake_fd_, POLLIN, 0}};
      const int rc = ::poll(fds.data(), fds.size(), options_.poll_interval_ms);
      if (rc < 0 && errno != EINTR) {
        drop_reason = fmt::format("{}: poll: {}", name_, errno_text(errno));
        break;
      }
      if ((fds[1].revents & POLLIN) != 0) {
        uint64_t v = 0;
        (void)::read(wake_fd_, &v, sizeof(v));
      }
      if ((fds[0].revents & (POLLIN | POLLHUP | POLLERR)) != 0) {
        for (int i = 0; i < 16; ++i) {  // bounded so sends are not starved by a flood
          auto n = read_some(buf);
          if (!n) {
            drop_reason = n.error().describe();
            break;
          }
          if (*n == 0) break;
          got_data = true;
          {
            std::lock_guard<std::mutex> lock(mutex_);
            stats_.bytes_received += *n;
          }
          if (auto st = deliver(std::span<const uint8_t>(buf.data(), *n)); !st) {
            drop_reason = st.error().describe();
            break;
          }
        }
      }
      // Drain the send queue.
      while (drop_reason.empty()) {
        Queued item;
        {
          std::lock_guard<std::mutex> lock(mutex_);
          if (queue_.empty()) break;
          item = std::move(queue_.front());
          queue_.pop_front();
          if (clock_.now_ns() - item.t_queued_ns > options_.max_queue_age_ns) {
            ++stats_.stale_dropped;
            continue;
          }
        }
        auto st = write_frame(item.bytes);
        if (!st) {
          drop_reason = st.error().describe();
          break;
        }
        std::lock_guard<std::mutex> lock(mutex_);
        ++stats_.frames_sent;
        stats_.bytes_sent += item.bytes.size();
      }
    }
    close_transport();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.connected = false;
      if (!drop_reason.empty()) {
        ++stats_.link_drops;
        stats_.last_error = drop_reason;
      }
    }
    if (!drop_reason.empty()) {
      if (got_data) backoff_ns = options_.reconnect_min_ns;
      if (wait_or_stop(backoff_ns)) break;
      backoff_ns = std::min(backoff_ns * 2, options_.reconnect_max_ns);
    }
  }
}

Result<std::unique_ptr<Link>> make_link(const LinkUrl& url, const LinkOptions& options,
                                        const Clock& clock) {
  switch (url.kind) {
    case LinkKind::kSerial:
      if (!is_supported_baud(url.baud)) {
        return fail(ErrorCode::kInvalidArgument, "serial: baud {} is not supported", url.baud);
      }
      return std::unique_ptr<Link>(std::make_unique<SerialLink>(url, options, clock));
    case LinkKind::kUdp:
    case LinkKind::kUdpIn:
      return std::unique_ptr<Link>(std::make_unique<UdpLink>(url, options, clock));
    case LinkKind::kTcp:
    case LinkKind::kUnix:
      return std::unique_ptr<Link>(std::make_unique<StreamLink>(url, options, clock));
  }
  return fail(ErrorCode::kInternal, "link: unknown kind");
}

}  // namespace vn::mavlink
