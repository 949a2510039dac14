#include "mavlink/encoders.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "mavlink/frames.hpp"
#include "mavlink/msp/msp.hpp"

namespace vn::mavlink {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

uint8_t quality_byte(const EstimatorOutput& out, int q) {
  if (out.state == EstimatorState::kFailed || out.state == EstimatorState::kOff) return 0;
  return static_cast<uint8_t>(std::clamp(q, 0, 255));
}

template <class T>
T clamp_round(double v) {
  const double lo = static_cast<double>(std::numeric_limits<T>::min());
  const double hi = static_cast<double>(std::numeric_limits<T>::max());
  if (!std::isfinite(v)) return T{0};
  return static_cast<T>(std::clamp(std::round(v), lo, hi));
}

uint16_t cm(double m) {
  return clamp_round<uint16_t>(m * 100.0);
}

bool range_is_fresh(const RangeReading* r, int64_t now_ns, const EncoderOptions& o) {
  return r != nullptr && r->valid && std::isfinite(r->range_m) && r->range_m > 0 &&
         now_ns - r->t_sample_ns <= o.range_max_age_ns &&
         r->t_sample_ns <= now_ns + o.future_tolerance_ns;
}

int64_t default_flow_interval(Firmware fw) {
  return min_interval_ns(default_rates(fw).flow_hz);
}

}  // namespace

StampClock stamp_clock(Firmware fw) {
  // PX4: mavlink_receiver.cpp maps ODOMETRY time_usec with _mavlink_timesync.sync_stamp() and
  // stamps flow and distance on arrival. ArduPilot:
  // GCS_MAVLINK::correct_offboard_timestamp_usec_to_ms (JitterCorrection) learns the offset itself.
  // iNav: MSP has no time fields.
  switch (fw) {
    case Firmware::kPx4:
    case Firmware::kArduPilot:
    case Firmware::kInav:
      return StampClock::kCompanion;
  }
  return StampClock::kCompanion;
}

int64_t min_interval_ns(std::optional<double> hz) {
  if (!hz || !(*hz > 0.0)) return 0;
  return static_cast<int64_t>(std::llround(0.9e9 / *hz));
}

int16_t flow_temperature_field(std::optional<int16_t> imu_temperature_cdegC) {
  if (!imu_temperature_cdegC) return 0;
  return *imu_temperature_cdegC == 0 ? int16_t{1} : *imu_temperature_cdegC;
}

EncoderOptions encoder_options(const vn::Config& config) {
  EncoderOptions o;
  o.firmware = config.firmware;
  o.target_system = static_cast<uint8_t>(config.mavlink.fc_system_id);
  const MavlinkRates rates = resolved_rates(config);
  o.flow_min_interval_ns = min_interval_ns(rates.flow_hz);
  o.distance_min_interval_ns = min_interval_ns(rates.distance_hz);
  o.vio_min_interval_ns = min_interval_ns(rates.vio_hz);
  return o;
}

std::string_view to_string(Refusal r) {
  switch (r) {
    case Refusal::kNone:
      return "none";
    case Refusal::kInconsistent:
      return "inconsistent";
    case Refusal::kNoOutput:
      return "no_output";
    case Refusal::kStaleSample:
      return "stale_sample";
    case Refusal::kFutureSample:
      return "future_sample";
    case Refusal::kStaleRange:
      return "stale_range";
    case Refusal::kRateLimited:
      return "rate_limited";
    case Refusal::kUnsupported:
      return "unsupported";
    case Refusal::kAccumulated:
      return "accumulated";
    case Refusal::kCount:
      break;
  }
  return "?";
}

