#include "vision-nav-vio/engine_ipc.hpp"

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace vn::vio_engine {

namespace {

std::string_view format_name(shim::PixelFormat f) {
  switch (f) {
    case shim::PixelFormat::kGray8:
      return "gray8";
    case shim::PixelFormat::kNv12:
      return "nv12";
    case shim::PixelFormat::kRgb8:
      return "rgb8";
  }
  return "unknown";
}

}  // namespace

Result<CameraCalibration> calibration_from_config(const shim::Config& config) {
  const shim::Intrinsics& in = config.intrinsics;
  CameraCalibration c;
  if (in.model == "radtan") {
    c.model = DistortionModel::kRadtan;
  } else if (in.model == "equidistant") {
    c.model = DistortionModel::kEquidistant;
  } else if (in.model == "none") {
    c.model = DistortionModel::kNone;
  } else {
    return fail(ErrorCode::kInvalidArgument,
                "config.intrinsics.model: '{}' is not radtan, equidistant or none", in.model);
  }
  if (in.width == 0 || in.height == 0 || in.width > 8192 || in.height > 8192) {
    return fail(ErrorCode::kInvalidArgument,
                "config.intrinsics.width/height: {}x{} is not an image size", in.width, in.height);
  }
  if (!(in.fx > 0.0) || !(in.fy > 0.0) || !std::isfinite(in.fx) || !std::isfinite(in.fy) ||
      !std::isfinite(in.cx) || !std::isfinite(in.cy)) {
    return fail(ErrorCode::kInvalidArgument,
                "config.intrinsics: fx {} fy {} must be positive and cx {} cy {} finite", in.fx,
                in.fy, in.cx, in.cy);
  }
  const std::size_t n = in.distortion_coeffs.size();
  if (c.model == DistortionModel::kNone ? n != 0 && n != 4 : n != 4) {
    return fail(ErrorCode::kInvalidArgument,
                "config.intrinsics.distortion_coeffs: {} needs 4 coefficients, got {}", in.model,
                n);
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(in.distortion_coeffs[i])) {
      return fail(ErrorCode::kInvalidArgument,
                  "config.intrinsics.distortion_coeffs[{}]: not finite", i);
    }
    if (c.model != DistortionModel::kNone) c.distortion[i] = in.distortion_coeffs[i];
  }
  c.width = static_cast<int>(in.width);
  c.height = static_cast<int>(in.height);
  c.fx = in.fx;
  c.fy = in.fy;
  c.cx = in.cx;
  c.cy = in.cy;

  Mat4 T_cam_imu;
  for (int r = 0; r < 4; ++r) {
    for (int col = 0; col < 4; ++col) {
      const double v = config.T_cam_imu[static_cast<std::size_t>(r * 4 + col)];
      if (!std::isfinite(v)) {
        return fail(ErrorCode::kInvalidArgument, "config.T_cam_imu[{}]: not finite", r * 4 + col);
      }
      T_cam_imu(r, col) = v;
    }
  }
  if ((T_cam_imu.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9) {
    return fail(ErrorCode::kInvalidArgument, "config.T_cam_imu: last row must be 0 0 0 1");
  }
  const Mat3 R = T_cam_imu.topLeftCorner<3, 3>();
  const double orthonormal_error = (R * R.transpose() - Mat3::Identity()).norm();
  if (orthonormal_error > 1e-6 || R.determinant() < 0.0) {
    return fail(ErrorCode::kInvalidArgument,
                "config.T_cam_imu: rotation is not orthonormal with det +1 (|RRᵀ−I| = {:.2e})",
                orthonormal_error);
  }
  Iso3 T = Iso3::Identity();
  T.linear() = R;
  T.translation() = T_cam_imu.topRightCorner<3, 1>();
  c.T_body_cam = T.inverse();
  if (!std::isfinite(config.timeshift_cam_imu_s) || std::abs(config.timeshift_cam_imu_s) > 1.0) {
    return fail(ErrorCode::kInvalidArgument,
                "config.timeshift_cam_imu_s: {} s is not a plausible camera-IMU offset",
                config.timeshift_cam_imu_s);
  }
  c.timeshift_cam_imu_s = config.timeshift_cam_imu_s;
  c.placeholder = false;
  return c;
}

Result<cv::Mat> gray_from_ring(const shim::RingFrameInfo& info,
                               const std::vector<uint8_t>& pixels) {
  const auto w = static_cast<std::size_t>(info.width);
  const auto h = static_cast<std::size_t>(info.height);
  const std::size_t stride = info.stride;
  const std::size_t bytes_per_px = info.format == shim::PixelFormat::kRgb8 ? 3 : 1;
  // NV12 carries a half-height chroma plane after the luma rows; only luma is used.
  const std::size_t rows = info.format == shim::PixelFormat::kNv12 ? h + (h + 1) / 2 : h;
  if (w == 0 || h == 0 || stride < w * bytes_per_px || pixels.size() < stride * (rows - 1) + w) {
    return fail(ErrorCode::kInvalidArgument,
                "frame {}: {}x{} {} with stride {} does not fit {} payload bytes", info.seq,
                info.width, info.height, format_name(info.format), info.stride, pixels.size());
  }
  // const_cast: cv::Mat has no const view; the header is only read from.
  const cv::Mat view(
      static_cast<int>(h), static_cast<int>(w), bytes_per_px == 3 ? CV_8UC3 : CV_8UC1,
      const_cast<uint8_t*>(pixels.data()),  // NOLINT(cppcoreguidelines-pro-type-const-cast)
      stride);
  cv::Mat gray;
  if (info.format == shim::PixelFormat::kRgb8) {
    cv::cvtColor(view, gray, cv::COLOR_RGB2GRAY);
  } else {
    gray = view.clone();
  }
  return gray;
}

shim::Pose pose_from_estimate(const vio::VioEstimate& e) {
  shim::Pose p;
  p.ts_us = e.t_ns / kNsPerUs;
  const Vec3 t = e.T_world_body.translation();
  p.position = {t.x(), t.y(), t.z()};
  const Quat q(e.T_world_body.linear());
  const Quat qn = q.normalized();
  p.orientation_quat = {qn.w(), qn.x(), qn.y(), qn.z()};
  p.velocity = {e.v_world_m_s.x(), e.v_world_m_s.y(), e.v_world_m_s.z()};
  std::size_t k = 0;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) p.covariance[k++] = e.pose_covariance(r, c);
  }
  std::array<double, 6> vc{};
  k = 0;
  for (int r = 0; r < 3; ++r) {
    for (int c = r; c < 3; ++c) vc[k++] = e.velocity_covariance(r, c);
  }
  p.velocity_covariance = vc;
  p.feature_count = static_cast<uint32_t>(std::max(0, e.feature_count));
  p.reset_counter = static_cast<uint32_t>(std::max(0, e.reset_counter));
  p.state = std::string(to_string(e.state));
  return p;
}

