#pragma once
// Health snapshots as JSON lines on a Unix stream socket (issue 7 item 3): an on-board agent
// connects and relays each line to the ground station. A slow or dead client is dropped, never
// waited for: the publisher runs on the health tick.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/result.hpp"

namespace vn::app {

/// Settings of the health socket.
struct HealthSocketOptions {
  std::filesystem::path path;  ///< socket file; a stale one left by a crash is replaced
  int max_clients{8};          ///< further connections are closed at once
  unsigned mode{0660};         ///< file permissions (owner and group may read the health)
};

/// Counters of the health socket.
struct HealthSocketStats {
  uint64_t accepted{0};  ///< connections accepted
  uint64_t refused{0};   ///< connections closed because max_clients were connected
  uint64_t dropped{0};   ///< clients dropped (hung up, or too slow to take a line)
  uint64_t lines{0};     ///< lines written (summed over clients)
  size_t connected{0};   ///< clients now
};

/// A listening Unix socket broadcasting one JSON object per line.
class HealthSocket {
 public:
  explicit HealthSocket(HealthSocketOptions options);
  ~HealthSocket();
  HealthSocket(const HealthSocket&) = delete;
  HealthSocket& operator=(const HealthSocket&) = delete;

  /// Binds and starts accepting; refuses a path that exists and is not a socket.
  Status start();
  /// Stops accepting, closes every client and removes the socket file. Idempotent.
  void stop();
  /// Writes `json_line` + '\n' to every client without blocking; a client that cannot take the
  /// whole line now is dropped (a partial line would corrupt its stream).
  void publish(const std::string& json_line);
  /// Counters.
  [[nodiscard]] HealthSocketStats stats() const;

 private:
  void accept_loop();
  HealthSocketOptions options_;
  int listen_fd_{-1};
  int wake_fd_[2]{-1, -1};
  std::atomic<bool> running_{false};
  std::thread thread_;
  mutable std::mutex mutex_;
  std::vector<int> clients_;
  HealthSocketStats stats_;
};

}  // namespace vn::app