OpticalFlowRad px4_optical_flow_rad(const EstimatorOutput& out, const FlowOutput& flow,
                                    const RangeReading* fresh_range, const EncoderOptions& o,
                                    const TimeMap& time,
                                    std::optional<int16_t> imu_temperature_cdegC) {
  OpticalFlowRad m;
  m.time_usec = time.fc_us(out.t_ns);
  m.sensor_id = o.flow_sensor_id;
  m.integration_time_us = static_cast<uint32_t>(std::max<int64_t>(0, flow.integration_time_us));
  m.integrated_x_rad = static_cast<float>(flow.integrated_x);
  m.integrated_y_rad = static_cast<float>(flow.integrated_y);
  if (o.px4_send_gyro) {
    m.integrated_xgyro_rad = static_cast<float>(flow.integrated_xgyro);
    m.integrated_ygyro_rad = static_cast<float>(flow.integrated_ygyro);
    m.integrated_zgyro_rad = static_cast<float>(flow.integrated_zgyro);
  } else {
    m.integrated_xgyro_rad = m.integrated_ygyro_rad = m.integrated_zgyro_rad = kNaN;
  }
  // PX4 ≥ 1.14 does not read it (older ones only logged it); the IMU's when known, else 0
  // (unknown).
  m.temperature_cdegC = flow_temperature_field(imu_temperature_cdegC);
  m.quality = quality_byte(out, flow.flow_quality);
  // PX4 turns a positive distance into its distance_sensor topic: only a real, fresh range.
  const bool use_range =
      fresh_range != nullptr && flow.flow_scale_source == ScaleSourceKind::kRangefinder;
  m.distance_m = use_range ? static_cast<float>(flow.flow_distance_m) : -1.0f;
  m.time_delta_distance_us = use_range ? static_cast<uint32_t>(std::max<int64_t>(
                                             0, (out.t_ns - fresh_range->t_sample_ns) / kNsPerUs))
                                       : 0;
  return m;
}

OpticalFlow ardupilot_optical_flow(const EstimatorOutput& out, const FlowOutput& flow,
                                   const RangeReading* fresh_range, const EncoderOptions& o,
                                   const TimeMap& time) {
  OpticalFlow m;
  m.time_usec = time.fc_us(out.t_ns);
  m.sensor_id = o.flow_sensor_id;
  m.flow_x_dpix = clamp_round<int16_t>(flow.flow_dx_px * 10.0);
  m.flow_y_dpix = clamp_round<int16_t>(flow.flow_dy_px * 10.0);
  m.flow_comp_m_x_m_s = 0.0f;  // not used by ArduPilot; we do not invent a compensated value
  m.flow_comp_m_y_m_s = 0.0f;
  m.quality = quality_byte(out, flow.flow_quality);
  const bool use_range =
      fresh_range != nullptr && flow.flow_scale_source == ScaleSourceKind::kRangefinder;
  m.ground_distance_m = use_range ? static_cast<float>(flow.flow_distance_m) : -1.0f;
  m.flow_rate_x_rad_s = static_cast<float>(flow.flow_rate_x);
  m.flow_rate_y_rad_s = static_cast<float>(flow.flow_rate_y);
  return m;
}

DistanceSensor distance_sensor(const RangeReading& range, const EncoderOptions& o,
                               const TimeMap& time) {
  DistanceSensor m;
  m.time_boot_ms = time.fc_ms(range.t_sample_ns);
  m.min_distance_cm = cm(range.min_range_m);
  m.max_distance_cm = cm(range.max_range_m);
  m.current_distance_cm = cm(range.range_m);
  m.type = o.distance_sensor_type;
  m.id = o.distance_sensor_id;
  m.orientation = o.distance_orientation;
  m.covariance_cm_2 = 255;  // UINT8_MAX: unknown
  // MAVLink: 0 unknown, 1 invalid … 100 perfect.
  m.signal_quality_pct =
      range.signal_quality < 0 ? 0 : static_cast<uint8_t>(std::clamp(range.signal_quality, 1, 100));
  return m;
}

