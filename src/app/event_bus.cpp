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

int EventBus::subscribe(std::optional<Topic> topic, Handler handler) {
  std::lock_guard lock(mutex_);
  const int id = next_id_++;
  subs_.push_back({id, topic, std::make_shared<Handler>(std::move(handler))});
  return id;
}

void EventBus::unsubscribe(int id) {
  std::lock_guard lock(mutex_);
  subs_.erase(std::remove_if(subs_.begin(), subs_.end(), [id](const Sub& s) { return s.id == id; }), subs_.end());
}

void EventBus::publish(const Event& event) {
  // Copy the matching handlers so a handler may (un)subscribe without deadlocking.
  std::vector<std::shared_ptr<Handler>> targets;
  {
    std::lock_guard lock(mutex_);
    ++published_;
    for (const auto& s : subs_) {
      if (!s.topic || *s.topic == event.topic) targets.push_back(s.handler);
    }
  }
  for (const auto& h : targets) (*h)(event);
}

int64_t EventBus::published() const {
  std::lock_guard lock(mutex_);
  return published_;
}

}  // namespace vn::app
