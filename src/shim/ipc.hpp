#pragma once
// IPC v1 messages between the service and a VIO engine (DESIGN §10): typed structs and a strict
// msgpack codec. A message on the wire is a 4-byte big-endian length followed by one msgpack map
// with a string `type`; this header deals with the map (the body), channel.hpp with the framing.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "core/result.hpp"

namespace vn::shim {

/// The only protocol version this code speaks.
inline constexpr int64_t kProtocolVersion = 1;
/// Largest accepted message body [bytes]; bigger ones are refused on send and receive.
inline constexpr std::size_t kMaxMessageBytes = std::size_t{4} * 1024 * 1024;

/// Pixel formats of frame_ready / the frame ring (wire values).
enum class PixelFormat : uint32_t { kGray8 = 0, kNv12 = 1, kRgb8 = 2 };

/// engine → service: first message after connecting.
struct Hello {
  int64_t protocol_version{kProtocolVersion};  ///< must equal kProtocolVersion
  std::string engine;                          ///< engine's self-reported name
};

/// service → engine: handshake accepted.
struct HelloAck {
  int64_t protocol_version{kProtocolVersion};  ///< version the service will speak
};

/// Camera intrinsics as sent in config.
struct Intrinsics {
  std::string model;                      ///< distortion model: "radtan" | "equidistant" | "none"
  double fx{0.0};                         ///< focal length x [px]
  double fy{0.0};                         ///< focal length y [px]
  double cx{0.0};                         ///< principal point x [px]
  double cy{0.0};                         ///< principal point y [px]
  uint32_t width{0};                      ///< image width [px]
  uint32_t height{0};                     ///< image height [px]
  std::vector<double> distortion_coeffs;  ///< model coefficients (radtan k1 k2 p1 p2)
};

/// service → engine: camera and IMU configuration, sent right after hello_ack.
struct Config {
  Intrinsics intrinsics;               ///< camera intrinsics
  std::array<double, 16> T_cam_imu{};  ///< maps IMU-frame points into the camera frame, row-major
  double timeshift_cam_imu_s{0.0};     ///< Kalibr: t_imu = t_cam + shift [s]
  double imu_rate_hz{0.0};             ///< nominal IMU rate [Hz]
  double camera_rate_hz{0.0};          ///< nominal camera rate [Hz]
};

/// service → engine: one IMU sample (body frame).
struct Imu {
  int64_t ts_us{0};               ///< sample time, service monotonic clock [us]
  std::array<double, 3> gyro{};   ///< angular rate [rad/s]
  std::array<double, 3> accel{};  ///< specific force [m/s^2]
};

/// service → engine: a frame was published in ring slot `slot` with sequence `seq`.
struct FrameReady {
  int64_t ts_us{0};                         ///< exposure time, service monotonic clock [us]
  uint64_t seq{0};                          ///< ring sequence number (0 is a valid frame)
  uint32_t slot{0};                         ///< ring slot index
  uint32_t width{0};                        ///< [px]
  uint32_t height{0};                       ///< [px]
  uint32_t stride{0};                       ///< bytes per row
  PixelFormat format{PixelFormat::kGray8};  ///< pixel format
};

/// engine → service: one pose estimate of the IMU (body) frame in the engine's world frame.
/// World: gravity-aligned with z up (against gravity); its yaw is the engine's own (usually the
/// heading at initialisation). Body: the IMU frame the `imu` samples were given in (here body
/// FLU). Velocity is the body origin's, in world axes.
struct Pose {
  int64_t ts_us{0};                  ///< time of the estimate [us], service clock
  std::array<double, 3> position{};  ///< [m]
  std::array<double, 4> orientation_quat{1.0, 0.0, 0.0, 0.0};  ///< w, x, y, z
  std::array<double, 3> velocity{};                            ///< [m/s]
  std::array<double, 21> covariance{};  ///< upper triangle of the 6x6 pose covariance
  /// Optional (added in v1, absent = unknown): upper triangle xx xy xz yy yz zz of the 3x3
  /// velocity covariance [m^2/s^2], world axes.
  std::optional<std::array<double, 6>> velocity_covariance;
  uint32_t feature_count{0};  ///< tracked features
  uint32_t reset_counter{0};  ///< engine's own reset count
  std::string state;          ///< "off" "init" "converging" "converged" "degraded" "failed"
};

/// engine → service: liveness beacon.
struct Alive {
  int64_t ts_us{0};    ///< engine's send time [us] (informational; the watchdog uses receipt)
  uint64_t rss_kb{0};  ///< engine resident set size [KiB]
};

/// engine → service: a log line.
struct Log {
  std::string level;  ///< "debug" "info" "warn" "error"
  std::string msg;    ///< text
};

/// service → engine: stop cleanly.
struct Shutdown {};

/// Any IPC v1 message.
using Message = std::variant<Hello, HelloAck, Config, Imu, FrameReady, Pose, Alive, Log, Shutdown>;

/// Wire `type` string of a message.
std::string_view type_name(const Message& message);

/// Encodes a message as its msgpack map body (no length prefix); fails above kMaxMessageBytes.
Result<std::vector<uint8_t>> encode(const Message& message);

/// Decodes one msgpack map body strictly: unknown type, missing field, wrong field type, an
/// integer out of its field's range, unknown protocol version or trailing bytes are errors whose
/// message names the field. Integers are accepted where a float is expected; extra keys are
/// ignored so a newer peer can add fields.
Result<Message> decode(std::span<const uint8_t> body);

/// True when `state` is one of the pose state names.
bool is_valid_pose_state(std::string_view state);

}  // namespace vn::shim