Odometry odometry(const EstimatorOutput& out, const VioOutput& vio, const TimeMap& time) {
  const FrdPose p = to_frd(vio.position_m, vio.orientation, vio.velocity_m_s, vio.pose_covariance,
                           vio.velocity_covariance);
  Odometry m;
  m.time_usec = time.fc_us(out.t_ns);
  m.frame_id = MAV_FRAME_LOCAL_FRD;
  m.child_frame_id = MAV_FRAME_BODY_FRD;
  m.x_m = static_cast<float>(p.position_frd_m.x());
  m.y_m = static_cast<float>(p.position_frd_m.y());
  m.z_m = static_cast<float>(p.position_frd_m.z());
  m.q = {static_cast<float>(p.q_frd_body.w()), static_cast<float>(p.q_frd_body.x()),
         static_cast<float>(p.q_frd_body.y()), static_cast<float>(p.q_frd_body.z())};
  m.vx_m_s = static_cast<float>(p.velocity_body_m_s.x());  // child frame BODY_FRD
  m.vy_m_s = static_cast<float>(p.velocity_body_m_s.y());
  m.vz_m_s = static_cast<float>(p.velocity_body_m_s.z());
  m.rollspeed_rad_s = m.pitchspeed_rad_s = m.yawspeed_rad_s = kNaN;  // not estimated
  m.pose_covariance = upper_triangle(p.pose_covariance);
  Mat6 vel = Mat6::Constant(0.0);
  vel.topLeftCorner<3, 3>() = p.velocity_cov_body;
  for (int i = 3; i < 6; ++i) vel(i, i) = std::numeric_limits<double>::quiet_NaN();
  m.velocity_covariance = upper_triangle(vel);
  m.reset_counter = static_cast<uint8_t>(vio.reset_counter & 0xFF);
  m.estimator_type = MAV_ESTIMATOR_TYPE_VIO;
  m.quality_pct = out.state == EstimatorState::kFailed ? int8_t{-1} : int8_t{0};  // 0 = unknown
  return m;
}

VisionPositionEstimate vision_position_estimate(const EstimatorOutput& out, const VioOutput& vio,
                                                const TimeMap& time) {
  const FrdPose p = to_frd(vio.position_m, vio.orientation, vio.velocity_m_s, vio.pose_covariance,
                           vio.velocity_covariance);
  const Vec3 rpy = euler_zyx(p.q_frd_body);
  VisionPositionEstimate m;
  m.usec = time.fc_us(out.t_ns);
  m.x_m = static_cast<float>(p.position_frd_m.x());
  m.y_m = static_cast<float>(p.position_frd_m.y());
  m.z_m = static_cast<float>(p.position_frd_m.z());
  m.roll_rad = static_cast<float>(rpy.x());
  m.pitch_rad = static_cast<float>(rpy.y());
  m.yaw_rad = static_cast<float>(rpy.z());
  m.covariance = upper_triangle(p.pose_covariance);
  m.reset_counter = static_cast<uint8_t>(vio.reset_counter & 0xFF);
  return m;
}

VisionSpeedEstimate vision_speed_estimate(const EstimatorOutput& out, const VioOutput& vio,
                                          const TimeMap& time) {
  const FrdPose p = to_frd(vio.position_m, vio.orientation, vio.velocity_m_s, vio.pose_covariance,
                           vio.velocity_covariance);
  VisionSpeedEstimate m;
  m.usec = time.fc_us(out.t_ns);
  m.x_m_s = static_cast<float>(p.velocity_frd_m_s.x());
  m.y_m_s = static_cast<float>(p.velocity_frd_m_s.y());
  m.z_m_s = static_cast<float>(p.velocity_frd_m_s.z());
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      m.covariance[static_cast<size_t>(i) * 3 + static_cast<size_t>(j)] =
          static_cast<float>(p.velocity_cov_frd(i, j));
    }
  }
  m.reset_counter = static_cast<uint8_t>(vio.reset_counter & 0xFF);
  return m;
}

