#include "calibration/testing/board_view.hpp"

#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

namespace vn::calibration::testing {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

float sample_bilinear(const cv::Mat& img, double u, double v, float outside) {
  // u, v in pixel-centre coordinates.
  if (u < 0.0 || v < 0.0 || u > img.cols - 1.0 || v > img.rows - 1.0) return outside;
  const int x0 = static_cast<int>(u);
  const int y0 = static_cast<int>(v);
  const int x1 = std::min(x0 + 1, img.cols - 1);
  const int y1 = std::min(y0 + 1, img.rows - 1);
  const auto fx = static_cast<float>(u - x0);
  const auto fy = static_cast<float>(v - y0);
  const uint8_t* r0 = img.ptr<uint8_t>(y0);
  const uint8_t* r1 = img.ptr<uint8_t>(y1);
  const float top = static_cast<float>(r0[x0]) * (1.0f - fx) + static_cast<float>(r0[x1]) * fx;
  const float bot = static_cast<float>(r1[x0]) * (1.0f - fx) + static_cast<float>(r1[x1]) * fx;
  return top * (1.0f - fy) + bot * fy;
}

}  // namespace

BoardViewRenderer::BoardViewRenderer(const sim::CameraModel& camera, BoardRaster board,
                                     const BoardViewOptions& options)
    : camera_(camera), board_(std::move(board)), opt_(options) {
  const auto& k = camera_.intrinsics();
  const int s = std::max(1, opt_.supersample);
  // The camera model's undistortion at pixel corners, bilinearly interpolated inside each pixel
  // (the map is smooth: the interpolation error is ~1e-4 px, far below the detector's noise).
  const int cw = k.width + 1;
  const int ch = k.height + 1;
  std::vector<Vec3> corner(static_cast<size_t>(cw * ch));
  for (int v = 0; v < ch; ++v) {
    for (int u = 0; u < cw; ++u) {
      const auto ray = camera_.unproject(Vec2(u - 0.5, v - 0.5));
      corner[static_cast<size_t>(v * cw + u)] = ray ? *ray : Vec3(0.0, 0.0, 0.0);
    }
  }
  rays_.reserve(static_cast<size_t>(k.width * k.height * s * s));
  for (int v = 0; v < k.height; ++v) {
    for (int u = 0; u < k.width; ++u) {
      const Vec3& c00 = corner[static_cast<size_t>(v * cw + u)];
      const Vec3& c10 = corner[static_cast<size_t>(v * cw + u + 1)];
      const Vec3& c01 = corner[static_cast<size_t>((v + 1) * cw + u)];
      const Vec3& c11 = corner[static_cast<size_t>((v + 1) * cw + u + 1)];
      const bool valid = c00.z() > 0 && c10.z() > 0 && c01.z() > 0 && c11.z() > 0;
      for (int j = 0; j < s; ++j) {
        for (int i = 0; i < s; ++i) {
          const double a = (i + 0.5) / s;
          const double b = (j + 0.5) / s;
          rays_.push_back(valid ? Vec3((1 - a) * (1 - b) * c00 + a * (1 - b) * c10 +
                                       (1 - a) * b * c01 + a * b * c11)
                                : Vec3(0.0, 0.0, 0.0));
        }
      }
    }
  }
}

