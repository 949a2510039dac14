#include "app/health_socket.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

namespace vn::app {

HealthSocket::HealthSocket(HealthSocketOptions options) : options_(std::move(options)) {}

HealthSocket::~HealthSocket() {
  stop();
}

Status HealthSocket::start() {
  if (running_) return ok();
  const std::string path = options_.path.string();
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof(addr.sun_path)) {
    return fail(ErrorCode::kInvalidArgument,
                "health socket path '{}': empty or longer than {} bytes", path,
                sizeof(addr.sun_path) - 1);
  }
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    // Only a socket is ours to replace (left behind by a crash); never delete a user's file.
    if (!S_ISSOCK(st.st_mode)) {
      return fail(ErrorCode::kInvalidArgument, "health socket path {} exists and is not a socket",
                  path);
    }
    ::unlink(path.c_str());
  }
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (listen_fd_ < 0)
    return fail(ErrorCode::kIo, "health socket: socket(): {}", std::strerror(errno));
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::listen(listen_fd_, 4) != 0) {
    const int e = errno;
    ::close(listen_fd_);
    listen_fd_ = -1;
    return fail(ErrorCode::kIo, "health socket {}: {}", path, std::strerror(e));
  }
  ::chmod(path.c_str(), static_cast<mode_t>(options_.mode));
  if (::pipe2(wake_fd_, O_CLOEXEC | O_NONBLOCK) != 0) {
    const int e = errno;
    ::close(listen_fd_);
    listen_fd_ = -1;
    ::unlink(path.c_str());
    return fail(ErrorCode::kIo, "health socket: pipe(): {}", std::strerror(e));
  }
  running_ = true;
  thread_ = std::thread([this] { accept_loop(); });
  return ok();
}

void HealthSocket::stop() {
  if (!running_.exchange(false)) return;
  const char b = 1;
  (void)!::write(wake_fd_[1], &b, 1);
  if (thread_.joinable()) thread_.join();
  ::close(listen_fd_);
  listen_fd_ = -1;
  for (int& fd : wake_fd_) {
    ::close(fd);
    fd = -1;
  }
  std::lock_guard lock(mutex_);
  for (int fd : clients_) ::close(fd);
  clients_.clear();
  stats_.connected = 0;
  ::unlink(options_.path.c_str());
}

void HealthSocket::accept_loop() {
  while (running_) {
    std::array<pollfd, 2> p{pollfd{listen_fd_, POLLIN, 0}, pollfd{wake_fd_[0], POLLIN, 0}};
    if (::poll(p.data(), p.size(), 500) <= 0) continue;
    if ((p[1].revents & POLLIN) != 0) break;
    if ((p[0].revents & POLLIN) == 0) continue;
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (fd < 0) continue;
    std::lock_guard lock(mutex_);
    if (static_cast<int>(clients_.size()) >= options_.max_clients) {
      ::close(fd);
      ++stats_.refused;
      continue;
    }
    clients_.push_back(fd);
    ++stats_.accepted;
    stats_.connected = clients_.size();
  }
}

void HealthSocket::publish(const std::string& json_line) {
  const std::string line = json_line + "\n";
  std::lock_guard lock(mutex_);
  for (auto it = clients_.begin(); it != clients_.end();) {
    const ssize_t n = ::send(*it, line.data(), line.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n == static_cast<ssize_t>(line.size())) {
      ++stats_.lines;
      ++it;
      continue;
    }
    ::close(*it);
    it = clients_.erase(it);
    ++stats_.dropped;
  }
  stats_.connected = clients_.size();
}

HealthSocketStats HealthSocket::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace vn::app