std::vector<std::vector<uint8_t>> inav_msp_frames(const EstimatorOutput& out,
                                                  const FlowOutput& flow,
                                                  const RangeReading* fresh_range,
                                                  const EncoderOptions& o) {
  constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
  const uint8_t q = quality_byte(out, flow.flow_quality);
  // iNav divides motion counts by opflow_scale (counts per degree) and the window to get a rate.
  const auto mx = clamp_round<int32_t>(flow.integrated_x * kRadToDeg * o.inav_opflow_scale);
  const auto my = clamp_round<int32_t>(flow.integrated_y * kRadToDeg * o.inav_opflow_scale);
  std::vector<std::vector<uint8_t>> frames;
  frames.push_back(
      msp::encode({'<', 0, msp::kSensorOpticFlow, msp::optic_flow_payload(q, mx, my)}));
  if (fresh_range != nullptr) {
    const auto rq =
        static_cast<uint8_t>(fresh_range->signal_quality < 0
                                 ? 255
                                 : std::clamp(fresh_range->signal_quality * 255 / 100, 0, 255));
    frames.push_back(msp::encode(
        {'<', 0, msp::kSensorRangefinder,
         msp::rangefinder_payload(rq, clamp_round<int32_t>(fresh_range->range_m * 1000.0))}));
  }
  return frames;
}

DialectEncoder::DialectEncoder(const EncoderOptions& options) : options_(options) {
  if (options_.flow_min_interval_ns < 0) {
    options_.flow_min_interval_ns = default_flow_interval(options_.firmware);
  }
}

Encoded DialectEncoder::refuse(Refusal r) {
  ++stats_.refused[static_cast<size_t>(r)];
  Encoded e;
  e.refusal = r;
  return e;
}

Encoded DialectEncoder::encode(const EstimatorOutput& out, const RangeReading* companion_range,
                               int64_t now_ns, const TimeMap& fc_time,
                               std::optional<int16_t> imu_temperature_cdegC) {
  // The clock the autopilot expects: our own for every released firmware (see stamp_clock()).
  const StampClock clock = options_.stamp_clock.value_or(stamp_clock(options_.firmware));
  const TimeMap time = clock == StampClock::kFc ? fc_time : TimeMap{};
  if (!out.is_consistent()) return refuse(Refusal::kInconsistent);
  if (out.output_mode == OutputMode::kNone) return refuse(Refusal::kNoOutput);
  if (out.t_ns > now_ns + options_.future_tolerance_ns) return refuse(Refusal::kFutureSample);
  const int64_t age_ns = now_ns - out.t_ns;
  if (out.output_mode == OutputMode::kOpticalFlow) {
    const FlowOutput& flow = *out.flow;
    // A flow sample describes its window; once older than the window it describes the past.
    if (flow.integration_time_us <= 0 || age_ns > flow.integration_time_us * kNsPerUs) {
      return refuse(Refusal::kStaleSample);
    }
    const bool fresh = range_is_fresh(companion_range, now_ns, options_);
    if (companion_range != nullptr && !fresh &&
        flow.flow_scale_source == ScaleSourceKind::kRangefinder) {
      return refuse(Refusal::kStaleRange);
    }
    const bool integrated = options_.firmware != Firmware::kArduPilot;
    if (integrated && held_flow_) {
      // Windows are contiguous ([t_prev, t_curr]); a gap means frames were lost: drop the held sum.
      const FlowOutput& h = *held_flow_->flow;
      const int64_t gap_ns = out.t_ns - flow.integration_time_us * kNsPerUs - held_flow_->t_ns;
      if (std::abs(gap_ns) > 5 * kNsPerMs) {
        held_flow_.reset();
      } else {
        EstimatorOutput merged = out;
        FlowOutput& m = *merged.flow;
        m.integrated_x += h.integrated_x;
        m.integrated_y += h.integrated_y;
        m.integrated_xgyro += h.integrated_xgyro;
        m.integrated_ygyro += h.integrated_ygyro;
        m.integrated_zgyro += h.integrated_zgyro;
        m.integration_time_us += h.integration_time_us;
        m.flow_quality = std::min(m.flow_quality, h.flow_quality);
        m.flow_dx_px += h.flow_dx_px;
        m.flow_dy_px += h.flow_dy_px;
        const double dt = static_cast<double>(m.integration_time_us) * 1e-6;
        m.flow_rate_x = m.integrated_x / dt;
        m.flow_rate_y = m.integrated_y / dt;
        held_flow_ = merged;
      }
    }
    if (last_flow_ns_ && out.t_ns - *last_flow_ns_ < options_.flow_min_interval_ns) {
      if (!integrated) return refuse(Refusal::kRateLimited);  // ArduPilot takes rates: skip
      if (!held_flow_) held_flow_ = out;
      return refuse(Refusal::kAccumulated);
    }
    if (held_flow_) {
      const EstimatorOutput merged = *held_flow_;
      held_flow_.reset();
      return encode_flow(merged, companion_range, fresh, time, imu_temperature_cdegC);
    }
    return encode_flow(out, companion_range, fresh, time, imu_temperature_cdegC);
  }
  if (options_.firmware == Firmware::kInav) return refuse(Refusal::kUnsupported);
  if (age_ns > options_.vio_max_age_ns) return refuse(Refusal::kStaleSample);
  if (last_vio_ns_ && out.t_ns - *last_vio_ns_ < options_.vio_min_interval_ns) {
    return refuse(Refusal::kRateLimited);
  }
  return encode_vio(out, time);
}

