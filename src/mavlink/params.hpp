#pragma once
// Autopilot parameters: a blocking ParamClient (PARAM_REQUEST_READ / PARAM_SET with read-back) and
// the per-firmware, per-mode parameter table of DESIGN §6 behind plan_fc_setup / apply_fc_setup.

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/result.hpp"
#include "core/time.hpp"
#include "mavlink/encoders.hpp"
#include "mavlink/generated/messages.hpp"

namespace vn::mavlink {

/// The float on the wire for a parameter value: PX4 sends integers bytewise (bit pattern),
/// ArduPilot as a numeric cast.
float encode_param_value(double value, uint8_t param_type, Firmware fw);
/// The numeric value of a PARAM_VALUE/PARAM_SET float.
double decode_param_value(float wire, uint8_t param_type, Firmware fw);
/// param_id as a string (up to 16 chars, NUL-terminated when shorter).
std::string param_name(const std::array<char, 16>& id);

/// ParamClient settings.
struct ParamClientOptions {
  Firmware firmware{Firmware::kArduPilot};  ///< decides the value encoding
  uint8_t target_system{1};                 ///< FC system id
  uint8_t target_component{1};              ///< autopilot component (MAV_COMP_ID_AUTOPILOT1)
  int64_t timeout_ns{1 * kNsPerSec};        ///< wait for each PARAM_VALUE
  int retries{3};                           ///< attempts per read or write
};

/// One parameter as the FC reported it.
struct ParamReading {
  std::string name;   ///< parameter id
  double value{0.0};  ///< numeric value
  uint8_t type{0};    ///< MAV_PARAM_TYPE
};

/// Blocking parameter access over any MAVLink transport (feed it PARAM_VALUE from the router).
class ParamClient {
 public:
  /// Sends one message to the FC.
  using Send = std::function<void(const Message&)>;
  ParamClient(const ParamClientOptions& options, Send send);
  /// Inbound PARAM_VALUE (any thread).
  void on_param_value(const ParamValue& msg);
  /// Reads one parameter; kNotFound if the FC never answers for that name.
  Result<ParamReading> read(std::string_view name);
  /// Writes one parameter and confirms the FC's echoed value equals it.
  Result<ParamReading> write(std::string_view name, double value, uint8_t type);

 private:
  Result<ParamReading> wait_for(const std::string& name, int64_t timeout_ns);

  ParamClientOptions options_;
  Send send_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<ParamReading> inbox_;
};

/// Options of the fc-setup planner.
struct FcSetupOptions {
  Firmware firmware{Firmware::kArduPilot};  ///< target autopilot
  std::string mode{"optical_flow"};  ///< config mode name (optical_flow, optical_flow_degraded,
                                     ///< vio*, hybrid_of_plus_vio)
  bool companion_rangefinder{
      true};  ///< the companion sends DISTANCE_SENSOR (ArduPilot RNGFND1_TYPE=10)
  std::optional<double>
      flow_delay_ms{};                   ///< measured flow latency (EK3_FLOW_DELAY / EKF2_OF_DELAY)
  std::optional<double> vio_delay_ms{};  ///< measured VIO latency (VISO_DELAY_MS / EKF2_EV_DELAY)
  int px4_flow_rotation{0};              ///< SENS_FLOW_ROT for the camera mount
  int flow_quality_min{50};              ///< EKF2_OF_QMIN (PX4 quality 0–255)
  bool vision_yaw{true};           ///< ArduPilot EK3_SRC1_YAW=6 (vision) instead of 1 (compass)
  bool vision_height{false};       ///< EK3_SRC1_POSZ=6 (vision) instead of 1 (baro)
  bool rangefinder_height{false};  ///< optical flow: EK3_SRC1_POSZ=2 (rangefinder) instead of 1
};

/// One parameter the mode needs.
struct ParamTarget {
  std::string name;   ///< parameter id
  double value{0.0};  ///< wanted value
  uint8_t type{0};    ///< MAV_PARAM_TYPE used if the FC does not report one
  std::string why;    ///< one line for the operator
};

/// The table of DESIGN §6 for one firmware and mode (pure). iNav has no MAVLink parameters.
Result<std::vector<ParamTarget>> fc_param_targets(const FcSetupOptions& options);

/// One line of a plan: current vs wanted.
struct ParamChange {
  ParamTarget target;             ///< what we want
  std::optional<double> current;  ///< what the FC has (nullopt: it does not know the parameter)
  uint8_t fc_type{0};             ///< type the FC reported
  bool needs_change{false};       ///< current differs from wanted
};

/// What fc-setup would do.
struct FcSetupPlan {
  Firmware firmware{Firmware::kArduPilot};  ///< target
  std::string mode;                         ///< mode planned for
  std::vector<ParamChange> changes;         ///< every relevant parameter, changed or not
  std::vector<std::string> missing;  ///< parameters the FC does not have (wrong firmware/version?)
};

/// Reads each relevant parameter and compares with the table; writes nothing.
Result<FcSetupPlan> plan_fc_setup(ParamClient& client, const FcSetupOptions& options);

/// Result of writing one parameter.
struct ParamApplied {
  std::string name;    ///< parameter id
  double before{0.0};  ///< value read before
  double after{0.0};   ///< value read back after the write
};

/// Writes every change of a plan, reading each back; stops at the first failure (error names it).
Result<std::vector<ParamApplied>> apply_fc_setup(ParamClient& client, const FcSetupPlan& plan);

}  // namespace vn::mavlink
