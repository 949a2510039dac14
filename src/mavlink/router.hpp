#pragma once
// The MAVLink router: flow half on the flow component, VIO half on the VIO component, each with a
// 1 Hz HEARTBEAT whose system_status follows estimator health; TIMESYNC at 1 Hz; inbound frames
// from the FC decoded into typed subscriptions with timestamps mapped to local monotonic time.

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <span>
#include <typeindex>
#include <unordered_map>
#include <vector>

#include "core/records.hpp"
#include "mavlink/clock_align.hpp"
#include "mavlink/codec.hpp"
#include "mavlink/encoders.hpp"

namespace vn::mavlink {

/// Router settings; the app fills them from config.
struct RouterOptions {
  uint8_t system_id{1};            ///< our system id (a companion shares the FC's system)
  uint8_t flow_component_id{198};  ///< seed design's flow component (MAVLink registers 198 as
                                   ///< PAIRING_MANAGER; 158 PERIPHERAL is the registry's)
  uint8_t vio_component_id{197};   ///< MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
  uint8_t fc_system_id{1};         ///< only frames from this system are delivered inbound
  uint8_t heartbeat_type{18};      ///< MAV_TYPE_ONBOARD_CONTROLLER
  bool flow_component{true};       ///< emit heartbeats for the flow component from the start
  bool vio_component{false};       ///< emit heartbeats for the VIO component from the start
  int64_t heartbeat_interval_ns{1 * kNsPerSec};  ///< 1 Hz per component
  /// Send a heartbeat as soon as a component's status changes (not at the next 1 Hz slot), so
  /// the FC hears of a fault within a tick; at most one such extra heartbeat per this interval.
  bool heartbeat_on_change{false};
  int64_t heartbeat_change_min_gap_ns{200 * kNsPerMs};  ///< spacing of on-change heartbeats
  int64_t timesync_interval_ns{1 * kNsPerSec};          ///< 1 Hz
  /// While a clock jump waits for confirmation, ask again this soon (the mapping is unusable
  /// until then; at 1 Hz a 10 s FC clock step would take 3 s to confirm).
  int64_t timesync_jump_retry_ns{50 * kNsPerMs};
  int64_t critical_after_ns{2 * kNsPerSec};  ///< degraded/failed (or silent) this long → CRITICAL
  int64_t temperature_max_age_ns{2 * kNsPerSec};  ///< an IMU temperature older than this is unknown
  EncoderOptions encoder;                         ///< dialect encoder settings
  ClockAlignOptions clock;                        ///< TIMESYNC filter settings
};

/// Facts about one inbound message.
struct RxMeta {
  int64_t t_rx_ns{0};                  ///< local arrival time
  std::optional<int64_t> t_sample_ns;  ///< its own timestamp mapped to local time, if it has one
                                       ///< and TIMESYNC converged
  uint8_t sysid{0};                    ///< sender
  uint8_t compid{0};                   ///< sender component
};

/// Counters of a router.
struct RouterStats {
  uint64_t frames_out{0};            ///< MAVLink frames handed to the sink
  uint64_t raw_out{0};               ///< pre-framed (MSP) frames handed to the sink
  uint64_t sink_dropped{0};          ///< frames the sink refused or displaced
  uint64_t heartbeats{0};            ///< HEARTBEATs sent
  uint64_t timesync_answers{0};      ///< FC TIMESYNC requests answered
  uint64_t inbound_delivered{0};     ///< messages passed to subscribers
  uint64_t inbound_foreign{0};       ///< frames ignored because they were not from the FC's system
  int64_t last_inbound_ns{-1};       ///< arrival of the newest valid frame from the FC's system
  int64_t last_fc_heartbeat_ns{-1};  ///< arrival of the newest HEARTBEAT from the FC's autopilot
  /// Typical gap between frames from the FC's system [ns] (smoothed; -1 until two arrived): tells
  /// a link that streams telemetry (ms) from one carrying only 1 Hz heartbeats.
  int64_t inbound_gap_ns{-1};
};

/// Router options from the service config: ids, components for the mode, encoder_options().
RouterOptions router_options(const vn::Config& config);

/// Which MAV_STATE a component reports (pure, for tests): STANDBY, ACTIVE, CRITICAL or
/// FLIGHT_TERMINATION.
uint8_t component_state(std::optional<EstimatorState> state, int64_t bad_since_ns,
                        int64_t last_output_ns, int64_t now_ns, int64_t critical_after_ns,
                        bool shutting_down);

/// True for refusals that mean the output was too old or too new to describe the present.
inline bool refusal_is_staleness(Refusal r) {
  return r == Refusal::kStaleSample || r == Refusal::kFutureSample;
}

/// Encodes, stamps and hands frames to a sink (normally Link::send); parses what comes back.
class Router {
 public:
  /// Where frames go; returns false if the frame displaced another (counted).
  using Sink = std::function<bool(std::span<const uint8_t>)>;

