#include "app/signals.hpp"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>

namespace vn::app {
namespace {

int g_pipe[2] = {-1, -1};
std::atomic<bool> g_taken{false};
struct sigaction g_old_term {};
struct sigaction g_old_int {};
struct sigaction g_old_hup {};

extern "C" void on_signal(int signo) {
  const int saved = errno;
  const auto b = static_cast<unsigned char>(signo);
  // Async-signal-safe: one write to a non-blocking pipe; a full pipe just loses a duplicate.
  [[maybe_unused]] const ssize_t n = ::write(g_pipe[1], &b, 1);
  errno = saved;
}

}  // namespace

SignalWatcher::SignalWatcher() {
  if (g_taken.exchange(true)) return;
  if (::pipe2(g_pipe, O_CLOEXEC | O_NONBLOCK) != 0) {
    g_taken = false;
    return;
  }
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  ::sigaction(SIGTERM, &sa, &g_old_term);
  ::sigaction(SIGINT, &sa, &g_old_int);
  ::sigaction(SIGHUP, &sa, &g_old_hup);
  installed_ = true;
}

SignalWatcher::~SignalWatcher() {
  if (!installed_) return;
  ::sigaction(SIGTERM, &g_old_term, nullptr);
  ::sigaction(SIGINT, &g_old_int, nullptr);
  ::sigaction(SIGHUP, &g_old_hup, nullptr);
  ::close(g_pipe[0]);
  ::close(g_pipe[1]);
  g_pipe[0] = g_pipe[1] = -1;
  g_taken = false;
}

std::optional<int> SignalWatcher::wait(int timeout_ms) {
  if (!installed_) return std::nullopt;
  pollfd p{g_pipe[0], POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) <= 0) return std::nullopt;
  unsigned char b = 0;
  if (::read(g_pipe[0], &b, 1) != 1) return std::nullopt;
  return static_cast<int>(b);
}

}  // namespace vn::app
