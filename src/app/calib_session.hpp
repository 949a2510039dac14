#pragma once
// The dashboard's calibration wizard on the service side (issue 9 item 2, DESIGN §7, §11): the
// operator shows a board to the drone's own camera, captures frames one at a time, sees the tag
// detections and the image coverage with guidance, solves with the real calibration runner on
// a background thread, and applies the result. No I/O here: frames come in, JSON goes out, and
// the caller persists the camchain this produces.

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "calibration/aprilgrid.hpp"
#include "calibration/detector.hpp"
#include "calibration/intrinsics.hpp"
#include "calibration/runner.hpp"
#include "core/camera.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::app {

/// Settings of a wizard session.
struct CalibSessionOptions {
  calibration::AprilGrid grid;                ///< board shown when the start body names none
  calibration::DetectorOptions detector;      ///< tag detection (min_tags: frame accepted)
  calibration::IntrinsicsOptions intrinsics;  ///< solve (min_frames, tilt thresholds)
  int coverage_cols{8};                       ///< coverage grid across the image (display)
  int coverage_rows{6};                       ///< coverage grid down the image
  int max_frames{40};                         ///< captures kept: each holds a full gray image
};

/// Where a session is.
enum class CalibSessionState {
  kIdle,       ///< no session (never started, cancelled or applied)
  kCapturing,  ///< started; frames can be captured
  kSolving,    ///< the runner works on the captured frames
  kSolved,     ///< a result waits to be applied
  kFailed,     ///< the solve failed (reason kept); capture more and solve again
};
/// Wire name ("idle", "capturing", "solving", "solved", "failed").
std::string_view to_string(CalibSessionState s);

/// The board of a session-start body: {} (or empty) = the default, or {"target": {tagCols,
/// tagRows, tagSize, tagSpacing, tagBorderBits?}}; errors name the field.
Result<std::optional<calibration::AprilGrid>> parse_session_start(const std::string& body);

/// One session at a time; every method is thread-safe (HTTP threads, the solve thread).
class CalibrationSession {
 public:
  /// Progress of the solve: stage, percent 0–100, detail (from the runner).
  using ProgressFn = calibration::ProgressFn;
  /// Called once on the solve thread when it ends: the state JSON after the solve.
  using DoneFn = std::function<void(const nlohmann::json& state)>;

  explicit CalibrationSession(const CalibSessionOptions& options = {});
  ~CalibrationSession();
  CalibrationSession(const CalibrationSession&) = delete;
  CalibrationSession& operator=(const CalibrationSession&) = delete;

  /// Starts a new session (drops the previous frames). `grid` overrides the default board;
  /// `current` is the calibration in use (guidance's tilt estimate, extrinsics kept on apply).
  /// Refused while a solve runs.
  Result<nlohmann::json> start(const std::optional<calibration::AprilGrid>& grid,
                               const CameraCalibration& current);
  /// Adds one frame: its detections {index, tNs, tags: [{id, corners[[u,v]x4]}], accepted,
  /// reason, tiltDeg} plus the session state. Refused outside capturing/solved/failed, for a
  /// non-gray or differently sized frame, and past max_frames.
  Result<nlohmann::json> capture(const Frame& frame);
  /// {state, frames, acceptedFrames, minFrames, grid{cols, rows, cells[]}, coveredFraction,
  /// tiltedFrames, guidance[], progress{stage, percent, detail}, result|null, error|null}.
  [[nodiscard]] nlohmann::json state() const;
  /// Starts the runner on a background thread; refused with the reason when fewer than
  /// min_frames captured frames show the board, or when no session is open.
  Status solve(ProgressFn progress, DoneFn done);
  /// The solved intrinsics as a camchain (T_cam_imu and time offset of the calibration in use
  /// kept: stills captured on demand cannot observe them). Refused unless solved.
  [[nodiscard]] Result<std::string> camchain_for_apply() const;
  /// Ends the session after a successful apply.
  void mark_applied();
  /// Drops the session; a running solve finishes in the background and its result is dropped.
  Status cancel();
  /// The current state.
  [[nodiscard]] CalibSessionState current() const;
  /// Cancels and waits for a running solve (owner shutdown: its callbacks must not outlive it).
  void shutdown();

 private:
  struct Captured {
    int64_t t_ns{0};
    cv::Mat gray;
    int tags{0};
    bool accepted{false};
    double tilt_deg{-1.0};  // board tilt against the optical axis; < 0 unknown
  };
  nlohmann::json state_locked() const;
  int accepted_locked() const;  // captured frames that show the board
  int tilted_locked() const;    // accepted frames tilted past intrinsics.tilt_min_deg
  std::vector<std::string> guidance_locked(int accepted, int tilted) const;
  void close_locked();  // back to idle; a running solve's result will be dropped
  void join_solver();

  CalibSessionOptions opt_;
  mutable std::mutex mutex_;
  CalibSessionState state_{CalibSessionState::kIdle};
  uint64_t generation_{0};  // bumped by start/cancel: a stale solve's result is dropped
  calibration::AprilGrid grid_;
  CameraCalibration current_;
  std::unique_ptr<calibration::BoardDetector> detector_;  // guarded by mutex_
  std::vector<Captured> frames_;
  std::vector<int> cells_;  // corners seen per coverage cell, row-major
  nlohmann::json progress_;
  std::optional<calibration::CalibrationResult> result_;
  std::string error_;
  std::thread solver_;
};

}  // namespace vn::app
