#include "sim/simulator.hpp"

#include <cmath>
#include <opencv2/core.hpp>
#include <utility>

#include "core/time.hpp"
#include "sim/rng.hpp"

namespace vn::sim {
namespace {

constexpr uint64_t kStreamImu = 1;
constexpr uint64_t kStreamRange = 2;
constexpr uint64_t kStreamImage = 1000;

Status range_check(const char* field, double value, double lo, double hi, const char* unit) {
  if (!(std::isfinite(value) && value >= lo && value <= hi)) {
    return fail(ErrorCode::kOutOfRange, "{}: must be in [{}, {}] {}, got {}", field, lo, hi, unit,
                value);
  }
  return ok();
}

}  // namespace

Status validate(const SimOptions& o) {
  if (auto s = validate_trajectory_name(o.trajectory); !s) return s;
  if (auto s = range_check("duration_s", o.duration_s, 0.001, 86400.0, "s"); !s) return s;
  if (auto s = range_check("height_m", o.height_m, 0.3, 10.0, "m"); !s) return s;
  if (auto s = range_check("speed_m_s", o.speed_m_s, 0.0, 5.0, "m/s"); !s) return s;
  if (auto s = range_check("yaw_rate_rad_s", o.yaw_rate_rad_s, -4.0, 4.0, "rad/s"); !s) return s;
  if (auto s = range_check("camera_fps", o.camera_fps, 1.0, 240.0, "Hz"); !s) return s;
  if (auto s = range_check("imu_rate_hz", o.imu_rate_hz, 200.0, 1000.0, "Hz"); !s) return s;
  if (auto s = range_check("timeshift_cam_imu_s", o.timeshift_cam_imu_s, -0.5, 0.5, "s"); !s) {
    return s;
  }
  if (auto s = range_check("file_knot_dt_s", o.file_knot_dt_s, 0.001, 1.0, "s"); !s) return s;
  if (auto s = validate(o.camera, "camera"); !s) return s;
  const Mat3 r = o.T_body_cam.linear();
  if (!o.T_body_cam.matrix().allFinite() || (r.transpose() * r - Mat3::Identity()).norm() > 1e-6 ||
      r.determinant() < 0.0 || o.T_body_cam.translation().norm() > 1.0) {
    return fail(ErrorCode::kInvalidArgument,
                "T_body_cam: rotation must be proper orthonormal and |t| <= 1 m");
  }
  if (auto s = validate(o.imu, "imu"); !s) return s;
  if (auto s = validate(o.range, "range"); !s) return s;
  if (auto s = validate(o.scene, "scene"); !s) return s;
  if (auto s = range_check("render.image_noise_std", o.render.image_noise_std, 0.0, 50.0, ""); !s) {
    return s;
  }
  if (o.render.motion_blur_samples < 1 || o.render.motion_blur_samples > 32) {
    return fail(ErrorCode::kOutOfRange, "render.motion_blur_samples: must be in [1, 32], got {}",
                o.render.motion_blur_samples);
  }
  if (auto s = range_check("render.exposure_s", o.render.exposure_s, 0.0, 1.0 / o.camera_fps,
                           "s (at most one frame period)");
      !s) {
    return s;
  }
  if (o.render.sky_gray < 0 || o.render.sky_gray > 255) {
    return fail(ErrorCode::kOutOfRange, "render.sky_gray: must be in [0, 255], got {}",
                o.render.sky_gray);
  }
  if (o.start_ns < 0 || o.start_ns > 1'000'000 * kNsPerSec) {
    return fail(ErrorCode::kOutOfRange, "start_ns: must be in [0, 1e15], got {}", o.start_ns);
  }
  return ok();
}

struct Simulator::Impl {
  SimOptions opt;
  CameraModel camera;
  std::shared_ptr<const Trajectory> trajectory;
  std::shared_ptr<const Scene> scene;
  Renderer renderer;
  ImuModel imu;
  RangeModel range;
  int64_t end_ns{0};
  int64_t shift_ns{0};
  uint64_t next_frame{0};
  uint64_t next_imu{0};
  uint64_t next_range{0};

