#include "mavlink/sim_fc.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <tuple>
#include <utility>

#include "mavlink/clock_align.hpp"
#include "mavlink/frames.hpp"
#include "mavlink/params.hpp"

namespace vn::mavlink {
namespace {

constexpr double kG = 9.80665;
constexpr double kEarthRadiusM = 6'378'137.0;

int64_t period_ns(double hz) {
  return hz > 0 ? static_cast<int64_t>(1e9 / hz) : INT64_MAX;
}

template <class T>
T sat(double v) {
  return static_cast<T>(std::clamp(std::round(v),
                                   static_cast<double>(std::numeric_limits<T>::min()),
                                   static_cast<double>(std::numeric_limits<T>::max())));
}

// Latitude/longitude [degE7] of a position north/east of home [m] (flat earth about home).
std::pair<int32_t, int32_t> lat_lon_degE7(const Vec3& p_ned_m, int32_t home_lat_degE7,
                                          int32_t home_lon_degE7) {
  const double lat0 = home_lat_degE7 * 1e-7 * M_PI / 180.0;
  return {home_lat_degE7 + sat<int32_t>(p_ned_m.x() / kEarthRadiusM * 180.0 / M_PI * 1e7),
          home_lon_degE7 +
              sat<int32_t>(p_ned_m.y() / (kEarthRadiusM * std::cos(lat0)) * 180.0 / M_PI * 1e7)};
}

}  // namespace

SimFc::SimFc(const SimFcOptions& options, TruthFn truth, Sink sink)
    : options_(options),
      clock_offset_ns_(options.clock_offset_ns),
      truth_(std::move(truth)),
      sink_(std::move(sink)) {}

void SimFc::send(const Message& msg) {
  const auto bytes = encode(msg, FrameHeader{seq_++, options_.system_id, options_.component_id});
  (void)sink_(bytes);
}

void SimFc::set_param(const std::string& name, double value, uint8_t type) {
  std::lock_guard<std::mutex> lock(mutex_);
  params_[name] = {value, type};
}

std::optional<double> SimFc::param(const std::string& name) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = params_.find(name);
  if (it == params_.end()) return std::nullopt;
  return it->second.first;
}

std::vector<SimFcReceived> SimFc::received() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return {received_.begin(), received_.end()};
}

std::vector<msp::Frame> SimFc::received_msp() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return {msp_received_.begin(), msp_received_.end()};
}

