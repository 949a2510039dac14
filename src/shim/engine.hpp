#pragma once
// Supervision of an out-of-process VIO engine (DESIGN §10): registry of engine binaries, spawn
// from the install's vendor/libexec dirs only, IPC v1 handshake, config from the camera
// calibration, IMU/frame forwarding, pose draining and the alive watchdog with rate-limited
// restarts. Every call is non-blocking; the owner calls tick() from its loop.

#include <sys/types.h>

#include <cstdint>
#include <deque>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "shim/channel.hpp"
#include "shim/frame_ring.hpp"
#include "shim/ipc.hpp"

namespace vn::shim {

/// One engine the service knows how to run.
struct EngineEntry {
  std::string id;      ///< estimator-facing id ("vio", "vio_openvins", "vio_vins_fusion")
  std::string binary;  ///< executable basename, looked up only under the allowed dirs
};

/// The built-in registry: the built-in engine and the OpenVINS / VINS-Fusion wrappers.
const std::vector<EngineEntry>& engine_registry();
/// Registry lookup by id; kNotFound names the id and the known ones.
Result<EngineEntry> find_engine(const std::string& id);

/// Options of the EngineSupervisor.
struct EngineOptions {
  std::filesystem::path install_dir{
      "/usr"};  ///< root; binaries come from vendor/ or libexec/ under it
  std::string libexec_subdir{
      "libexec/vision-nav"};           ///< the install's libexec dir, relative to install_dir
  std::vector<std::string> allowlist;  ///< extra allowed basenames (registry basenames always are)
  std::filesystem::path runtime_dir{"/tmp"};       ///< where the control socket is created
  uint32_t slot_count{4};                          ///< frame ring slots
  uint32_t slot_size{1280u * 720u * 3u / 2u};      ///< bytes per slot (720p NV12 fits)
  int64_t handshake_timeout_ns{5 * kNsPerSec};     ///< spawn → hello must take less
  int64_t alive_timeout_ns{2 * kNsPerSec};         ///< silence longer than this → restart
  int64_t min_restart_interval_ns{5 * kNsPerSec};  ///< at most one spawn per this interval
  int64_t max_backoff_ns{60 * kNsPerSec};          ///< cap of the backoff after repeated failures
  int backoff_after_failures{3};  ///< consecutive failures before the interval starts doubling
  int64_t healthy_after_ns{30 * kNsPerSec};  ///< a run this long clears the failure count
  std::size_t max_queued_poses{64};          ///< oldest poses dropped beyond this
  bool force_stream_socket{false};           ///< use SOCK_STREAM (tests the fallback)
};

/// Where the supervised engine is in its life.
enum class EngineState { kStopped, kHandshaking, kRunning, kWaitingRestart };
/// Lower-case name of an EngineState.
const char* to_string(EngineState s);

/// Something that happened to the engine, for the log and the snapshot.
struct EngineEvent {
  int64_t t_ns{0};    ///< when, on the supervisor's clock
  std::string level;  ///< "info" | "warn" | "error"
  std::string text;   ///< what happened
};

/// Finds `binary` under <install_dir>/vendor/ or <install_dir>/<libexec_subdir>/, refusing names
/// not on the allowlist, names with a '/', non-executables and symlinks leaving those dirs.
Result<std::filesystem::path> resolve_engine_binary(const std::string& binary,
                                                    const EngineOptions& options);

/// Builds the config message; refuses placeholder intrinsics (VIO needs a real calibration).
Result<Config> make_config(const CameraCalibration& calibration, double imu_rate_hz,
                           double camera_rate_hz);

/// Runs one engine binary and keeps it running.
class EngineSupervisor {
 public:
  /// `clock` must outlive the supervisor; all timeouts are measured on it.
  EngineSupervisor(EngineEntry entry, EngineOptions options, const Clock& clock);
  EngineSupervisor(const EngineSupervisor&) = delete;
  EngineSupervisor& operator=(const EngineSupervisor&) = delete;
  ~EngineSupervisor();

  /// Resolves the binary, creates the ring and socket and spawns the engine.
  Status start(const Config& config);
  /// Sends shutdown, then kills and reaps the engine; removes the socket and ring.
  void stop();
  /// Advances the lifecycle: accept/handshake, drain messages, watchdog, restarts. Non-blocking.
  void tick();

  /// Forwards one IMU sample (dropped unless running; counted).
  void push_imu(const ImuSample& sample);
  /// Publishes a frame into the ring and announces it (dropped unless running; counted).
  Status push_frame(const Frame& frame);
  /// Poses received since the last call, oldest first.
  std::vector<Pose> drain_poses();
  /// Events since the last call.
  std::vector<EngineEvent> drain_events();

  [[nodiscard]] EngineState state() const { return state_; }
  /// Restarts so far (each spawn after the first).
  [[nodiscard]] uint32_t reset_counter() const { return reset_counter_; }
  [[nodiscard]] uint64_t alive_count() const { return alive_count_; }
  [[nodiscard]] uint64_t imu_sent() const { return imu_sent_; }
  [[nodiscard]] uint64_t imu_dropped() const { return imu_dropped_; }
  [[nodiscard]] uint64_t frames_sent() const { return frames_sent_; }
  [[nodiscard]] pid_t pid() const { return pid_; }
  /// Earliest time of the next spawn while kWaitingRestart.
  [[nodiscard]] int64_t next_spawn_ns() const { return next_spawn_ns_; }
  [[nodiscard]] const std::string& engine_name() const { return engine_name_; }

 private:
  Status spawn();
  void fail_engine(const std::string& why);
  void kill_child();
  void reap();
  void handle(Message&& m);
  void event(const char* level, std::string text);

  EngineEntry entry_;
  EngineOptions options_;
  const Clock& clock_;
  Config config_;
  std::filesystem::path binary_;
  std::string socket_path_;
  std::string shm_name_;
  std::optional<Listener> listener_;
  std::optional<FrameRingWriter> ring_;
  std::optional<Channel> channel_;
  EngineState state_{EngineState::kStopped};
  pid_t pid_{-1};
  std::vector<pid_t> zombies_;
  int64_t spawn_ns_{0};
  int64_t running_since_ns_{0};
  int64_t last_heard_ns_{0};
  int64_t next_spawn_ns_{0};
  int consecutive_failures_{0};
  bool spawned_once_{false};
  uint32_t reset_counter_{0};
  uint64_t alive_count_{0};
  uint64_t imu_sent_{0};
  uint64_t imu_dropped_{0};
  uint64_t frames_sent_{0};
  std::string engine_name_;
  std::deque<Pose> poses_;
  std::vector<EngineEvent> events_;
};

}  // namespace vn::shim
