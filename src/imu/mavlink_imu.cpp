#include "imu/mavlink_imu.hpp"

#include <fmt/format.h>

namespace vn::imu {

ImuSample imu_sample_from_frd_milli(int64_t t_ns, int16_t xacc_mg, int16_t yacc_mg, int16_t zacc_mg,
                                    int16_t xgyro_mrad, int16_t ygyro_mrad, int16_t zgyro_mrad) {
  ImuSample s;
  s.t_sample_ns = t_ns;
  const double a = 1e-3 * kGravity;
  // FRD → FLU: x stays, y and z flip (a rotation of π about x).
  s.accel_m_s2 = Vec3(a * xacc_mg, -a * yacc_mg, -a * zacc_mg);
  s.gyro_rad_s = Vec3(1e-3 * xgyro_mrad, -1e-3 * ygyro_mrad, -1e-3 * zgyro_mrad);
  return s;
}

MavlinkRawImuSource::MavlinkRawImuSource(const hal::FcClockMap& fc_clock, MavlinkImuOptions options)
    : ImuSource(options.health), fc_clock_(fc_clock), options_(options) {}

bool MavlinkRawImuSource::on_message(const mavlink::RawImu& msg) {
  if (msg.id != options_.imu_id) return false;
  auto t = fc_clock_.fc_us_to_local_ns(msg.time_usec);
  if (!t) {
    drop("RAW_IMU dropped: FC clock offset not known yet (no TIMESYNC)");
    return false;
  }
  return emit(
      imu_sample_from_frd_milli(*t, msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro));
}

MavlinkScaledImu2Source::MavlinkScaledImu2Source(const hal::FcClockMap& fc_clock,
                                                 MavlinkImuOptions options)
    : ImuSource(options.health), fc_clock_(fc_clock) {}

bool MavlinkScaledImu2Source::on_message(const mavlink::ScaledImu2& msg) {
  auto t = fc_clock_.fc_us_to_local_ns(uint64_t{msg.time_boot_ms} * 1000);
  if (!t) {
    drop("SCALED_IMU2 dropped: FC clock offset not known yet (no TIMESYNC)");
    return false;
  }
  return emit(imu_sample_from_frd_milli(*t, msg.xacc_mG, msg.yacc_mG, msg.zacc_mG, msg.xgyro_mrad_s,
                                        msg.ygyro_mrad_s, msg.zgyro_mrad_s));
}

}  // namespace vn::imu
