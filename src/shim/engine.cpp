#include "shim/engine.hpp"

#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <system_error>
#include <thread>

extern char** environ;  // NOLINT: POSIX, for posix_spawn

namespace vn::shim {
namespace {

std::atomic<uint32_t> g_instance{0};  // distinct socket/shm names per supervisor in one process

std::string describe_status(int status) {
  if (WIFEXITED(status)) return fmt::format("exited with code {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return fmt::format("killed by signal {}", WTERMSIG(status));
  return fmt::format("ended with status {}", status);
}

const char* model_name(DistortionModel m) {
  switch (m) {
    case DistortionModel::kNone:
      return "none";
    case DistortionModel::kRadtan:
      return "radtan";
    case DistortionModel::kEquidistant:
      return "equidistant";
  }
  return "none";
}

}  // namespace

const std::vector<EngineEntry>& engine_registry() {
  static const std::vector<EngineEntry> kRegistry{
      {"vio", "vision-nav-vio"},
      {"vio_openvins", "vision-nav-openvins"},
      {"vio_vins_fusion", "vision-nav-vins-fusion"},
  };
  return kRegistry;
}

Result<EngineEntry> find_engine(const std::string& id) {
  std::string known;
  for (const auto& e : engine_registry()) {
    if (e.id == id) return e;
    known += known.empty() ? e.id : ", " + e.id;
  }
  return fail(ErrorCode::kNotFound, "engine '{}': not in the registry (known: {})", id, known);
}

const char* to_string(EngineState s) {
  switch (s) {
    case EngineState::kStopped:
      return "stopped";
    case EngineState::kHandshaking:
      return "handshaking";
    case EngineState::kRunning:
      return "running";
    case EngineState::kWaitingRestart:
      return "waiting_restart";
  }
  return "unknown";
}

Result<std::filesystem::path> resolve_engine_binary(const std::string& binary,
                                                    const EngineOptions& options) {
  namespace fs = std::filesystem;
  if (binary.empty() || binary.find('/') != std::string::npos || binary == "." || binary == "..") {
    return fail(ErrorCode::kInvalidArgument, "engine binary '{}': must be a plain basename",
                binary);
  }
  bool allowed = std::find(options.allowlist.begin(), options.allowlist.end(), binary) !=
                 options.allowlist.end();
  for (const auto& e : engine_registry()) allowed = allowed || e.binary == binary;
  if (!allowed) {
    return fail(ErrorCode::kInvalidArgument, "engine binary '{}': not on the allowlist", binary);
  }
  std::string tried;
  for (const fs::path& dir :
       {options.install_dir / "vendor", options.install_dir / options.libexec_subdir}) {
    const fs::path candidate = dir / binary;
    tried += (tried.empty() ? "" : ", ") + candidate.string();
    std::error_code ec;
    if (!fs::exists(candidate, ec)) continue;
    const fs::path real = fs::canonical(candidate, ec);
    const fs::path real_dir = fs::canonical(dir, ec);
    if (ec) continue;
    // A symlink must not lead out of the allowed directory.
    if (real.parent_path() != real_dir) {
      return fail(ErrorCode::kInvalidArgument, "engine binary {}: resolves to {}, outside {}",
                  candidate.string(), real.string(), real_dir.string());
    }
    if (!fs::is_regular_file(real, ec) || ::access(real.c_str(), X_OK) != 0) {
      return fail(ErrorCode::kInvalidArgument, "engine binary {}: not an executable file",
                  candidate.string());
    }
    return real;
  }
  return fail(ErrorCode::kNotFound, "engine binary '{}': not found (looked in {})", binary, tried);
}

Result<Config> make_config(const CameraCalibration& calibration, double imu_rate_hz,
                           double camera_rate_hz) {
  if (calibration.placeholder) {
    return fail(ErrorCode::kInvalidArgument,
                "camera calibration: placeholder intrinsics; VIO needs a loaded camchain "
                "(upload_calibration or run calibration first)");
  }
  if (calibration.width <= 0 || calibration.height <= 0 || calibration.fx <= 0.0 ||
      calibration.fy <= 0.0) {
    return fail(ErrorCode::kInvalidArgument,
                "camera calibration: width/height/fx/fy must be positive ({}x{}, fx {}, fy {})",
                calibration.width, calibration.height, calibration.fx, calibration.fy);
  }
  if (!(imu_rate_hz > 0.0) || !(camera_rate_hz > 0.0)) {
    return fail(ErrorCode::kInvalidArgument,
                "engine config: imu_rate_hz {} and camera_rate_hz {} must be positive", imu_rate_hz,
                camera_rate_hz);
  }
  Config c;
  c.intrinsics.model = model_name(calibration.model);
  c.intrinsics.fx = calibration.fx;
  c.intrinsics.fy = calibration.fy;
  c.intrinsics.cx = calibration.cx;
  c.intrinsics.cy = calibration.cy;
  c.intrinsics.width = static_cast<uint32_t>(calibration.width);
  c.intrinsics.height = static_cast<uint32_t>(calibration.height);
  if (calibration.model != DistortionModel::kNone) {
    c.intrinsics.distortion_coeffs.assign(calibration.distortion.begin(),
                                          calibration.distortion.end());
  }
  // T_body_cam maps camera points into the body (IMU) frame; Kalibr's T_cam_imu is its inverse.
  const Mat4 T_cam_imu = calibration.T_body_cam.inverse().matrix();
  for (int r = 0; r < 4; ++r) {
    for (int col = 0; col < 4; ++col)
      c.T_cam_imu[static_cast<std::size_t>(r) * 4 + static_cast<std::size_t>(col)] =
          T_cam_imu(r, col);
  }
  c.timeshift_cam_imu_s = calibration.timeshift_cam_imu_s;
  c.imu_rate_hz = imu_rate_hz;
  c.camera_rate_hz = camera_rate_hz;
  return c;
}

EngineSupervisor::EngineSupervisor(EngineEntry entry, EngineOptions options, const Clock& clock)
    : entry_(std::move(entry)), options_(std::move(options)), clock_(clock) {}

EngineSupervisor::~EngineSupervisor() {
  stop();
}

void EngineSupervisor::event(const char* level, std::string text) {
  events_.push_back(EngineEvent{clock_.now_ns(), level, std::move(text)});
}

Status EngineSupervisor::start(const Config& config) {
  if (state_ != EngineState::kStopped) {
    return fail(ErrorCode::kInvalidArgument, "engine {}: already started", entry_.id);
  }
  auto bin = resolve_engine_binary(entry_.binary, options_);
  if (!bin) return tl::unexpected(bin.error());
  binary_ = *bin;
  config_ = config;
  const uint32_t n = g_instance.fetch_add(1);
  shm_name_ = fmt::format("/vn-ring-{}-{}", ::getpid(), n);
  socket_path_ =
      (options_.runtime_dir / fmt::format("vn-engine-{}-{}.sock", ::getpid(), n)).string();
  auto ring = FrameRingWriter::create(shm_name_, options_.slot_count, options_.slot_size);
  if (!ring) return tl::unexpected(ring.error());
  ring_ = std::move(*ring);
  consecutive_failures_ = 0;
  auto s = spawn();
  if (!s) {
    ring_.reset();
    return s;
  }
  return ok();
}

Status EngineSupervisor::spawn() {
  // A fresh socket per spawn so a connection queued by a dead engine is never mistaken for
  // the new one.
  channel_.reset();
  listener_.reset();
  auto l = Listener::bind(socket_path_, options_.force_stream_socket);
  if (!l) return tl::unexpected(l.error());
  listener_ = std::move(*l);
  const std::string slot_count = std::to_string(options_.slot_count);
  const std::string slot_size = std::to_string(options_.slot_size);
  std::vector<std::string> args{binary_.string(), "--socket", socket_path_,  "--shm",  shm_name_,
                                "--slot-count",   slot_count, "--slot-size", slot_size};
  std::vector<char*> argv;
  argv.reserve(args.size() + 1);
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int rc = ::posix_spawn(&pid, binary_.c_str(), nullptr, nullptr, argv.data(), environ);
  spawn_ns_ = clock_.now_ns();
  if (rc != 0) {
    return fail(ErrorCode::kIo, "engine {}: posix_spawn {}: {}", entry_.id, binary_.string(),
                std::error_code(rc, std::generic_category()).message());
  }
  pid_ = pid;
  if (spawned_once_) ++reset_counter_;
  spawned_once_ = true;
  state_ = EngineState::kHandshaking;
  event("info", fmt::format("engine {}: spawned {} pid {} (reset counter {})", entry_.id,
                            binary_.string(), pid, reset_counter_));
  return ok();
}

void EngineSupervisor::reap() {
  std::erase_if(zombies_, [](pid_t p) {
    int status = 0;
    const pid_t r = ::waitpid(p, &status, WNOHANG);
    return r == p || (r < 0 && errno == ECHILD);
  });
}

void EngineSupervisor::kill_child() {
  if (pid_ > 0) {
    ::kill(pid_, SIGKILL);
    zombies_.push_back(pid_);
    pid_ = -1;
  }
  reap();
}

void EngineSupervisor::fail_engine(const std::string& why) {
  const int64_t now = clock_.now_ns();
  kill_child();
  channel_.reset();
  listener_.reset();
  ++consecutive_failures_;
  int64_t next = std::max(now, spawn_ns_ + options_.min_restart_interval_ns);
  std::string backoff;
  if (consecutive_failures_ > options_.backoff_after_failures) {
    const int doublings = std::min(consecutive_failures_ - options_.backoff_after_failures, 20);
    const int64_t delay =
        std::min(options_.max_backoff_ns, options_.min_restart_interval_ns << doublings);
    next = std::max(next, now + delay);
    backoff = fmt::format(", backing off {} ms after {} failures in a row", delay / kNsPerMs,
                          consecutive_failures_);
  }
  next_spawn_ns_ = next;
  state_ = EngineState::kWaitingRestart;
  event("error", fmt::format("engine {}: {}; restart in {} ms{}", entry_.id, why,
                             (next - now) / kNsPerMs, backoff));
}

void EngineSupervisor::handle(Message&& m) {
  if (auto* p = std::get_if<Pose>(&m)) {
    poses_.push_back(std::move(*p));
    while (poses_.size() > options_.max_queued_poses) poses_.pop_front();
  } else if (auto* a = std::get_if<Alive>(&m)) {
    last_heard_ns_ = clock_.now_ns();
    ++alive_count_;
    (void)a;
  } else if (auto* l = std::get_if<Log>(&m)) {
    const char* level = l->level == "error" ? "error" : (l->level == "warn" ? "warn" : "info");
    event(level, fmt::format("engine {}: {}", entry_.id, l->msg));
  } else {
    event("warn", fmt::format("engine {}: unexpected {} message ignored", entry_.id, type_name(m)));
  }
}

void EngineSupervisor::tick() {
  reap();
  const int64_t now = clock_.now_ns();
  if (state_ == EngineState::kStopped) return;
  if (state_ == EngineState::kWaitingRestart) {
    if (now < next_spawn_ns_) return;
    auto s = spawn();
    if (!s) fail_engine(s.error().message);
    return;
  }
  // True (and the engine failed) when the child has exited.
  auto exited = [this] {
    int status = 0;
    if (pid_ <= 0 || ::waitpid(pid_, &status, WNOHANG) != pid_) return false;
    pid_ = -1;
    fail_engine(describe_status(status));
    return true;
  };
  if (state_ == EngineState::kHandshaking) {
    if (exited()) return;
    if (!channel_) {
      auto a = listener_->accept(0);
      if (!a) {
        fail_engine(a.error().message);
        return;
      }
      if (*a) channel_ = std::move(**a);
    }
    if (channel_) {
      auto m = channel_->receive(0);
      if (!m) {
        fail_engine("handshake: " + m.error().message);
        return;
      }
      if (*m) {
        auto* hello = std::get_if<Hello>(&**m);
        if (hello == nullptr) {
          fail_engine(fmt::format("handshake: expected hello, got {}", type_name(**m)));
          return;
        }
        engine_name_ = hello->engine;
        auto s = channel_->send(HelloAck{kProtocolVersion});
        if (s) s = channel_->send(config_);
        if (!s) {
          fail_engine("handshake: " + s.error().message);
          return;
        }
        state_ = EngineState::kRunning;
        running_since_ns_ = now;
        last_heard_ns_ = now;
        event("info", fmt::format("engine {}: handshake done ('{}'), config sent", entry_.id,
                                  engine_name_));
        return;
      }
    }
    if (now - spawn_ns_ > options_.handshake_timeout_ns) {
      fail_engine(
          fmt::format("no handshake within {} ms", options_.handshake_timeout_ns / kNsPerMs));
    }
    return;
  }
  // Running: drain what arrived, bounded so a flooding engine cannot hold the tick.
  std::string channel_error;
  for (int i = 0; i < 4096; ++i) {
    auto m = channel_->receive(0);
    if (!m) {
      if (m.error().code == ErrorCode::kIo || m.error().code == ErrorCode::kOutOfRange) {
        channel_error = "channel: " + m.error().message;
        break;
      }
      event("warn",
            fmt::format("engine {}: bad message dropped: {}", entry_.id, m.error().message));
      continue;
    }
    if (!*m) break;
    handle(std::move(**m));
  }
  // Checked after draining so poses an engine sent just before exiting are not lost.
  if (exited()) return;
  if (!channel_error.empty()) {
    fail_engine(channel_error);
    return;
  }
  if (now - last_heard_ns_ > options_.alive_timeout_ns) {
    fail_engine(fmt::format("silent for {} ms", (now - last_heard_ns_) / kNsPerMs));
    return;
  }
  if (consecutive_failures_ > 0 && now - running_since_ns_ >= options_.healthy_after_ns) {
    consecutive_failures_ = 0;
  }
}

void EngineSupervisor::push_imu(const ImuSample& sample) {
  if (state_ != EngineState::kRunning || !channel_) {
    ++imu_dropped_;
    return;
  }
  Imu m{ns_to_us(sample.t_sample_ns),
        {sample.gyro_rad_s.x(), sample.gyro_rad_s.y(), sample.gyro_rad_s.z()},
        {sample.accel_m_s2.x(), sample.accel_m_s2.y(), sample.accel_m_s2.z()}};
  if (channel_->send(m)) {
    ++imu_sent_;
  } else {
    ++imu_dropped_;  // the engine is not reading; the watchdog decides if it is dead
  }
}

Status EngineSupervisor::push_frame(const Frame& frame) {
  if (state_ != EngineState::kRunning || !channel_ || !ring_) {
    return fail(ErrorCode::kUnavailable, "engine {}: not running ({})", entry_.id,
                to_string(state_));
  }
  if (frame.gray.empty() || frame.gray.type() != CV_8UC1) {
    return fail(ErrorCode::kInvalidArgument, "frame {}: expected a non-empty CV_8UC1 image",
                frame.seq);
  }
  const cv::Mat img = frame.gray.isContinuous() ? frame.gray : frame.gray.clone();
  const auto width = static_cast<uint32_t>(img.cols);
  const auto height = static_cast<uint32_t>(img.rows);
  auto info = ring_->write(width, height, width, PixelFormat::kGray8, frame.t_exposure_ns,
                           std::span<const uint8_t>(img.data, img.total()));
  if (!info) return tl::unexpected(info.error());
  auto s = channel_->send(FrameReady{ns_to_us(frame.t_exposure_ns), info->seq, info->slot, width,
                                     height, width, PixelFormat::kGray8});
  if (!s) return s;
  ++frames_sent_;
  return ok();
}

std::vector<Pose> EngineSupervisor::drain_poses() {
  std::vector<Pose> out(std::make_move_iterator(poses_.begin()),
                        std::make_move_iterator(poses_.end()));
  poses_.clear();
  return out;
}

std::vector<EngineEvent> EngineSupervisor::drain_events() {
  std::vector<EngineEvent> out = std::move(events_);
  events_.clear();
  return out;
}

void EngineSupervisor::stop() {
  if (channel_) (void)channel_->send(Shutdown{});
  if (pid_ > 0) {
    // Give a clean exit a moment (teardown only), then make sure.
    for (int i = 0; i < 20; ++i) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      ::waitpid(pid_, &status, 0);
      pid_ = -1;
    }
  }
  for (pid_t p : zombies_) {
    int status = 0;
    ::waitpid(p, &status, 0);  // already SIGKILLed: returns at once
  }
  zombies_.clear();
  channel_.reset();
  listener_.reset();
  ring_.reset();
  if (state_ != EngineState::kStopped) event("info", fmt::format("engine {}: stopped", entry_.id));
  state_ = EngineState::kStopped;
}

}  // namespace vn::shim
