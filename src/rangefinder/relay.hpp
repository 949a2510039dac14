#pragma once
// The flight controller's own rangefinder, relayed: DISTANCE_SENSOR (id 132) decoded by the
// MAVLink layer is handed in; this turns it into a RangeReading stamped with FC time mapped to
// local time.

#include <cstdint>
#include <mutex>
#include <optional>

#include "hal/fc_clock.hpp"
#include "mavlink/generated/messages.hpp"
#include "rangefinder/base.hpp"

namespace vn::rangefinder {

/// Options of the DISTANCE_SENSOR relay.
struct RelayOptions {
  RangeSensorOptions base{};  ///< staleness and health (no thread is used)
  int orientation{25};        ///< MAV_SENSOR_ROTATION_PITCH_270 (downward); others are ignored
  int sensor_id{-1};          ///< only this DISTANCE_SENSOR.id, -1 = any
  int64_t probe_window_ns{3'000'000'000};  ///< probe() succeeds if one arrived this recently
};

/// Relay of the FC's DISTANCE_SENSOR. Push-driven: the MAVLink receive thread calls on_message;
/// start()/step() are not needed.
class DistanceSensorRelay final : public RangeSensor {
 public:
  /// `fc_clock` may be null: samples are then stamped on arrival (the link latency is the error).
  DistanceSensorRelay(const hal::FcClockMap* fc_clock, const Clock& clock,
                      RelayOptions options = {});
  ~DistanceSensorRelay() override;
  [[nodiscard]] std::string_view driver() const override { return "relay"; }
  /// Succeeds when a downward DISTANCE_SENSOR arrived within the probe window.
  Status probe() override;
  /// Feeds one decoded message received at `arrival_ns`; returns whether it was used.
  bool on_message(const mavlink::DistanceSensor& msg, int64_t arrival_ns);

 protected:
  Status init() override { return ok(); }
  Result<std::optional<RangeReading>> measure() override;

 private:
  const hal::FcClockMap* fc_clock_;
  RelayOptions options_;
  std::mutex pending_mutex_;
  std::optional<int64_t> last_arrival_ns_;
};

}  // namespace vn::rangefinder