shim::Pose init_pose(int64_t t_ns, int reset_counter) {
  shim::Pose p;
  p.ts_us = t_ns / kNsPerUs;
  p.covariance = {};
  // Diagonal of the upper triangle: 0, 6, 11, 15, 18, 20.
  for (const std::size_t i : {0U, 6U, 11U, 15U, 18U, 20U}) p.covariance[i] = 1e6;
  p.velocity_covariance = std::array<double, 6>{1e6, 0.0, 0.0, 1e6, 0.0, 1e6};
  p.reset_counter = static_cast<uint32_t>(std::max(0, reset_counter));
  p.state = "init";
  return p;
}

Result<std::unique_ptr<Worker>> Worker::start(const vio::VioOptions& options,
                                              const CameraCalibration& camera,
                                              const WorkerOptions& worker) {
  auto engine = vio::VioEngine::create(options, camera);
  if (!engine) return tl::unexpected(engine.error());
  std::unique_ptr<Worker> w(new Worker(std::move(*engine), worker));
  w->thread_ = std::thread([raw = w.get()] { raw->run(); });
  return w;
}

Worker::~Worker() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Worker::push_imu(const ImuSample& sample) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    queue_.emplace_back(sample);
  }
  wake_.notify_one();
}

void Worker::push_frame(Frame frame) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (pending_frames_ >= std::max<std::size_t>(1, options_.max_pending_frames)) {
      // Behind real time: drop the oldest queued frame (its IMU stays; the filter needs all).
      for (auto it = queue_.begin(); it != queue_.end(); ++it) {
        if (std::holds_alternative<Frame>(*it)) {
          queue_.erase(it);
          --pending_frames_;
          ++dropped_;
          break;
        }
      }
    }
    queue_.emplace_back(std::move(frame));
    ++pending_frames_;
  }
  wake_.notify_one();
}

std::vector<shim::Pose> Worker::drain_poses() {
  const std::lock_guard<std::mutex> lock(mutex_);
  std::vector<shim::Pose> out;
  out.swap(poses_);
  return out;
}

uint64_t Worker::dropped_frames() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

uint64_t Worker::processed_frames() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return processed_;
}

void Worker::wait_idle() {
  std::unique_lock<std::mutex> lock(mutex_);
  idle_.wait(lock, [this] { return (queue_.empty() && !busy_) || stop_; });
}

void Worker::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    wake_.wait(lock, [this] { return stop_ || !queue_.empty(); });
    if (stop_) return;
    WorkItem item = std::move(queue_.front());
    queue_.pop_front();
    const bool is_frame = std::holds_alternative<Frame>(item);
    if (is_frame) --pending_frames_;
    busy_ = true;
    lock.unlock();
    std::optional<shim::Pose> pose;
    if (const auto* imu = std::get_if<ImuSample>(&item)) {
      engine_.add_imu(*imu);
    } else {
      const Frame& frame = std::get<Frame>(item);
      const auto estimate = engine_.add_frame(frame);
      if (estimate) {
        pose = pose_from_estimate(*estimate);
      } else {
        // No estimate yet (initialising, or a frame out of order): say so at the frame rate.
        // Stamped on the IMU clock like the estimates (t_imu = t_cam + shift, Kalibr).
        pose = init_pose(engine_.imu_time_ns(frame.t_exposure_ns), engine_.reset_counter());
      }
    }
    lock.lock();
    busy_ = false;
    if (is_frame) ++processed_;
    if (pose) poses_.push_back(std::move(*pose));
    if (queue_.empty()) idle_.notify_all();
  }
}

}  // namespace vn::vio_engine
