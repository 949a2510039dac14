#include "mavlink/router.hpp"

#include <algorithm>

namespace vn::mavlink {

uint8_t component_state(std::optional<EstimatorState> state, int64_t bad_since_ns,
                        int64_t last_output_ns, int64_t now_ns, int64_t critical_after_ns,
                        bool shutting_down) {
  if (shutting_down) return MAV_STATE_FLIGHT_TERMINATION;
  if (!state) return MAV_STATE_STANDBY;
  const bool bad = *state == EstimatorState::kDegraded || *state == EstimatorState::kFailed;
  if (bad && bad_since_ns >= 0 && now_ns - bad_since_ns >= critical_after_ns) {
    return MAV_STATE_CRITICAL;
  }
  const bool was_running = bad || *state == EstimatorState::kConverged;
  // A running estimator that went silent is as bad as a failed one.
  if (was_running && last_output_ns >= 0 && now_ns - last_output_ns >= critical_after_ns) {
    return MAV_STATE_CRITICAL;
  }
  if (was_running) return MAV_STATE_ACTIVE;
  return MAV_STATE_STANDBY;  // off, init, converging
}

RouterOptions router_options(const vn::Config& config) {
  RouterOptions ro;
  ro.system_id = static_cast<uint8_t>(config.mavlink.system_id);
  ro.fc_system_id = static_cast<uint8_t>(config.mavlink.fc_system_id);
  ro.flow_component_id = static_cast<uint8_t>(config.mavlink.flow_component_id);
  ro.vio_component_id = static_cast<uint8_t>(config.mavlink.vio_component_id);
  ro.flow_component = is_flow_mode(config.mode) || config.mode == Mode::kOff;
  ro.vio_component = is_vio_mode(config.mode);
  ro.encoder = encoder_options(config);
  return ro;
}

Router::Router(const RouterOptions& options, Sink sink)
    : options_(options), sink_(std::move(sink)), encoder_(options.encoder), clock_(options.clock) {
  flow_.id = options_.flow_component_id;
  flow_.active = options_.flow_component;
  vio_.id = options_.vio_component_id;
  vio_.active = options_.vio_component;
}

void Router::send_message(Component& c, const Message& msg) {
  const auto bytes = encode(msg, FrameHeader{c.seq++, options_.system_id, c.id});
  ++stats_.frames_out;
  if (!sink_(bytes)) ++stats_.sink_dropped;
}

void Router::send(const Message& msg) {
  std::lock_guard lock(mutex_);
  send_message(vio_.active && !flow_.active ? vio_ : flow_, msg);
}

void Router::note_state(Component& c, EstimatorState s, int64_t t_ns) {
  const bool bad = s == EstimatorState::kDegraded || s == EstimatorState::kFailed;
  if (!bad) {
    c.bad_since_ns = -1;
  } else if (c.bad_since_ns < 0) {
    c.bad_since_ns = t_ns;
  }
  c.state = s;
  c.last_output_ns = t_ns;
}

Refusal Router::publish(const EstimatorOutput& out, const RangeReading* companion_range,
                        int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  Component* c = out.output_mode == OutputMode::kVio ? &vio_ : &flow_;
  if (out.output_mode != OutputMode::kNone) c->active = true;
  std::optional<int16_t> temperature;
  if (imu_temperature_cdegC_ && now_ns - imu_temperature_t_ns_ <= options_.temperature_max_age_ns) {
    temperature = imu_temperature_cdegC_;
  }
  const Encoded e = encoder_.encode(out, companion_range, now_ns, clock_.time_map(), temperature);
  // An output too old (or from the future) to send is no sign of life: the heartbeat must not
  // stay ACTIVE while the FC gets nothing (e.g. camera stamps that fell a second behind).
  if (out.output_mode != OutputMode::kNone && !refusal_is_staleness(e.refusal)) {
    note_state(*c, out.state, now_ns);
  }
  for (const Message& m : e.messages) send_message(*c, m);
  for (const auto& raw : e.raw) {
    ++stats_.raw_out;
    if (!sink_(raw)) ++stats_.sink_dropped;
  }
  return e.refusal;
}

void Router::send_heartbeat(Component& c, int64_t now_ns, bool shutting_down) {
  Heartbeat hb;
  hb.type = options_.heartbeat_type;
  hb.autopilot = MAV_AUTOPILOT_INVALID;
  hb.base_mode = 0;
  hb.custom_mode = 0;
  hb.system_status = component_state(c.state, c.bad_since_ns, c.last_output_ns, now_ns,
                                     options_.critical_after_ns, shutting_down);
  hb.mavlink_version = 3;  // MAVLink 2 protocol version field
  c.last_status = hb.system_status;
  c.last_heartbeat_ns = now_ns;
  send_message(c, hb);
  ++stats_.heartbeats;
}

void Router::tick(int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (options_.encoder.firmware == Firmware::kInav) return;  // an MSP link carries no MAVLink
  for (Component* c : {&flow_, &vio_}) {
    if (!c->active) continue;
    bool due = now_ns >= c->next_heartbeat_ns;
    if (!due && options_.heartbeat_on_change && c->last_status &&
        now_ns - c->last_heartbeat_ns >= options_.heartbeat_change_min_gap_ns) {
      due = component_state(c->state, c->bad_since_ns, c->last_output_ns, now_ns,
                            options_.critical_after_ns, false) != *c->last_status;
    }
    if (!due) continue;
    send_heartbeat(*c, now_ns, false);
    c->next_heartbeat_ns = now_ns + options_.heartbeat_interval_ns;
  }
  if (now_ns >= next_timesync_ns_) {
    Component& c = flow_.active ? flow_ : vio_;
    if (c.active) {
      send_message(c, clock_.make_request(now_ns));
      next_timesync_ns_ = now_ns + options_.timesync_interval_ns;
    }
  }
}

void Router::shutdown(int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (options_.encoder.firmware == Firmware::kInav) return;
  for (Component* c : {&flow_, &vio_}) {
    if (c->active) send_heartbeat(*c, now_ns, true);
  }
}

std::optional<int64_t> Router::sample_time(const Message& msg) const {
  // FC boot time in the message → local. GPS_RAW_INT may carry UNIX time: not mappable.
  constexpr uint64_t kUnixThresholdUs = 1'000'000'000'000'000ULL;  // ~31 years of uptime
  auto from_us = [&](uint64_t us) -> std::optional<int64_t> {
    if (us == 0 || us >= kUnixThresholdUs) return std::nullopt;
    return clock_.fc_to_local_ns(static_cast<int64_t>(us) * kNsPerUs);
  };
  auto from_ms = [&](uint32_t ms) -> std::optional<int64_t> {
    if (ms == 0) return std::nullopt;
    return clock_.fc_to_local_ns(static_cast<int64_t>(ms) * kNsPerMs);
  };
  return std::visit(
      [&](const auto& m) -> std::optional<int64_t> {
        if constexpr (requires { m.time_usec; }) {
          return from_us(m.time_usec);
        } else if constexpr (requires { m.time_boot_ms; }) {
          return from_ms(m.time_boot_ms);
        } else {
          return std::nullopt;
        }
      },
      msg);
}

void Router::on_bytes(std::span<const uint8_t> bytes, int64_t now_ns) {
  struct Pending {
    uint32_t msgid;
    Message msg;
    RxMeta meta;
  };
  std::vector<Pending> deliver;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    parser_.feed(bytes, [&](const Frame& f) {
      if (f.sysid != options_.fc_system_id) {
        ++stats_.inbound_foreign;
        return;
      }
      if (stats_.last_inbound_ns >= 0) {
        const int64_t gap = now_ns - stats_.last_inbound_ns;
        stats_.inbound_gap_ns = stats_.inbound_gap_ns < 0
                                    ? gap
                                    : stats_.inbound_gap_ns + (gap - stats_.inbound_gap_ns) / 8;
      }
      stats_.last_inbound_ns = now_ns;
      auto msg = decode(f);
      if (!msg) return;  // valid frame of a type we do not decode
      if (const auto* hb = std::get_if<Heartbeat>(&*msg);
          hb && hb->autopilot != MAV_AUTOPILOT_INVALID) {
        stats_.last_fc_heartbeat_ns =
            now_ns;  // a peer companion's heartbeat says nothing of the FC
      }
      if (const auto* ts = std::get_if<Timesync>(&*msg)) {
        // A request for us (or broadcast) is answered with our monotonic clock: PX4 estimates
        // its offset to us from these and converts our time_usec stamps with it (sync_stamp).
        const bool for_us = ts->target_system == 0 || ts->target_system == options_.system_id;
        if (auto ans = ClockAlign::answer(*ts, now_ns)) {
          if (for_us) {
            ans->target_system = f.sysid;
            ans->target_component = f.compid;
            Component& c = flow_.active ? flow_ : vio_;
            send_message(c, *ans);
            ++stats_.timesync_answers;
          }
        } else {
          if (clock_.on_reply(*ts, now_ns) == SyncSample::kJumpPending) {
            next_timesync_ns_ =
                std::min(next_timesync_ns_, now_ns + options_.timesync_jump_retry_ns);
          }
        }
      }
      if (const auto* raw = std::get_if<RawImu>(&*msg); raw && raw->temperature_cdegC != 0) {
        imu_temperature_cdegC_ = raw->temperature_cdegC;
        imu_temperature_t_ns_ = now_ns;
      } else if (const auto* s2 = std::get_if<ScaledImu2>(&*msg);
                 s2 && s2->temperature_cdegC != 0) {
        imu_temperature_cdegC_ = s2->temperature_cdegC;
        imu_temperature_t_ns_ = now_ns;
      }
      auto it = handlers_.find(f.msgid);
      if (it == handlers_.end()) return;
      const RxMeta meta{now_ns, sample_time(*msg), f.sysid, f.compid};
      deliver.push_back(Pending{f.msgid, *msg, meta});
    });
    stats_.inbound_delivered += deliver.size();
  }
  // Handlers run outside the lock so they may call back into the router.
  for (const Pending& p : deliver) {
    for (const auto& h : handlers_.at(p.msgid)) h(p.msg, p.meta);
  }
}

TimeMap Router::time_map() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return clock_.time_map();
}
ClockAlignStats Router::clock_stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return clock_.stats();
}
RouterStats Router::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}
EncoderStats Router::encoder_stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return encoder_.stats();
}
ParserStats Router::parser_stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return parser_.stats();
}

std::map<uint16_t, SenderStats> Router::sender_stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return parser_.senders();
}
void Router::resend_origin() {
  std::lock_guard<std::mutex> lock(mutex_);
  encoder_.resend_origin();
}
void Router::note_imu_temperature(int16_t temperature_cdegC, int64_t t_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  imu_temperature_cdegC_ = temperature_cdegC;
  imu_temperature_t_ns_ = t_ns;
}

}  // namespace vn::mavlink