Encoded DialectEncoder::encode_flow(const EstimatorOutput& out, const RangeReading* range,
                                    bool range_fresh, const TimeMap& time,
                                    std::optional<int16_t> temperature_cdegC) {
  const FlowOutput& flow = *out.flow;
  const RangeReading* fresh = range_fresh ? range : nullptr;
  // Each range reading goes out once, even if several flow samples share it, and no closer to
  // the previous one than the distance stream's interval.
  const bool new_range =
      fresh != nullptr && (!last_range_ns_ || (fresh->t_sample_ns > *last_range_ns_ &&
                                               fresh->t_sample_ns - *last_range_ns_ >=
                                                   options_.distance_min_interval_ns));
  Encoded e;
  switch (options_.firmware) {
    case Firmware::kPx4:
      e.messages.emplace_back(
          px4_optical_flow_rad(out, flow, fresh, options_, time, temperature_cdegC));
      break;
    case Firmware::kArduPilot:
      e.messages.emplace_back(ardupilot_optical_flow(out, flow, fresh, options_, time));
      if (new_range) {
        e.messages.emplace_back(distance_sensor(*fresh, options_, time));
        ++stats_.range_sent;
      }
      break;
    case Firmware::kInav:
      e.raw = inav_msp_frames(out, flow, new_range ? fresh : nullptr, options_);
      if (new_range) ++stats_.range_sent;
      break;
  }
  if (new_range) last_range_ns_ = fresh->t_sample_ns;
  last_flow_ns_ = out.t_ns;
  ++stats_.flow_sent;
  return e;
}

Encoded DialectEncoder::encode_vio(const EstimatorOutput& out, const TimeMap& time) {
  const VioOutput& vio = *out.vio;
  Encoded e;
  if (options_.origin && !origin_sent_ && options_.firmware == Firmware::kArduPilot) {
    SetGpsGlobalOrigin o;
    o.target_system = options_.target_system;
    o.latitude_degE7 = options_.origin->latitude_degE7;
    o.longitude_degE7 = options_.origin->longitude_degE7;
    o.altitude_mm = options_.origin->altitude_mm;
    o.time_usec = time.fc_us(out.t_ns);
    e.messages.emplace_back(o);
    origin_sent_ = true;
  }
  if (options_.firmware == Firmware::kArduPilot &&
      options_.ardupilot_vio == ArduPilotVioMessages::kVisionPositionAndSpeed) {
    e.messages.emplace_back(vision_position_estimate(out, vio, time));
    e.messages.emplace_back(vision_speed_estimate(out, vio, time));
  } else {
    e.messages.emplace_back(odometry(out, vio, time));  // ArduPilot default and PX4
  }
  last_vio_ns_ = out.t_ns;
  ++stats_.vio_sent;
  return e;
}

}  // namespace vn::mavlink
