#pragma once
// Autopilot in the loop (issue 7 item 7, `vision-nav sim --truth-from-fc`): the simulator renders
// the camera (and the rangefinder) along the pose an external autopilot reports — SIM_STATE (id
// 108, ArduPilot SITL's true state, asked for with MAV_CMD_SET_MESSAGE_INTERVAL) or PX4 SITL's
// HIL_STATE_QUATERNION (id 115, its GROUND_TRUTH stream), else
// LOCAL_POSITION_NED + ATTITUDE — so ArduPilot or PX4 SITL can fly GPS-denied on our own flow.
// The IMU is the autopilot's RAW_IMU, as on a real vehicle.

#include <memory>
#include <mutex>
#include <optional>

#include "app/service.hpp"
#include "core/time.hpp"
#include "mavlink/generated/messages.hpp"
#include "sim/simulator.hpp"

namespace vn::mavlink {
class Router;
}

namespace vn::app {

/// Tracks the autopilot's true pose in the simulator's world (z up, ground plane z = 0):
/// NED / FRD from the messages, turned into the simulator's FLU axes. Thread-safe.
class FcPoseTracker {
 public:
  /// SIM_STATE received at local `t_rx_ns`: attitude, body rates, NED velocity, lat/lon/alt.
  void on_sim_state(const mavlink::SimState& m, int64_t t_rx_ns);
  /// HIL_STATE_QUATERNION (id 115, PX4 SITL's GROUND_TRUTH stream, asked for the same way):
  /// quaternion, body rates, lat/lon degE7, MSL altitude mm, NED velocity cm/s.
  void on_hil_state_quaternion(const mavlink::HilStateQuaternion& m, int64_t t_rx_ns);
  /// GLOBAL_POSITION_INT: gives the home (ground) altitude, alt − relative_alt.
  void on_global_position(const mavlink::GlobalPositionInt& m, int64_t t_rx_ns);
  /// LOCAL_POSITION_NED (fallback when no SIM_STATE comes): position about the EKF origin.
  void on_local_position(const mavlink::LocalPositionNed& m, int64_t t_rx_ns);
  /// ATTITUDE (fallback): roll, pitch, yaw and body rates.
  void on_attitude(const mavlink::Attitude& m, int64_t t_rx_ns);
  /// The state at local t_ns, extrapolated from the newest message by its velocity (at most
  /// `max_age_ns`); nullopt before a full pose (position, attitude, ground height) is known.
  [[nodiscard]] std::optional<sim::GroundTruth> truth_at(int64_t t_ns,
                                                         int64_t max_age_ns = kNsPerSec / 2) const;
  /// True once SIM_STATE or HIL_STATE_QUATERNION arrived (no need to keep asking for it).
  [[nodiscard]] bool has_true_state() const;

 private:
  // Stores a simulator truth sample (NED / FRD); mutex_ held.
  void set_true_state(double lat_deg, double lon_deg, double alt_msl_m, const Quat& q_ned_frd,
                      const Vec3& v_ned_m_s, const Vec3& omega_frd_rad_s, int64_t t_rx_ns);
  mutable std::mutex mutex_;
  std::optional<int64_t> t_ns_;  // local time of the newest pose
  Vec3 p_world_m_{Vec3::Zero()};
  Vec3 v_world_m_s_{Vec3::Zero()};
  Mat3 R_world_body_{Mat3::Identity()};
  Vec3 omega_body_rad_s_{Vec3::Zero()};
  bool have_position_{false};
  bool have_attitude_{false};
  bool true_state_{false};  // a simulator truth stream (SIM_STATE or HIL_STATE_QUATERNION) arrived
  std::optional<double> home_alt_m_;  // ground altitude (MSL) from GLOBAL_POSITION_INT
  std::optional<std::pair<double, double>> origin_deg_;  // lat/lon of the first SIM_STATE
};

/// Settings of the autopilot-in-the-loop world.
struct FcTruthOptions {
  sim::SimOptions sim;        ///< camera, mount, texture, noise and fps (trajectory unused)
  double pose_rate_hz{50.0};  ///< SIM_STATE rate asked of the autopilot
  double imu_rate_hz{100.0};  ///< RAW_IMU rate asked of the autopilot
  bool rangefinder{true};     ///< a simulated companion rangefinder along the reported pose
};

/// The simulated camera and rangefinder driven by the autopilot's reported pose.
class FcTruthWorld {
 public:
  /// Builds the renderer; errors name the bad simulator option.
  static Result<std::unique_ptr<FcTruthWorld>> create(
      FcTruthOptions options, const Clock& clock = MonotonicClock::instance());
  /// Sources for the service: camera, rangefinder, FC IMU, and the router hook that subscribes
  /// to the pose messages and asks the autopilot for them.
  SourcesFactory sources_factory();
  /// The pose tracker (the truth the run is scored against).
  [[nodiscard]] const FcPoseTracker& tracker() const { return tracker_; }
  /// The tracker, to feed it directly (tests).
  FcPoseTracker& tracker() { return tracker_; }

 private:
  FcTruthWorld(FcTruthOptions options, const Clock& clock, sim::Simulator simulator);
  FcTruthOptions options_;
  const Clock& clock_;
  std::shared_ptr<const sim::Simulator> renderer_;
  FcPoseTracker tracker_;
};

/// COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL (511) asking `target` for message `msg_id` at `hz`.
mavlink::CommandLong message_interval_request(uint8_t target_system, uint8_t target_component,
                                              uint32_t msg_id, double hz);

}  // namespace vn::app