void SimFc::step(int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  const int64_t fc_ns = fc_time_ns(now_ns);
  const auto boot_ms = static_cast<uint32_t>(fc_ns / kNsPerMs);
  if (now_ns >= next_heartbeat_ns_) {
    Heartbeat hb;
    hb.type = MAV_TYPE_QUADROTOR;
    hb.autopilot =
        options_.firmware == Firmware::kPx4 ? MAV_AUTOPILOT_PX4 : MAV_AUTOPILOT_ARDUPILOTMEGA;
    hb.system_status = MAV_STATE_ACTIVE;
    hb.mavlink_version = 3;
    send(hb);
    SystemTime st;
    st.time_boot_ms = boot_ms;
    send(st);
    next_heartbeat_ns_ = now_ns + kNsPerSec;
  }
  const auto truth = truth_ ? truth_(now_ns) : std::nullopt;
  if (!truth) return;
  const Mat3 d = flu_to_frd();
  const FrdPose pose = to_frd(truth->p_world_m, truth->q_world_body, truth->v_world_m_s,
                              Mat6::Identity(), Mat3::Identity());
  if (now_ns >= next_imu_ns_) {
    const Vec3 gyro = d * truth->gyro_body_rad_s;
    const Vec3 acc = d * truth->accel_body_m_s2;
    RawImu raw;  // ArduPilot fills RAW_IMU with mG and mrad/s
    raw.time_usec = static_cast<uint64_t>(fc_ns / kNsPerUs);
    raw.xacc = sat<int16_t>(acc.x() / kG * 1000.0);
    raw.yacc = sat<int16_t>(acc.y() / kG * 1000.0);
    raw.zacc = sat<int16_t>(acc.z() / kG * 1000.0);
    raw.xgyro = sat<int16_t>(gyro.x() * 1000.0);
    raw.ygyro = sat<int16_t>(gyro.y() * 1000.0);
    raw.zgyro = sat<int16_t>(gyro.z() * 1000.0);
    send(raw);
    ScaledImu2 s2;
    s2.time_boot_ms = boot_ms;
    s2.xacc_mG = raw.xacc;
    s2.yacc_mG = raw.yacc;
    s2.zacc_mG = raw.zacc;
    s2.xgyro_mrad_s = raw.xgyro;
    s2.ygyro_mrad_s = raw.ygyro;
    s2.zgyro_mrad_s = raw.zgyro;
    send(s2);
    next_imu_ns_ = now_ns + period_ns(options_.imu_rate_hz);
  }
  if (now_ns >= next_attitude_ns_) {
    const Vec3 rpy = euler_zyx(pose.q_frd_body);
    const Vec3 rate = d * truth->gyro_body_rad_s;
    Attitude att;
    att.time_boot_ms = boot_ms;
    att.roll_rad = static_cast<float>(rpy.x());
    att.pitch_rad = static_cast<float>(rpy.y());
    att.yaw_rad = static_cast<float>(rpy.z());
    att.rollspeed_rad_s = static_cast<float>(rate.x());
    att.pitchspeed_rad_s = static_cast<float>(rate.y());
    att.yawspeed_rad_s = static_cast<float>(rate.z());
    send(att);
    next_attitude_ns_ = now_ns + period_ns(options_.attitude_rate_hz);
  }
  if (now_ns >= next_position_ns_) {
    // LOCAL_FRD from the simulator's world is treated as NED for the geodetic fields.
    const Vec3& p = pose.position_frd_m;
    const Vec3& v = pose.velocity_frd_m_s;
    GlobalPositionInt g;
    g.time_boot_ms = boot_ms;
    std::tie(g.lat_degE7, g.lon_degE7) =
        lat_lon_degE7(p, options_.home_lat_degE7, options_.home_lon_degE7);
    g.relative_alt_mm = sat<int32_t>(-p.z() * 1000.0);
    g.alt_mm = options_.home_alt_mm + g.relative_alt_mm;
    g.vx_cm_s = sat<int16_t>(v.x() * 100.0);
    g.vy_cm_s = sat<int16_t>(v.y() * 100.0);
    g.vz_cm_s = sat<int16_t>(v.z() * 100.0);
    const double yaw = euler_zyx(pose.q_frd_body).z();
    g.hdg_cdeg = static_cast<uint16_t>(std::fmod(yaw * 180.0 / M_PI + 360.0, 360.0) * 100.0);
    send(g);
    LocalPositionNed l;
    l.time_boot_ms = boot_ms;
    l.x_m = static_cast<float>(p.x());
    l.y_m = static_cast<float>(p.y());
    l.z_m = static_cast<float>(p.z());
    l.vx_m_s = static_cast<float>(v.x());
    l.vy_m_s = static_cast<float>(v.y());
    l.vz_m_s = static_cast<float>(v.z());
    send(l);
    VfrHud hud;
    hud.alt_m = static_cast<float>(g.alt_mm) / 1000.0f;
    hud.groundspeed_m_s = static_cast<float>(std::hypot(v.x(), v.y()));
    hud.climb_m_s = static_cast<float>(-v.z());
    hud.heading_deg = static_cast<int16_t>(g.hdg_cdeg / 100);
    send(hud);
    next_position_ns_ = now_ns + period_ns(options_.position_rate_hz);
  }
  if (options_.distance_sensor_rate_hz > 0.0 && distance_sensor_on_ &&
      now_ns >= next_distance_ns_) {
    // Slant range to flat ground at world z = 0 along the body's down axis.
    const double cos_tilt = (truth->q_world_body * Vec3::UnitZ()).z();
    const double h = truth->p_world_m.z();
    if (cos_tilt > 0.1 && h > 0.0) {
      DistanceSensor ds;
      ds.time_boot_ms = boot_ms;
      ds.min_distance_cm = 10;
      ds.max_distance_cm = 1200;
      ds.current_distance_cm = sat<uint16_t>(h / cos_tilt * 100.0);
      ds.type = MAV_DISTANCE_SENSOR_LASER;
      ds.orientation = MAV_SENSOR_ROTATION_PITCH_270;
      ds.covariance_cm_2 = 255;  // unknown
      send(ds);
    }
    next_distance_ns_ = now_ns + period_ns(options_.distance_sensor_rate_hz);
  }
  const double sim_state_hz = std::max(options_.sim_state_rate_hz, sim_state_rate_hz_);
  if (sim_state_hz > 0.0 && now_ns >= next_sim_state_ns_) {
    // The true state in NED / FRD (SITL's fields): attitude, body rates, NED velocity and the
    // position as lat/lon/alt about home.
    const Vec3& p = pose.position_frd_m;
    const Vec3& v = pose.velocity_frd_m_s;
    const Vec3 rate = d * truth->gyro_body_rad_s;
    const Vec3 acc = d * truth->accel_body_m_s2;
    SimState ss;
    ss.q1 = static_cast<float>(pose.q_frd_body.w());
    ss.q2 = static_cast<float>(pose.q_frd_body.x());
    ss.q3 = static_cast<float>(pose.q_frd_body.y());
    ss.q4 = static_cast<float>(pose.q_frd_body.z());
    const Vec3 rpy = euler_zyx(pose.q_frd_body);
    ss.roll_rad = static_cast<float>(rpy.x());
    ss.pitch_rad = static_cast<float>(rpy.y());
    ss.yaw_rad = static_cast<float>(rpy.z());
    ss.xacc_m_s2 = static_cast<float>(acc.x());
    ss.yacc_m_s2 = static_cast<float>(acc.y());
    ss.zacc_m_s2 = static_cast<float>(acc.z());
    ss.xgyro_rad_s = static_cast<float>(rate.x());
    ss.ygyro_rad_s = static_cast<float>(rate.y());
    ss.zgyro_rad_s = static_cast<float>(rate.z());
    std::tie(ss.lat_int_degE7, ss.lon_int_degE7) =
        lat_lon_degE7(p, options_.home_lat_degE7, options_.home_lon_degE7);
    ss.lat_deg = static_cast<float>(ss.lat_int_degE7 * 1e-7);
    ss.lon_deg = static_cast<float>(ss.lon_int_degE7 * 1e-7);
    ss.alt_m = static_cast<float>(options_.home_alt_mm / 1000.0 - p.z());
    ss.vn_m_s = static_cast<float>(v.x());
    ss.ve_m_s = static_cast<float>(v.y());
    ss.vd_m_s = static_cast<float>(v.z());
    send(ss);
    next_sim_state_ns_ = now_ns + period_ns(sim_state_hz);
  }
  if (hil_state_rate_hz_ > 0.0 && now_ns >= next_hil_state_ns_) {
    // PX4 SITL's GROUND_TRUTH stream: HIL_STATE_QUATERNION from the simulator's *_groundtruth
    // topics (streams/GROUND_TRUTH.hpp): quaternion w,x,y,z, body rates, lat/lon degE7, MSL alt
    // mm, NED velocity cm/s.
    const Vec3& p = pose.position_frd_m;
    const Vec3& v = pose.velocity_frd_m_s;
    const Vec3 rate = d * truth->gyro_body_rad_s;
    HilStateQuaternion hs;
    hs.time_usec = static_cast<uint64_t>(fc_time_ns(now_ns) / 1000);
    hs.attitude_quaternion = {
        static_cast<float>(pose.q_frd_body.w()), static_cast<float>(pose.q_frd_body.x()),
        static_cast<float>(pose.q_frd_body.y()), static_cast<float>(pose.q_frd_body.z())};
    hs.rollspeed_rad_s = static_cast<float>(rate.x());
    hs.pitchspeed_rad_s = static_cast<float>(rate.y());
    hs.yawspeed_rad_s = static_cast<float>(rate.z());
    std::tie(hs.lat_degE7, hs.lon_degE7) =
        lat_lon_degE7(p, options_.home_lat_degE7, options_.home_lon_degE7);
    hs.alt_mm = sat<int32_t>(options_.home_alt_mm - p.z() * 1000.0);
    hs.vx_cm_s = sat<int16_t>(v.x() * 100.0);
    hs.vy_cm_s = sat<int16_t>(v.y() * 100.0);
    hs.vz_cm_s = sat<int16_t>(v.z() * 100.0);
    send(hs);
    next_hil_state_ns_ = now_ns + period_ns(hil_state_rate_hz_);
  }
}

