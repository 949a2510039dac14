#pragma once
// Per-autopilot encoders (DESIGN §6): turn an EstimatorOutput into exactly what ArduPilot, PX4 or
// iNav parse. They refuse stale or inconsistent input with a counted reason instead of sending it.

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "core/config.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "mavlink/generated/messages.hpp"

namespace vn::mavlink {

// The firmware enum is the config's (one type for config and dialects).
using vn::Firmware;
using vn::parse_firmware;
using vn::to_string;

/// Which clock the time fields of outgoing messages are in (docs/mavlink.md "Timestamps").
enum class StampClock {
  kCompanion,  ///< our monotonic clock: PX4 maps it with its own TIMESYNC (sync_stamp), ArduPilot
               ///< with its jitter correction; neither wants our offset applied first
  kFc,         ///< the FC's clock through our TIMESYNC offset (for a consumer that wants it)
};
/// The clock a firmware expects in time_usec / time_boot_ms: kCompanion for PX4, ArduPilot and
/// iNav (MSP has no time fields).
StampClock stamp_clock(Firmware fw);
/// Minimum interval between two sends of a stream at `hz` (0.9/hz: 10 % margin for frame
/// jitter); 0 (every sample) when unset.
int64_t min_interval_ns(std::optional<double> hz);

/// How VIO reaches ArduPilot.
enum class ArduPilotVioMessages {
  kOdometry,                ///< ODOMETRY (331), LOCAL_FRD / BODY_FRD: preferred
  kVisionPositionAndSpeed,  ///< VISION_POSITION_ESTIMATE + VISION_SPEED_ESTIMATE, older firmware
};

/// Why an encoder did not send a record.
enum class Refusal : uint8_t {
  kNone,          ///< sent
  kInconsistent,  ///< output_mode does not match the filled half
  kNoOutput,      ///< output_mode none
  kStaleSample,   ///< sample older than its window (flow) or vio_max_age_ns (VIO)
  kFutureSample,  ///< sample stamped in the future (clock fault)
  kStaleRange,    ///< flow scaled by a companion rangefinder that is stale or invalid
  kRateLimited,   ///< closer to the previous send than the stream's minimum interval
  kUnsupported,   ///< this firmware cannot take this half (iNav VIO)
  kAccumulated,   ///< integrated flow held by the rate limit, summed into the next send
  kCount,
};
/// Short name of a refusal ("stale_sample", ...).
std::string_view to_string(Refusal r);

/// Geodetic origin for SET_GPS_GLOBAL_ORIGIN.
struct GeoOrigin {
  int32_t latitude_degE7{0};   ///< WGS84 latitude [degE7]
  int32_t longitude_degE7{0};  ///< WGS84 longitude [degE7]
  int32_t altitude_mm{0};      ///< MSL altitude [mm]
};

/// Local monotonic → flight-controller time, from clock alignment.
struct TimeMap {
  int64_t offset_ns{0};  ///< fc_time = local + offset
  bool valid{false};     ///< false: no TIMESYNC yet, local time is sent as is
  /// FC time in microseconds of a local monotonic time.
  [[nodiscard]] uint64_t fc_us(int64_t local_ns) const {
    const int64_t t = local_ns + (valid ? offset_ns : 0);
    return t > 0 ? static_cast<uint64_t>(t / kNsPerUs) : 0;
  }
  /// FC time in milliseconds (time_boot_ms fields), wrapping like the FC's uint32.
  [[nodiscard]] uint32_t fc_ms(int64_t local_ns) const {
    return static_cast<uint32_t>(fc_us(local_ns) / 1000);
  }
};

/// Encoder options; the app fills them from config.
struct EncoderOptions {
  Firmware firmware{Firmware::kArduPilot};  ///< dialect
  uint8_t target_system{1};                 ///< FC system id (SET_GPS_GLOBAL_ORIGIN target)
  uint8_t flow_sensor_id{0};                ///< sensor_id in flow messages
  int64_t flow_min_interval_ns{
      -1};  ///< PX4/iNav sum held windows (integrated flow is never dropped); -1: firmware default
            ///< (ArduPilot 45 ms ≈ ≤22 Hz: EKF3 drops closer samples; PX4/iNav every sample)
  int64_t vio_min_interval_ns{0};  ///< 0: every VIO output (ArduPilot needs ≥4 Hz, PX4 30–50 Hz)
  int64_t distance_min_interval_ns{0};       ///< 0: every new companion range reading is sent once
  std::optional<StampClock> stamp_clock{};   ///< nullopt: the firmware's, see stamp_clock()
  int64_t vio_max_age_ns{100 * kNsPerMs};    ///< VIO older than this is not sent
  int64_t range_max_age_ns{200 * kNsPerMs};  ///< companion range older than this is stale
  int64_t future_tolerance_ns{2 *
                              kNsPerMs};  ///< allowed clock skew before a sample counts as future
  bool px4_send_gyro{true};               ///< false: integrated gyro NaN so PX4 uses its own
  ArduPilotVioMessages ardupilot_vio{ArduPilotVioMessages::kOdometry};  ///< VIO message set
  uint8_t distance_orientation{
      25};  ///< DISTANCE_SENSOR orientation; must equal RNGFND1_ORIENT (25 = down)
  uint8_t distance_sensor_type{0};  ///< MAV_DISTANCE_SENSOR (0 laser)
  uint8_t distance_sensor_id{0};    ///< DISTANCE_SENSOR id
  std::optional<GeoOrigin>
      origin{};  ///< sent once with the first VIO output (ArduPilot has no origin without GPS)
  double inav_opflow_scale{10.5};  ///< iNav opflow_scale: counts per degree of flow
};

/// What one record became.
struct Encoded {
  std::vector<Message> messages;          ///< MAVLink messages, in send order
  std::vector<std::vector<uint8_t>> raw;  ///< pre-framed bytes (MSP for iNav)
  Refusal refusal{Refusal::kNone};        ///< why nothing was sent, or kNone
  bool empty() const { return messages.empty() && raw.empty(); }
};

/// Counters of one encoder.
struct EncoderStats {
  uint64_t flow_sent{0};   ///< flow records sent
  uint64_t vio_sent{0};    ///< VIO records sent
  uint64_t range_sent{0};  ///< rangefinder messages sent
  std::array<uint64_t, static_cast<size_t>(Refusal::kCount)> refused{};  ///< by reason
  /// Count for one reason.
  [[nodiscard]] uint64_t refused_for(Refusal r) const { return refused[static_cast<size_t>(r)]; }
};

/// Encodes estimator outputs in one autopilot's dialect.
class DialectEncoder {
 public:
  explicit DialectEncoder(const EncoderOptions& options);
  /// Encodes one record. companion_range is the companion's own rangefinder (null when the FC owns
  /// it); now_ns is the current monotonic time.
  /// imu_temperature_cdegC is the IMU's temperature when known (PX4's OPTICAL_FLOW_RAD field).
  Encoded encode(const EstimatorOutput& out, const RangeReading* companion_range, int64_t now_ns,
                 const TimeMap& time, std::optional<int16_t> imu_temperature_cdegC = std::nullopt);
  /// Counters.
  [[nodiscard]] const EncoderStats& stats() const { return stats_; }
  /// Makes the next VIO output carry SET_GPS_GLOBAL_ORIGIN again (e.g. the FC rebooted).
  void resend_origin() { origin_sent_ = false; }
  /// Options in use.
  [[nodiscard]] const EncoderOptions& options() const { return options_; }