  Impl(const SimOptions& o, std::shared_ptr<const Trajectory> traj,
       std::shared_ptr<const Scene> scene_in)
      : opt(o),
        camera(o.camera),
        trajectory(std::move(traj)),
        scene(scene_in),
        renderer(camera, std::move(scene_in), o.render.sky_gray),
        imu(o.imu, o.imu_rate_hz, stream_seed(o.seed, kStreamImu)),
        range(o.range, stream_seed(o.seed, kStreamRange)),
        shift_ns(s_to_ns(o.timeshift_cam_imu_s)) {}

  [[nodiscard]] double tau(int64_t t_imu_ns) const { return ns_to_s(t_imu_ns - opt.start_ns); }
  [[nodiscard]] int64_t stamp(uint64_t k, double rate_hz) const {
    return opt.start_ns +
           static_cast<int64_t>(std::llround(static_cast<double>(k) * 1e9 / rate_hz));
  }
  [[nodiscard]] Iso3 T_world_cam(int64_t t_cam_ns) const {
    return trajectory->pose(tau(t_cam_ns + shift_ns)) * opt.T_body_cam;
  }
};

Simulator::Simulator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;
Simulator::~Simulator() = default;

Result<Simulator> Simulator::create(const SimOptions& options) {
  if (auto s = validate(options); !s) return tl::unexpected(s.error());
  TrajectoryParams params;
  params.height_m = options.height_m;
  params.speed_m_s = options.speed_m_s;
  params.yaw_rate_rad_s = options.yaw_rate_rad_s;
  params.knot_dt_s = options.file_knot_dt_s;
  params.file_attitude = options.file_attitude;
  params.seed = options.seed;
  std::shared_ptr<const Trajectory> traj;
  if (options.trajectory.rfind("file:", 0) == 0) {
    auto samples = load_pose_file(options.trajectory.substr(5));
    if (!samples) return tl::unexpected(samples.error());
    auto spline = make_spline_trajectory(*samples, params);
    if (!spline) return tl::unexpected(spline.error());
    traj = *spline;
  } else {
    auto builtin = make_builtin_trajectory(options.trajectory, params);
    if (!builtin) return tl::unexpected(builtin.error());
    traj = *builtin;
  }
  auto texture = load_ground_texture(options.texture);
  if (!texture) return tl::unexpected(texture.error());
  auto scene = Scene::create(options.scene, *texture);
  if (!scene) return tl::unexpected(scene.error());
  double duration = options.duration_s;
  // Keep every stream (frames are shifted by the time offset) inside the file's span.
  const double usable = traj->span_s() - std::abs(options.timeshift_cam_imu_s);
  if (duration > usable) duration = usable;
  if (!(duration > 0.0)) {
    return fail(ErrorCode::kInvalidArgument,
                "trajectory: span {:.3f} s is too short for timeshift_cam_imu_s {}", traj->span_s(),
                options.timeshift_cam_imu_s);
  }
  if ((*scene)->kind() != SceneKind::kGround) {
    // Frames look up to |shift| beyond the IMU span; 0.05 s steps move < 0.3 m at 5 m/s.
    const double t_end = duration + std::abs(options.timeshift_cam_imu_s);
    for (double t = -std::abs(options.timeshift_cam_imu_s); t <= t_end + 1e-9; t += 0.05) {
      const Iso3 body = traj->pose(t);
      if (auto s = (*scene)->check_inside(body.translation(), options.scene.trajectory_margin_m, t);
          !s) {
        return tl::unexpected(s.error());
      }
      if (auto s = (*scene)->check_inside((body * options.T_body_cam).translation(), 0.05, t); !s) {
        return fail(s.error().code, "{} (camera position)", s.error().message);
      }
    }
  }
  auto impl = std::make_unique<Impl>(options, traj, *scene);
  impl->end_ns = options.start_ns + s_to_ns(duration);
  return Simulator(std::move(impl));
}

std::optional<SimFrame> Simulator::next_frame() {
  Impl& m = *impl_;
  const uint64_t k = m.next_frame;
  const int64_t t_cam = frame_stamp_ns(k);
  if (t_cam > m.end_ns) return std::nullopt;
  ++m.next_frame;
  const RenderOptions& ro = m.opt.render;
  cv::Mat acc(m.opt.camera.height, m.opt.camera.width, CV_32F, cv::Scalar(0.0));
  if (ro.motion_blur_samples <= 1 || ro.exposure_s <= 0.0) {
    m.renderer.render_add(m.T_world_cam(t_cam), 1.0f, acc);
  } else {
    // Sub-frames centred on the stamp, so the truth at the stamp is the blur's centroid.
    const int n = ro.motion_blur_samples;
    for (int i = 0; i < n; ++i) {
      const double offset_s = ((i + 0.5) / n - 0.5) * ro.exposure_s;
      m.renderer.render_add(m.T_world_cam(t_cam + s_to_ns(offset_s)), 1.0f / static_cast<float>(n),
                            acc);
    }
  }
  if (ro.image_noise_std > 0.0) {
    cv::RNG rng(stream_seed(m.opt.seed, kStreamImage + k));
    cv::Mat noise(acc.size(), CV_32F);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, ro.image_noise_std);
    acc += noise;
  }
  SimFrame out;
  acc.convertTo(out.frame.gray, CV_8U);  // rounds and saturates
  out.frame.t_exposure_ns = t_cam;
  out.frame.seq = k;
  out.frame.camera_id = 0;
  out.truth = truth_at(t_cam + m.shift_ns);
  const int64_t t_prev =
      k > 0 ? frame_stamp_ns(k - 1) : t_cam - s_to_ns(1.0 / m.opt.camera_fps);  // virtual previous
  out.truth.true_flow_px = mean_true_flow(t_prev, t_cam);
  return out;
}