void SimFc::handle(const Frame& f, const Message& msg, int64_t now_ns) {
  received_.push_back(SimFcReceived{now_ns, f, msg});
  while (received_.size() > options_.max_received) received_.pop_front();
  if (const auto* ts = std::get_if<Timesync>(&msg)) {
    // Answer with the FC's own clock: the companion must recover clock_offset_ns.
    if (auto ans = ClockAlign::answer(*ts, fc_time_ns(now_ns))) send(*ans);
  } else if (const auto* rr = std::get_if<ParamRequestRead>(&msg)) {
    const std::string name = param_name(rr->param_id);
    auto it = params_.find(name);
    if (it == params_.end()) return;
    ParamValue pv;
    pv.param_id = rr->param_id;
    pv.param_type = it->second.second;
    pv.param_value = encode_param_value(it->second.first, pv.param_type, options_.firmware);
    pv.param_count = static_cast<uint16_t>(params_.size());
    send(pv);
  } else if (const auto* cl = std::get_if<CommandLong>(&msg)) {
    // MAV_CMD_SET_MESSAGE_INTERVAL (511): only the true state is on request here, as in SITL:
    // SIM_STATE from ArduPilot, HIL_STATE_QUATERNION (GROUND_TRUTH) from PX4.
    constexpr uint16_t kSetMessageInterval = 511;
    if (cl->command != kSetMessageInterval) return;
    CommandAck ack;
    ack.command = cl->command;
    ack.target_system = f.sysid;
    ack.target_component = f.compid;
    const double hz = cl->param2 > 0.0f ? 1e6 / static_cast<double>(cl->param2) : 0.0;
    const auto id = static_cast<uint32_t>(cl->param1);
    if (id == SimState::kId && options_.firmware == Firmware::kArduPilot) {
      sim_state_rate_hz_ = hz;
      ack.result = MAV_RESULT_ACCEPTED;
    } else if (id == HilStateQuaternion::kId && options_.firmware == Firmware::kPx4) {
      hil_state_rate_hz_ = hz;
      ack.result = MAV_RESULT_ACCEPTED;
    } else {
      ack.result = 3;  // MAV_RESULT_UNSUPPORTED
    }
    send(ack);
  } else if (const auto* ps = std::get_if<ParamSet>(&msg)) {
    const std::string name = param_name(ps->param_id);
    auto it = params_.find(name);
    if (it == params_.end()) return;
    it->second.first = decode_param_value(ps->param_value, ps->param_type, options_.firmware);
    ParamValue pv;
    pv.param_id = ps->param_id;
    pv.param_type = it->second.second;
    pv.param_value = encode_param_value(it->second.first, pv.param_type, options_.firmware);
    pv.param_count = static_cast<uint16_t>(params_.size());
    send(pv);
  }
}

void SimFc::on_bytes(std::span<const uint8_t> bytes, int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (options_.firmware == Firmware::kInav) {
    msp_parser_.feed(bytes, [&](const msp::Frame& f) {
      msp_received_.push_back(f);
      while (msp_received_.size() > options_.max_received) msp_received_.pop_front();
    });
    return;
  }
  parser_.feed(bytes, [&](const Frame& f) {
    if (auto m = decode(f)) handle(f, *m, now_ns);
  });
}

}  // namespace vn::mavlink
