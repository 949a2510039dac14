#pragma once
// Process signals for the service: SIGTERM/SIGINT (stop) and SIGHUP (reload) land in a
// self-pipe; the handler only writes one byte, the service's main loop does the work.

#include <optional>

namespace vn::app {

/// Installs the handlers on construction and restores the old ones on destruction. One per
/// process (a second instance is refused by valid() returning false).
class SignalWatcher {
 public:
  SignalWatcher();
  ~SignalWatcher();
  SignalWatcher(const SignalWatcher&) = delete;
  SignalWatcher& operator=(const SignalWatcher&) = delete;

  /// True when the handlers are installed.
  [[nodiscard]] bool valid() const { return installed_; }
  /// Waits up to timeout_ms for a signal; returns its number (SIGTERM, SIGINT or SIGHUP).
  std::optional<int> wait(int timeout_ms);

 private:
  bool installed_{false};
};

}  // namespace vn::app
