#pragma once
// The built-in engine's side of IPC v1 (DESIGN §10): config → calibration, frame ring → image,
// estimate → pose, and the worker thread that runs VioEngine so the I/O loop keeps answering
// (alive beacons) while a frame is being processed.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <opencv2/core.hpp>
#include <optional>
#include <thread>
#include <variant>
#include <vector>

#include "core/camera.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "shim/frame_ring.hpp"
#include "shim/ipc.hpp"
#include "vio/engine.hpp"

namespace vn::vio_engine {

/// Camera calibration from a config message: intrinsics, distortion, T_body_cam = T_cam_imu⁻¹
/// (Kalibr), time shift. Refuses unknown models, non-positive intrinsics, a T_cam_imu whose
/// rotation is not orthonormal or whose last row is not 0 0 0 1; the error names the field.
Result<CameraCalibration> calibration_from_config(const shim::Config& config);

/// 8-bit gray image of a ring frame (GRAY8 as is, NV12's Y plane, RGB8 converted); the pixels
/// are copied so the buffer may be reused. Refuses sizes the payload cannot hold.
Result<cv::Mat> gray_from_ring(const shim::RingFrameInfo& info, const std::vector<uint8_t>& pixels);

/// IPC pose of an estimate: position, quaternion w x y z, velocity (world), covariance as the
/// row-major upper triangle of the 6×6 [x y z roll pitch yaw] pose covariance, upper triangle of
/// the velocity covariance, feature count, the engine's own reset count and state; ts_us is the
/// estimate's IMU-clock time.
shim::Pose pose_from_estimate(const vio::VioEstimate& estimate);

/// Pose answering a frame the engine has no estimate for yet: state "init", identity, zero
/// velocity and huge covariance so nothing can mistake it for a fix; ts_us from t_ns.
shim::Pose init_pose(int64_t t_ns, int reset_counter);

/// Work for the engine thread, in arrival order.
using WorkItem = std::variant<ImuSample, Frame>;

/// Options of the Worker.
struct WorkerOptions {
  std::size_t max_pending_frames{2};  ///< older frames are dropped beyond this (stay real time)
};

/// Runs a VioEngine on its own thread: IMU and frames go in, poses come out.
class Worker {
 public:
  /// Starts the thread with an engine built from `options` and `camera`.
  static Result<std::unique_ptr<Worker>> start(const vio::VioOptions& options,
                                               const CameraCalibration& camera,
                                               const WorkerOptions& worker = {});
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;
  /// Stops and joins the thread (pending work is discarded).
  ~Worker();

  /// Queues an IMU sample (never dropped).
  void push_imu(const ImuSample& sample);
  /// Queues a frame; drops the oldest queued frame when too many are pending.
  void push_frame(Frame frame);
  /// Poses produced since the last call, oldest first.
  std::vector<shim::Pose> drain_poses();
  /// Frames dropped because the engine fell behind.
  [[nodiscard]] uint64_t dropped_frames() const;
  /// Frames processed.
  [[nodiscard]] uint64_t processed_frames() const;
  /// Blocks until every queued item has been processed (tests).
  void wait_idle();

 private:
  Worker(vio::VioEngine engine, const WorkerOptions& options)
      : engine_(std::move(engine)), options_(options) {}
  void run();

  vio::VioEngine engine_;
  WorkerOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  std::deque<WorkItem> queue_;
  std::vector<shim::Pose> poses_;
  std::size_t pending_frames_{0};
  uint64_t dropped_{0};
  uint64_t processed_{0};
  bool busy_{false};
  bool stop_{false};
  std::thread thread_;
};

}  // namespace vn::vio_engine
