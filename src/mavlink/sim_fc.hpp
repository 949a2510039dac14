#pragma once
// A simulated flight controller for tests (issue 3 item 9). It lives here rather than in src/sim
// (another engineer's module) and takes the simulator's truth through a callback, so vn_mavlink
// does not depend on vn_sim. It streams telemetry and IMU on its own clock (local + offset),
// answers TIMESYNC and parameter requests, and records every message it receives.

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/time.hpp"
#include "mavlink/codec.hpp"
#include "mavlink/encoders.hpp"
#include "mavlink/msp/msp.hpp"

namespace vn::mavlink {

/// The simulator's truth at one instant (world z up, body FLU, as the simulator uses).
struct SimFcTruth {
  Vec3 p_world_m{Vec3::Zero()};             ///< position [m]
  Vec3 v_world_m_s{Vec3::Zero()};           ///< velocity [m/s]
  Quat q_world_body{Quat::Identity()};      ///< attitude
  Vec3 gyro_body_rad_s{Vec3::Zero()};       ///< angular rate, FLU [rad/s]
  Vec3 accel_body_m_s2{0.0, 0.0, 9.80665};  ///< specific force, FLU [m/s^2] (+g up at rest)
};

/// Simulated-FC settings.
struct SimFcOptions {
  Firmware firmware{Firmware::kArduPilot};  ///< what HEARTBEAT claims to be
  uint8_t system_id{1};                     ///< FC system id
  uint8_t component_id{1};                  ///< MAV_COMP_ID_AUTOPILOT1
  int64_t clock_offset_ns{7 * kNsPerSec};   ///< FC boot clock = local monotonic + this
  double imu_rate_hz{100.0};                ///< RAW_IMU and SCALED_IMU2 rate
  double attitude_rate_hz{50.0};            ///< ATTITUDE rate
  double position_rate_hz{10.0};      ///< GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD rate
  int32_t home_lat_degE7{473977420};  ///< GLOBAL_POSITION_INT origin latitude
  int32_t home_lon_degE7{85455940};   ///< origin longitude
  int32_t home_alt_mm{488000};        ///< origin MSL altitude
  /// The FC's own downward rangefinder streamed as DISTANCE_SENSOR (orientation 25); 0 = none.
  double distance_sensor_rate_hz{0.0};
  /// SIM_STATE (the simulator's true state, as ArduPilot SITL sends it); 0 = only when asked by
  /// MAV_CMD_SET_MESSAGE_INTERVAL, as SITL does.
  double sim_state_rate_hz{0.0};
  size_t max_received{20000};  ///< messages kept for received() (oldest dropped; soak runs)
};

/// One message the simulated FC received.
struct SimFcReceived {
  int64_t t_rx_ns{0};  ///< local time of arrival
  Frame frame;         ///< header (sender ids)
  Message msg;         ///< decoded payload
};

/// A flight controller model speaking MAVLink (and recording MSP for iNav).
class SimFc {
 public:
  /// Where the FC's bytes go (e.g. Link::send of a udpin link).
  using Sink = std::function<bool(std::span<const uint8_t>)>;
  /// Truth at a local time (nullopt: the simulation has no sample).
  using TruthFn = std::function<std::optional<SimFcTruth>(int64_t t_ns)>;

  SimFc(const SimFcOptions& options, TruthFn truth, Sink sink);
  /// Emits whatever telemetry is due at local time now_ns.
  void step(int64_t now_ns);
  /// Bytes from the companion (any thread).
  void on_bytes(std::span<const uint8_t> bytes, int64_t now_ns);
  /// FC boot time [ns] at local time t_ns.
  [[nodiscard]] int64_t fc_time_ns(int64_t t_ns) const { return t_ns + clock_offset_ns_.load(); }
  /// Steps the FC's clock (a TIMESYNC clock-jump fault): FC time = local + offset_ns from now on.
  void set_clock_offset_ns(int64_t offset_ns) { clock_offset_ns_ = offset_ns; }
  /// The FC clock's offset to local monotonic time now.
  [[nodiscard]] int64_t clock_offset_ns() const { return clock_offset_ns_.load(); }
  /// Turns the FC's rangefinder stream off and on again (a dead sensor, for fault tests).
  void set_distance_sensor(bool on) {
    std::lock_guard<std::mutex> lock(mutex_);
    distance_sensor_on_ = on;
  }
  /// Sets a parameter the FC knows (value, MAV_PARAM_TYPE).
  void set_param(const std::string& name, double value, uint8_t type);
  /// Current value of a parameter, if known.
  [[nodiscard]] std::optional<double> param(const std::string& name) const;
  /// Rate the companion asked for of this firmware's true-state message (ArduPilot SIM_STATE,
  /// PX4 HIL_STATE_QUATERNION) [Hz]; 0 = not streaming it.
  [[nodiscard]] double true_state_rate_hz() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return options_.firmware == Firmware::kPx4 ? hil_state_rate_hz_ : sim_state_rate_hz_;
  }
  /// Copy of everything received so far.
  [[nodiscard]] std::vector<SimFcReceived> received() const;
  /// Received messages of one type with their frames.
  template <class M>
  [[nodiscard]] std::vector<std::pair<Frame, M>> received_of() const {
    std::vector<std::pair<Frame, M>> out;
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& r : received_) {
      if (const M* m = std::get_if<M>(&r.msg)) out.emplace_back(r.frame, *m);
    }
    return out;
  }
  /// MSP frames received (iNav).
  [[nodiscard]] std::vector<msp::Frame> received_msp() const;

 private:
  void send(const Message& msg);
  void handle(const Frame& f, const Message& msg, int64_t now_ns);

  SimFcOptions options_;
  std::atomic<int64_t> clock_offset_ns_{0};
  TruthFn truth_;
  Sink sink_;
  mutable std::mutex mutex_;
  Parser parser_;
  msp::Parser msp_parser_;
  uint8_t seq_{0};
  int64_t next_heartbeat_ns_{0};
  int64_t next_imu_ns_{0};
  int64_t next_attitude_ns_{0};
  int64_t next_position_ns_{0};
  int64_t next_distance_ns_{0};
  int64_t next_sim_state_ns_{0};
  double sim_state_rate_hz_{0.0};
  int64_t next_hil_state_ns_{0};
  double hil_state_rate_hz_{0.0};  // PX4's GROUND_TRUTH stream, on request
  bool distance_sensor_on_{true};
  std::map<std::string, std::pair<double, uint8_t>> params_;
  std::deque<SimFcReceived> received_;  // bounded by max_received: a long run must not grow
  std::deque<msp::Frame> msp_received_;
};

}  // namespace vn::mavlink