std::vector<ImuTruthSample> Simulator::imu_truth_until(int64_t t_ns) {
  Impl& m = *impl_;
  std::vector<ImuTruthSample> out;
  const int64_t limit = std::min(t_ns, m.end_ns);
  for (;;) {
    const int64_t t = m.stamp(m.next_imu, m.opt.imu_rate_hz);
    if (t > limit) break;
    ++m.next_imu;
    const double tau = m.tau(t);
    ImuTruthSample s;
    s.gyro_bias_rad_s = m.imu.gyro_bias();
    s.accel_bias_m_s2 = m.imu.accel_bias();
    s.sample =
        m.imu.measure(t, m.trajectory->omega_body(tau), m.trajectory->specific_force_body(tau));
    out.push_back(s);
  }
  return out;
}

std::vector<ImuSample> Simulator::imu_until(int64_t t_ns) {
  std::vector<ImuSample> out;
  for (const ImuTruthSample& s : imu_truth_until(t_ns)) out.push_back(s.sample);
  return out;
}

std::vector<RangeReading> Simulator::range_until(int64_t t_ns) {
  Impl& m = *impl_;
  std::vector<RangeReading> out;
  const int64_t limit = std::min(t_ns, m.end_ns);
  for (;;) {
    const int64_t t = m.stamp(m.next_range, m.opt.range.rate_hz);
    if (t > limit) break;
    ++m.next_range;
    const Iso3 pose = m.trajectory->pose(m.tau(t));
    out.push_back(m.range.measure(t, pose.translation(), pose.linear()));
  }
  return out;
}

GroundTruth Simulator::truth_at(int64_t t_ns) const {
  const Impl& m = *impl_;
  const double tau = m.tau(t_ns);
  const Pva s = m.trajectory->pva(tau);
  GroundTruth g;
  g.t_ns = t_ns;
  g.T_world_body = Iso3::Identity();
  g.T_world_body.linear() = m.trajectory->rotation(tau);
  g.T_world_body.translation() = s.p;
  g.v_world_m_s = s.v;
  g.accel_world_m_s2 = s.a;
  g.omega_body_rad_s = m.trajectory->omega_body(tau);
  g.height_m = s.p.z();
  return g;
}

