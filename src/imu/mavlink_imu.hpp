#pragma once
// IMU from the flight controller's telemetry: RAW_IMU (27) and SCALED_IMU2 (116). Units per
// message: ArduPilot fills RAW_IMU with mG and mrad/s (the same as SCALED_IMU2 by definition);
// axes are the FC's body FRD, converted here to body FLU. Stamped with the FC's own timestamp
// mapped to local time (never the arrival time); samples are dropped while the map is unknown.

#include <cstdint>

#include "hal/fc_clock.hpp"
#include "imu/imu_source.hpp"
#include "mavlink/generated/messages.hpp"

namespace vn::imu {

/// Options of a MAVLink IMU source.
struct MavlinkImuOptions {
  ImuHealthOptions health{};  ///< rate / staleness policy
  int imu_id{0};  ///< RAW_IMU.id to accept (0 = first IMU); SCALED_IMU2 is IMU 2 by name
};

/// RAW_IMU as ArduPilot sends it (time_usec since FC boot, mG, mrad/s).
class MavlinkRawImuSource final : public ImuSource {
 public:
  explicit MavlinkRawImuSource(const hal::FcClockMap& fc_clock, MavlinkImuOptions options = {});
  [[nodiscard]] std::string_view name() const override { return "mavlink_raw_imu"; }
  /// Feeds one decoded message; returns whether a sample was emitted.
  bool on_message(const mavlink::RawImu& msg);

 private:
  const hal::FcClockMap& fc_clock_;
  MavlinkImuOptions options_;
};

/// SCALED_IMU2 (time_boot_ms, mG, mrad/s).
class MavlinkScaledImu2Source final : public ImuSource {
 public:
  explicit MavlinkScaledImu2Source(const hal::FcClockMap& fc_clock, MavlinkImuOptions options = {});
  [[nodiscard]] std::string_view name() const override { return "mavlink_scaled_imu2"; }
  /// Feeds one decoded message; returns whether a sample was emitted.
  bool on_message(const mavlink::ScaledImu2& msg);

 private:
  const hal::FcClockMap& fc_clock_;
};

/// mG / mrad/s triples in FC body FRD → an ImuSample in body FLU at `t_ns`.
ImuSample imu_sample_from_frd_milli(int64_t t_ns, int16_t xacc_mg, int16_t yacc_mg, int16_t zacc_mg,
                                    int16_t xgyro_mrad, int16_t ygyro_mrad, int16_t zgyro_mrad);

}  // namespace vn::imu