cv::Mat BoardViewRenderer::render(const std::vector<Iso3>& poses, sim::Rng& rng) const {
  const auto& k = camera_.intrinsics();
  const int s = std::max(1, opt_.supersample);
  const size_t per_px = static_cast<size_t>(s * s);
  cv::Mat acc(k.height, k.width, CV_32F, cv::Scalar(0.0));
  const auto outside = static_cast<float>(-1.0);
  const double scale = (opt_.white_level - opt_.black_level) / 255.0;
  const float weight = 1.0f / static_cast<float>(per_px * poses.size());
  for (const Iso3& T : poses) {
    const Mat3 r = T.linear();
    const double ox = T.translation().x();
    const double oy = T.translation().y();
    const double oz = T.translation().z();
    for (int v = 0; v < k.height; ++v) {
      auto* row = acc.ptr<float>(v);
      for (int u = 0; u < k.width; ++u) {
        const size_t base =
            (static_cast<size_t>(v) * static_cast<size_t>(k.width) + static_cast<size_t>(u)) *
            per_px;
        float sum = 0.0f;
        for (size_t q = 0; q < per_px; ++q) {
          const double* ray = rays_[base + q].data();
          double value = opt_.background;
          if (ray[2] > 0.0) {
            // Plain arithmetic: this loop runs ~10⁷ times per frame.
            const double dx = r(0, 0) * ray[0] + r(0, 1) * ray[1] + r(0, 2) * ray[2];
            const double dy = r(1, 0) * ray[0] + r(1, 1) * ray[1] + r(1, 2) * ray[2];
            const double dz = r(2, 0) * ray[0] + r(2, 1) * ray[1] + r(2, 2) * ray[2];
            if (dz * oz < 0.0) {
              const double lambda = -oz / dz;
              const double bu = board_.origin_u_px + (ox + lambda * dx) * board_.px_per_m;
              const double bv = board_.origin_v_px - (oy + lambda * dy) * board_.px_per_m;
              const float b = sample_bilinear(board_.image, bu, bv, outside);
              if (b >= 0.0f) value = opt_.black_level + scale * static_cast<double>(b);
            }
          }
          sum += static_cast<float>(value);
        }
        row[u] += sum * weight;
      }
    }
  }
  if (opt_.blur_sigma_px > 0.0) {
    cv::GaussianBlur(acc, acc, cv::Size(0, 0), opt_.blur_sigma_px);
  }
  if (opt_.noise_std > 0.0) {
    for (int v = 0; v < acc.rows; ++v) {
      auto* row = acc.ptr<float>(v);
      for (int u = 0; u < acc.cols; ++u)
        row[u] += static_cast<float>(opt_.noise_std * rng.normal());
    }
  }
  cv::Mat out;
  acc.convertTo(out, CV_8U);  // saturating, rounds
  return out;
}

BoardSweepTrajectory::BoardSweepTrajectory(const AprilGrid& grid, const SweepOptions& options,
                                           const Iso3& T_body_cam, uint64_t seed)
    : centre_(grid.width_m() / 2.0, grid.height_m() / 2.0, 0.0),
      opt_(options),
      T_body_cam_(T_body_cam),
      T_cam_body_(T_body_cam.inverse(Eigen::Isometry)) {
  sim::Rng rng(sim::stream_seed(seed, 71));
  for (size_t i = 0; i < phase_.size(); ++i) {
    phase_[i] = rng.uniform(0.0, 2.0 * std::numbers::pi);
    // Incommensurate multiples of the base frequency so views do not repeat.
    freq_[i] = opt_.base_hz * rng.uniform(0.7, 1.6);
  }
}

Iso3 BoardSweepTrajectory::cam_pose(double t) const {
  const auto w = [&](size_t i) {
    return std::sin(2.0 * std::numbers::pi * freq_[i] * t + phase_[i]);
  };
  const Vec3 p = centre_ + Vec3(opt_.lateral_m * w(0), 0.8 * opt_.lateral_m * w(1),
                                opt_.distance_m + opt_.depth_m * w(2));
  // Look at a point that wanders over the board, so the board slides into the image corners.
  const Vec3 target = centre_ + Vec3(0.4 * opt_.lateral_m * w(3), 0.4 * opt_.lateral_m * w(4), 0.0);
  const Vec3 z = (target - p).normalized();
  const Vec3 x = Vec3(0.0, -1.0, 0.0).cross(z).normalized();
  const Vec3 y = z.cross(x);
  Mat3 look;
  look.col(0) = x;
  look.col(1) = y;
  look.col(2) = z;
  const Mat3 wobble = exp_so3(
      Vec3(opt_.look_deg * kDeg * w(5), opt_.look_deg * kDeg * w(6), opt_.roll_deg * kDeg * w(7)));
  Iso3 T = Iso3::Identity();
  T.linear() = look * wobble;
  T.translation() = p;
  return T;
}