  Router(const RouterOptions& options, Sink sink);

  /// Estimator thread: encodes one output in the dialect and queues it. Never blocks on I/O.
  Refusal publish(const EstimatorOutput& out, const RangeReading* companion_range, int64_t now_ns);
  /// Call often (≥ 2 Hz): heartbeats and TIMESYNC requests when due.
  void tick(int64_t now_ns);
  /// Sends one message from the flow component (or the VIO one when only it is active), e.g. a
  /// COMMAND_LONG asking the FC for a stream. Any thread.
  void send(const Message& msg);
  /// Sends FLIGHT_TERMINATION heartbeats on every active component (service shutdown).
  void shutdown(int64_t now_ns);
  /// Link I/O thread: bytes from the FC.
  void on_bytes(std::span<const uint8_t> bytes, int64_t now_ns);

  /// Subscribes to an inbound message type from the FC's system. Call before traffic starts.
  template <class M>
  void subscribe(std::function<void(const M&, const RxMeta&)> handler) {
    handlers_[M::kId].push_back([h = std::move(handler)](const Message& msg, const RxMeta& meta) {
      h(std::get<M>(msg), meta);
    });
  }

  /// Current FC time mapping.
  [[nodiscard]] TimeMap time_map() const;
  /// Copy of the clock-alignment counters.
  [[nodiscard]] ClockAlignStats clock_stats() const;
  /// Router counters.
  [[nodiscard]] RouterStats stats() const;
  /// Encoder counters.
  [[nodiscard]] EncoderStats encoder_stats() const;
  /// Inbound parser counters.
  [[nodiscard]] ParserStats parser_stats() const;
  /// Inbound per-sender counters (frames, sequence gaps), keyed by (sysid << 8 | compid).
  [[nodiscard]] std::map<uint16_t, SenderStats> sender_stats() const;
  /// Sends SET_GPS_GLOBAL_ORIGIN again with the next VIO output (e.g. after the FC rebooted).
  void resend_origin();
  /// A companion IMU's temperature [cdegC] read at t_ns (the FC's RAW_IMU / SCALED_IMU2
  /// temperature is picked up by itself); goes into PX4's OPTICAL_FLOW_RAD.temperature.
  void note_imu_temperature(int16_t temperature_cdegC, int64_t t_ns);

 private:
  struct Component {
    uint8_t id{0};
    bool active{false};
    uint8_t seq{0};
    std::optional<EstimatorState> state;
    int64_t bad_since_ns{-1};
    int64_t last_output_ns{-1};
    int64_t next_heartbeat_ns{0};
    std::optional<uint8_t> last_status;  // system_status of the last heartbeat sent
    int64_t last_heartbeat_ns{-1};
  };
  void send_message(Component& c, const Message& msg);
  void send_heartbeat(Component& c, int64_t now_ns, bool shutting_down);
  void note_state(Component& c, EstimatorState s, int64_t t_ns);
  std::optional<int64_t> sample_time(const Message& msg) const;

  RouterOptions options_;
  Sink sink_;
  mutable std::mutex mutex_;  // guards everything below: publish/tick vs the I/O thread
  DialectEncoder encoder_;
  ClockAlign clock_;
  Parser parser_;
  Component flow_;
  Component vio_;
  int64_t next_timesync_ns_{0};
  std::optional<int16_t> imu_temperature_cdegC_;
  int64_t imu_temperature_t_ns_{0};
  RouterStats stats_;
  std::unordered_map<uint32_t, std::vector<std::function<void(const Message&, const RxMeta&)>>>
      handlers_;
};

}  // namespace vn::mavlink
