#include "app/event_bus.hpp"

#include <algorithm>
#include <array>

namespace vn::app {
namespace {
constexpr std::array<std::pair<Topic, std::string_view>, 8> kTopicNames{{
    {Topic::kSetMode, "set_mode"},
    {Topic::kUploadCalibration, "upload_calibration"},
    {Topic::kStartCalibration, "start_calibration"},
    {Topic::kCalibrationProgress, "calibration_progress"},
    {Topic::kCalibrationComplete, "calibration_complete"},
    {Topic::kRecalibrateImuBiases, "recalibrate_imu_biases"},
    {Topic::kHealth, "health"},
    {Topic::kLog, "log"},
}};
}  // namespace

std::string_view to_string(Topic topic) {
  for (const auto& [t, n] : kTopicNames) {
    if (t == topic) return n;
  }
  return "log";
}

Result<Topic> parse_topic(std::string_view name) {
  for (const auto& [t, n] : kTopicNames) {
    if (n == name) return t;
  }
  return fail(ErrorCode::kInvalidArgument, "unknown event topic '{}'", name);
}

namespace {
// The subscription whose handler this thread is running (so a handler can unsubscribe itself
// without waiting for its own call to end).
thread_local const void* tl_running_sub = nullptr;
}  // namespace

int EventBus::subscribe(std::optional<Topic> topic, Handler handler) {
  auto state = std::make_shared<SubState>();
  state->handler = std::move(handler);
  std::lock_guard lock(mutex_);
  const int id = next_id_++;
  subs_.push_back({id, topic, std::move(state)});
  return id;
}

void EventBus::unsubscribe(int id) {
  std::shared_ptr<SubState> state;
  {
    std::lock_guard lock(mutex_);
    const auto it = std::find_if(subs_.begin(), subs_.end(), [id](const Sub& s) { return s.id == id; });
    if (it == subs_.end()) return;
    state = it->state;
    subs_.erase(it);
  }
  std::unique_lock lock(state->mutex);
  state->removed = true;
  const int own = tl_running_sub == state.get() ? 1 : 0;
  state->idle.wait(lock, [&] { return state->active <= own; });
}

void EventBus::publish(const Event& event) {
  // Copy the matching subscriptions so a handler may (un)subscribe without deadlocking.
  std::vector<std::shared_ptr<SubState>> targets;
  {
    std::lock_guard lock(mutex_);
    ++published_;
    for (const auto& s : subs_) {
      if (!s.topic || *s.topic == event.topic) targets.push_back(s.state);
    }
  }
  for (const auto& st : targets) {
    {
      std::lock_guard lock(st->mutex);
      if (st->removed) continue;
      ++st->active;
    }
    const void* outer = tl_running_sub;
    tl_running_sub = st.get();
    st->handler(event);
    tl_running_sub = outer;
    std::lock_guard lock(st->mutex);
    --st->active;
    st->idle.notify_all();
  }
}

int64_t EventBus::published() const {
  std::lock_guard lock(mutex_);
  return published_;
}

}  // namespace vn::app