Iso3 BoardSweepTrajectory::camera_pose(double t) const {
  return cam_pose(t);
}

sim::Pva BoardSweepTrajectory::pva(double t) const {
  // Body position by central differences of the (smooth, analytic) camera motion.
  constexpr double kH = 1e-3;
  const auto pos = [&](double tt) -> Vec3 { return (cam_pose(tt) * T_cam_body_).translation(); };
  sim::Pva out;
  out.p = pos(t);
  out.v = (pos(t + kH) - pos(t - kH)) / (2.0 * kH);
  out.a = (pos(t + kH) - 2.0 * out.p + pos(t - kH)) / (kH * kH);
  return out;
}

Mat3 BoardSweepTrajectory::rotation(double t) const {
  return cam_pose(t).linear() * T_cam_body_.linear();
}

Result<Session> simulate_session(const SessionOptions& o, uint64_t seed) {
  if (auto st = sim::validate(o.camera, "camera"); !st) return tl::unexpected(st.error());
  if (auto st = validate(o.grid); !st) return tl::unexpected(st.error());
  if (o.frames < 2 || !(o.frame_interval_s > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "session: need >= 2 frames and a positive interval");
  }
  sim::Rng rng(sim::stream_seed(seed, 72));
  Session s;
  s.camera = o.camera;
  s.timeshift_cam_imu_s = o.timeshift_cam_imu_s;
  // A random mount: the camera rotated arbitrarily w.r.t. the IMU, a few cm away.
  const Vec3 axis = Vec3(rng.normal(), rng.normal(), rng.normal()).normalized();
  s.T_body_cam = Iso3::Identity();
  s.T_body_cam.linear() = exp_so3(axis * rng.uniform(0.3, 3.0));
  s.T_body_cam.translation() = Vec3(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.02);
  const BoardSweepTrajectory traj(o.grid, o.sweep, s.T_body_cam, seed);

  std::unique_ptr<BoardViewRenderer> renderer;
  if (o.render_images) {
    auto raster = rasterize_board(o.grid, o.px_per_bit, 4);
    if (!raster) return tl::unexpected(raster.error());
    renderer =
        std::make_unique<BoardViewRenderer>(sim::CameraModel(o.camera), std::move(*raster), o.view);
  }
  constexpr int64_t kEpoch = 1'000'000'000'000;  // IMU clock origin [ns], arbitrary
  const double t_start = 0.5;                    // τ of the first frame [s]
  for (int i = 0; i < o.frames; ++i) {
    const double tau =
        t_start + i * o.frame_interval_s + rng.uniform(-o.frame_jitter_s, o.frame_jitter_s);
    s.t_cam_ns.push_back(kEpoch +
                         static_cast<int64_t>(std::llround((tau - o.timeshift_cam_imu_s) * 1e9)));
    s.T_cam_board.push_back(traj.camera_pose(tau).inverse(Eigen::Isometry));
    if (renderer) {
      std::vector<Iso3> poses;
      const int m = std::max(1, o.view.motion_blur_samples);
      for (int j = 0; j < m; ++j) {
        const double dt = m == 1 ? 0.0 : o.view.exposure_s * ((j + 0.5) / m - 0.5);
        poses.push_back(traj.camera_pose(tau + dt));
      }
      s.images.push_back(renderer->render(poses, rng));
    }
  }
  sim::ImuModel imu(o.imu_noise, o.imu_rate_hz, sim::stream_seed(seed, 73));
  const double t0 = t_start - o.imu_margin_s;
  const double t1 = t_start + (o.frames - 1) * o.frame_interval_s + o.imu_margin_s;
  const double dt = 1.0 / o.imu_rate_hz;
  for (double tau = std::max(0.0, t0); tau <= t1; tau += dt) {
    const int64_t t_ns = kEpoch + static_cast<int64_t>(std::llround(tau * 1e9));
    s.imu.push_back(imu.measure(t_ns, traj.omega_body(tau), traj.specific_force_body(tau)));
  }
  return s;
}

}  // namespace vn::calibration::testing