 private:
  Encoded refuse(Refusal r);
  Encoded encode_flow(const EstimatorOutput& out, const RangeReading* range, bool range_fresh,
                      const TimeMap& time, std::optional<int16_t> temperature_cdegC);
  Encoded encode_vio(const EstimatorOutput& out, const TimeMap& time);

  EncoderOptions options_;
  EncoderStats stats_;
  std::optional<int64_t> last_flow_ns_;
  std::optional<EstimatorOutput> held_flow_;  // PX4/iNav: windows summed while rate-limited
  std::optional<int64_t> last_vio_ns_;
  std::optional<int64_t> last_range_ns_;
  bool origin_sent_{false};
};

/// Encoder options from the service config: dialect, FC system id and the per-stream rates
/// (mavlink.rates, firmware defaults where unset).
EncoderOptions encoder_options(const vn::Config& config);

/// OPTICAL_FLOW_RAD.temperature for a known IMU temperature: MAVLink's IMU convention (RAW_IMU /
/// SCALED_IMU2), 0 = not provided, so a real 0.00 °C goes out as 1 (0.01 °C).
int16_t flow_temperature_field(std::optional<int16_t> imu_temperature_cdegC);

/// PX4 OPTICAL_FLOW_RAD for one flow record (exposed for tests).
OpticalFlowRad px4_optical_flow_rad(const EstimatorOutput& out, const FlowOutput& flow,
                                    const RangeReading* fresh_range, const EncoderOptions& o,
                                    const TimeMap& time,
                                    std::optional<int16_t> imu_temperature_cdegC = std::nullopt);
/// ArduPilot OPTICAL_FLOW for one flow record.
OpticalFlow ardupilot_optical_flow(const EstimatorOutput& out, const FlowOutput& flow,
                                   const RangeReading* fresh_range, const EncoderOptions& o,
                                   const TimeMap& time);
/// DISTANCE_SENSOR for a valid companion range reading.
DistanceSensor distance_sensor(const RangeReading& range, const EncoderOptions& o,
                               const TimeMap& time);
/// ODOMETRY (LOCAL_FRD / BODY_FRD) for one VIO record.
Odometry odometry(const EstimatorOutput& out, const VioOutput& vio, const TimeMap& time);
/// VISION_POSITION_ESTIMATE for one VIO record.
VisionPositionEstimate vision_position_estimate(const EstimatorOutput& out, const VioOutput& vio,
                                                const TimeMap& time);
/// VISION_SPEED_ESTIMATE for one VIO record.
VisionSpeedEstimate vision_speed_estimate(const EstimatorOutput& out, const VioOutput& vio,
                                          const TimeMap& time);
/// iNav MSP frames (optic flow, then rangefinder when given) for one flow record.
std::vector<std::vector<uint8_t>> inav_msp_frames(const EstimatorOutput& out,
                                                  const FlowOutput& flow,
                                                  const RangeReading* fresh_range,
                                                  const EncoderOptions& o);

}  // namespace vn::mavlink
