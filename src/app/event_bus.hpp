#pragma once
// The service's event bus (DESIGN §4 topics). Publishers never block on subscribers' work:
// handlers run synchronously but must be quick (queue and return); the HTTP event stream keeps
// a bounded queue per client.

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/result.hpp"

namespace vn::app {

/// Event topics.
enum class Topic {
  kSetMode,               ///< {mode}
  kUploadCalibration,     ///< {camchain: YAML text}
  kStartCalibration,      ///< {bundle}
  kCalibrationProgress,   ///< {stage, percent, detail}
  kCalibrationComplete,   ///< {result} or {error}
  kRecalibrateImuBiases,  ///< {}
  kHealth,                ///< the snapshot, once a second
  kLog,                   ///< {level, msg}
};
/// Wire name ("set_mode", "calibration_progress", "health", ...).
std::string_view to_string(Topic topic);
/// Parses a wire name.
Result<Topic> parse_topic(std::string_view name);

/// One event.
struct Event {
  Topic topic{Topic::kLog};     ///< what it is about
  nlohmann::json payload;       ///< topic-specific body
  int64_t t_ns{0};              ///< when it was published (monotonic)
};

/// Thread-safe publish/subscribe.
class EventBus {
 public:
  using Handler = std::function<void(const Event&)>;
  /// Subscribes to one topic, or to all when `topic` is empty; returns an id for unsubscribe.
  int subscribe(std::optional<Topic> topic, Handler handler);
  /// Removes a subscription. When it returns, the handler is not running on any other thread and
  /// will not be called again, so its captures may be destroyed. A handler may unsubscribe itself.
  void unsubscribe(int id);
  /// Delivers `event` to every matching subscriber (in the publisher's thread).
  void publish(const Event& event);
  /// Number of events published so far.
  [[nodiscard]] int64_t published() const;

 private:
  // Per-subscription state shared with in-flight publishes, so unsubscribe can wait for them.
  struct SubState {
    Handler handler;
    std::mutex mutex;
    std::condition_variable idle;
    int active{0};
    bool removed{false};
  };
  struct Sub {
    int id;
    std::optional<Topic> topic;
    std::shared_ptr<SubState> state;
  };
  mutable std::mutex mutex_;
  std::vector<Sub> subs_;
  int next_id_{1};
  int64_t published_{0};
};

}  // namespace vn::app