int64_t Simulator::frame_stamp_ns(uint64_t k) const {
  return impl_->stamp(k, impl_->opt.camera_fps);
}

Iso3 Simulator::T_world_cam_at(int64_t t_cam_ns) const {
  return impl_->T_world_cam(t_cam_ns);
}

std::optional<Vec3> Simulator::ground_point(const Vec2& px, int64_t t_cam_ns) const {
  const auto ray_cam = impl_->camera.unproject(px);
  if (!ray_cam) return std::nullopt;
  const Iso3 T = T_world_cam_at(t_cam_ns);
  const Vec3 d = T.linear() * *ray_cam;
  const Vec3 c = T.translation();
  if (!(d.z() < -1e-9) || !(c.z() > 0.0)) return std::nullopt;
  return Vec3(c + (-c.z() / d.z()) * d);
}

std::optional<Vec2> Simulator::true_flow_at(const Vec2& px, int64_t t_cam_from_ns,
                                            int64_t t_cam_to_ns) const {
  const auto p_world = ground_point(px, t_cam_from_ns);
  if (!p_world) return std::nullopt;
  const Vec3 p_cam = T_world_cam_at(t_cam_to_ns).inverse() * *p_world;
  const auto px_to = impl_->camera.project(p_cam);
  if (!px_to || !impl_->camera.in_image(*px_to)) return std::nullopt;
  return Vec2(*px_to - px);
}

Vec2 Simulator::mean_true_flow(int64_t t_cam_from_ns, int64_t t_cam_to_ns) const {
  const CameraIntrinsics& k = impl_->opt.camera;
  Vec2 sum = Vec2::Zero();
  int n = 0;
  constexpr int kGrid = 9;
  for (int i = 0; i < kGrid; ++i) {
    for (int j = 0; j < kGrid; ++j) {
      const Vec2 px((0.25 + 0.5 * i / (kGrid - 1)) * (k.width - 1),
                    (0.25 + 0.5 * j / (kGrid - 1)) * (k.height - 1));
      if (const auto f = true_flow_at(px, t_cam_from_ns, t_cam_to_ns)) {
        sum += *f;
        ++n;
      }
    }
  }
  return n > 0 ? Vec2(sum / n) : Vec2::Zero();
}

cv::Mat Simulator::render_clean(int64_t t_cam_ns) const {
  cv::Mat acc;
  impl_->renderer.render(T_world_cam_at(t_cam_ns), acc);
  cv::Mat out;
  acc.convertTo(out, CV_8U);
  return out;
}

cv::Mat Simulator::render_pose(const Iso3& T_world_body, uint64_t noise_seed) const {
  const Impl& m = *impl_;
  cv::Mat acc;
  m.renderer.render(T_world_body * m.opt.T_body_cam, acc);
  if (m.opt.render.image_noise_std > 0.0) {
    cv::RNG rng(stream_seed(m.opt.seed, kStreamImage + noise_seed));
    cv::Mat noise(acc.size(), CV_32F);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, m.opt.render.image_noise_std);
    acc += noise;
  }
  cv::Mat out;
  acc.convertTo(out, CV_8U);
  return out;
}

const CameraIntrinsics& Simulator::camera() const {
  return impl_->opt.camera;
}
Iso3 Simulator::T_body_cam() const {
  return impl_->opt.T_body_cam;
}
int64_t Simulator::start_ns() const {
  return impl_->opt.start_ns;
}
int64_t Simulator::end_ns() const {
  return impl_->end_ns;
}
const SimOptions& Simulator::options() const {
  return impl_->opt;
}
const Trajectory& Simulator::trajectory() const {
  return *impl_->trajectory;
}

const Scene& Simulator::scene() const {
  return *impl_->scene;
}

}  // namespace vn::sim
