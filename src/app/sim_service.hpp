#pragma once
// The service on the simulator (issue 7 item 7): a paced simulated camera and IMU, the
// simulated rangefinder twin and a simulated flight controller on a real loopback UDP link, all
// reading one ground truth on the local monotonic clock.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "app/service.hpp"
#include "app/sim_run.hpp"
#include "calibration/aprilgrid.hpp"
#include "core/time.hpp"
#include "mavlink/sim_fc.hpp"
#include "rangefinder/sim.hpp"
#include "sim/simulator.hpp"

namespace vn::mavlink {
class Link;
}
namespace vn::calibration::testing {
class BoardViewRenderer;
class BoardSweepTrajectory;
}  // namespace vn::calibration::testing

namespace vn::app {

/// Options of the simulated world.
struct SimWorldOptions {
  sim::SimOptions sim;                 ///< trajectory, camera, IMU; start_ns is set to now + lead
  double lead_s{0.5};                  ///< first frame this long after create() (service start-up)
  bool rangefinder{true};              ///< give the companion a simulated rangefinder
  rangefinder::SimRangeOptions range;  ///< its noise and limits
  /// Mount of a second simulated camera (hybrid), same intrinsics and trajectory; none if unset.
  std::optional<Iso3> secondary_T_body_cam;
  /// Board the calibration wizard's captures show (the session's default target).
  calibration::AprilGrid calibration_board;
  /// Camera distance from that board [m]; the sweep scales with it.
  double calibration_board_distance_m{1.0};
};

/// A forward-looking mount for the simulator's second camera: optical axis along body +x, image
/// right = body −y, image down = body −z.
Iso3 forward_T_body_cam();

/// Ground truth shared by the simulated sensors and the simulated FC.
class SimWorld {
 public:
  /// Builds the truth simulator; frames start lead_s after now on `clock`.
  static Result<std::unique_ptr<SimWorld>> create(SimWorldOptions options,
                                                  const Clock& clock = MonotonicClock::instance());
  ~SimWorld();
  SimWorld(const SimWorld&) = delete;
  SimWorld& operator=(const SimWorld&) = delete;
  /// A sources factory for ServiceOptions (call once: one camera, one rangefinder).
  SourcesFactory sources_factory();
  /// The rangefinder twin (after the factory ran; null if none), e.g. to unplug it.
  [[nodiscard]] rangefinder::SimRangeSensor* rangefinder() const { return range_; }
  /// Truth at local monotonic t_ns (clamped to the run).
  [[nodiscard]] sim::GroundTruth truth_at(int64_t t_ns) const;
  /// The effective simulator options (start_ns filled in).
  [[nodiscard]] const sim::SimOptions& sim_options() const { return options_.sim; }
  /// Last timestamp of the run.
  [[nodiscard]] int64_t end_ns() const;
  /// The simulated camera's exact calibration as a camchain would carry it.
  [[nodiscard]] CameraCalibration calibration() const;
  /// The second camera's (nullopt without secondary_T_body_cam).
  [[nodiscard]] std::optional<CameraCalibration> secondary_calibration() const;
  /// What the primary camera sees of a calibration board held in front of it, a new view per
  /// call along a sweep (tilts, corners), stamped now: the wizard's captures on the simulator.
  Result<Frame> calibration_view();

 private:
  SimWorld(SimWorldOptions options, const Clock& clock);
  SimWorldOptions options_;
  const Clock& clock_;
  mutable std::mutex mutex_;
  std::optional<sim::Simulator> truth_;
  rangefinder::SimRangeSensor* range_{nullptr};
  std::mutex board_mutex_;  // calibration_view runs on HTTP threads
  std::unique_ptr<calibration::testing::BoardViewRenderer> board_;
  std::unique_ptr<calibration::testing::BoardSweepTrajectory> board_sweep_;
  int board_views_{0};
};

/// A simulated FC listening on udpin://127.0.0.1:PORT, stepped on its own thread.
class SimFcRig {
 public:
  /// Binds a free loopback port and starts stepping the FC at ~200 Hz.
  static Result<std::unique_ptr<SimFcRig>> start(const mavlink::SimFcOptions& options,
                                                 const SimWorld& world,
                                                 const Clock& clock = MonotonicClock::instance());
  ~SimFcRig();
  SimFcRig(const SimFcRig&) = delete;
  SimFcRig& operator=(const SimFcRig&) = delete;
  /// The URL the companion uses (udp://127.0.0.1:PORT).
  [[nodiscard]] std::string companion_url() const;
  /// The FC model (what it received).
  [[nodiscard]] const mavlink::SimFc& fc() const { return *fc_; }
  /// The FC model, to inject faults (e.g. its rangefinder going silent).
  [[nodiscard]] mavlink::SimFc& fc() { return *fc_; }
  /// The FC's clock offset (fc = local + offset).
  [[nodiscard]] int64_t clock_offset_ns() const { return fc_->clock_offset_ns(); }
  /// Stops the stepping thread and closes the link; idempotent.
  void stop();

 private:
  SimFcRig() = default;
  const Clock* clock_{nullptr};
  uint16_t port_{0};
  int64_t offset_ns_{0};
  std::unique_ptr<mavlink::Link> link_;
  std::unique_ptr<mavlink::SimFc> fc_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// Maps a MAVLink firmware to the FC model's (same names).
Result<mavlink::Firmware> parse_sim_firmware(const std::string& name);

/// `vision-nav sim` / `serve-sim`: the real service on the simulator.
struct SimServiceRunOptions {
  SimWorldOptions world;           ///< trajectory, camera, sensors, duration
  Config config;                   ///< mode, firmware, estimator settings (link/camera set here)
  std::string mavlink_url;         ///< external autopilot or GCS instead of the simulated FC
  std::string mirror_url;          ///< copy of every frame sent to the autopilot ("" = none)
  int http_port{8080};             ///< API port (0 = any free one)
  std::string http_token;          ///< bearer token for mutating calls ("" = refused)
  std::string web_root;            ///< dashboard files served at / ("" = none)
  std::filesystem::path data_dir;  ///< calibration and state (default: a temp dir)
  double status_interval_s{1.0};   ///< how often the status callback runs [s]
  bool sd_notify{false};           ///< READY/WATCHDOG to systemd when NOTIFY_SOCKET is set
  std::filesystem::path health_socket;  ///< JSON-lines health stream ("" = off)
  /// Autopilot in the loop: render along the pose the autopilot at mavlink_url reports (SITL)
  /// instead of the built-in trajectory; the run lasts world.sim.duration_s.
  bool truth_from_fc{false};
};

/// Callbacks of a simulator service run (on the caller's thread).
struct SimServiceCallbacks {
  /// Once, after the service started: the API URL and the autopilot link URL.
  std::function<void(const std::string& api_url, const std::string& link_url)> started;
  /// Every status_interval_s: live figures (velocity error against truth).
  std::function<void(const SimStatus&)> status;
};

/// Runs the service on the simulator until the flight ends or SIGINT/SIGTERM, scoring every
/// flow output against ground truth (as the in-process `run_sim` does).
Result<SimSummary> run_sim_service(const SimServiceRunOptions& options,
                                   const SimServiceCallbacks& callbacks = {});

}  // namespace vn::app
