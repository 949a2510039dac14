#pragma once
// vision-nav-engine-sdk: what a VIO engine links to speak IPC v1 with the vision-nav service
// (docs/engine-sdk.md). Parse the command line, connect (handshake included), then loop on
// poll(): config, imu and frame_ready arrive; send pose, alive and log back.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/result.hpp"
#include "shim/channel.hpp"
#include "shim/frame_ring.hpp"
#include "shim/ipc.hpp"

namespace vn::shim {

/// The arguments the service passes to every engine.
struct EngineArgs {
  std::string socket_path;         ///< --socket: the service's control socket
  std::string shm_name;            ///< --shm: POSIX shm name of the frame ring
  uint32_t slot_count{0};          ///< --slot-count: ring slots
  uint32_t slot_size{0};           ///< --slot-size: pixel bytes per slot
  std::vector<std::string> extra;  ///< arguments after "--", for the engine's own use
};

/// Parses `--socket P --shm N --slot-count N --slot-size B [-- extra...]`; every flag required,
/// unknown flags rejected with their name.
Result<EngineArgs> parse_engine_args(int argc, const char* const* argv);

/// An engine's connection to the service.
class EngineClient {
 public:
  /// Connects, sends hello{protocol_version 1, engine_name}, waits up to handshake_timeout_ms for
  /// hello_ack and maps the frame ring.
  static Result<EngineClient> connect(const EngineArgs& args, const std::string& engine_name,
                                      int handshake_timeout_ms = 5000);
  /// Next message from the service (config, imu, frame_ready, shutdown), waiting at most
  /// timeout_ms; nullopt on timeout; kIo when the service went away.
  Result<std::optional<Message>> poll(int timeout_ms);
  /// Copies the frame a frame_ready announced; kNotFound when the service already overwrote it
  /// (skip it: newer frames are coming).
  Result<RingFrameInfo> read_frame(const FrameReady& ready, std::vector<uint8_t>& pixels) const;
  /// Sends a pose estimate.
  Status send_pose(const Pose& pose);
  /// Sends the liveness beacon (send at least every 500 ms; the service restarts an engine
  /// silent for 2 s).
  Status send_alive(int64_t ts_us, uint64_t rss_kb);
  /// Sends a log line.
  Status send_log(const std::string& level, const std::string& msg);
  /// The underlying channel (for raw sends in tests).
  Channel& channel() { return channel_; }

 private:
  EngineClient(Channel channel, FrameRingReader ring)
      : channel_(std::move(channel)), ring_(std::move(ring)) {}
  Channel channel_;
  FrameRingReader ring_;
};

/// Resident set size of this process [KiB], 0 when unknown (reads /proc/self/statm).
uint64_t current_rss_kb();

}  // namespace vn::shim
