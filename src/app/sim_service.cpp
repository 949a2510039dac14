#include "app/sim_service.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "app/fc_truth.hpp"
#include "calibration/testing/board_view.hpp"
#include "capture_sim/sim_source.hpp"
#include "mavlink/link.hpp"
#include "sim/calibration.hpp"

namespace vn::app {
namespace {

// The simulator's camera paced to its stamps on the local clock, so the service sees frames
// when a real camera would deliver them.
class PacedSimCamera final : public capture::CameraSource {
 public:
  PacedSimCamera(capture::SimSourceOptions o, const Clock& clock)
      : shift_ns_(std::max<int64_t>(0, s_to_ns(o.sim.timeshift_cam_imu_s))),
        src_(std::move(o)),
        clock_(clock) {}
  [[nodiscard]] std::string name() const override { return src_.name(); }
  Status open() override { return src_.open(); }
  Result<std::optional<Frame>> next(int timeout_ms) override {
    if (!held_) {
      auto f = src_.next(timeout_ms);
      if (!f) return f;
      if (!*f) return f;
      held_ = std::move(**f);
    }
    // The image shows true (IMU-clock) time t_cam + shift: with a positive shift it cannot be
    // delivered before then, whatever its stamp says.
    const int64_t ready_ns = held_->t_exposure_ns + shift_ns_;
    const int64_t wait_ns = ready_ns - clock_.now_ns();
    if (wait_ns > 0) {
      std::this_thread::sleep_for(
          std::chrono::nanoseconds(std::min<int64_t>(wait_ns, int64_t{timeout_ms} * kNsPerMs)));
      if (ready_ns > clock_.now_ns()) return std::optional<Frame>{};
    }
    std::optional<Frame> out = std::move(held_);
    held_.reset();
    return out;
  }
  void close() override { src_.close(); }
  [[nodiscard]] bool exhausted() const override { return !held_ && src_.exhausted(); }
  [[nodiscard]] capture::NegotiatedFormat format() const override { return src_.format(); }
  [[nodiscard]] capture::CaptureStats stats() const override { return src_.stats(); }
  std::vector<ImuSample> imu_until(int64_t t_ns) { return src_.imu_until(t_ns); }

 private:
  int64_t shift_ns_;  // the world's positive camera→IMU timeshift (0 for a negative one)
  capture::SimSource src_;
  const Clock& clock_;
  std::optional<Frame> held_;
};

uint16_t free_udp_port() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) return 0;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(a);
  uint16_t port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0) {
    port = ntohs(a.sin_port);
  }
  ::close(fd);
  return port;
}

}  // namespace

SimWorld::SimWorld(SimWorldOptions options, const Clock& clock)
    : options_(std::move(options)), clock_(clock) {}

SimWorld::~SimWorld() = default;

Result<Frame> SimWorld::calibration_view() {
  namespace ct = calibration::testing;
  std::lock_guard lock(board_mutex_);
  if (!board_) {
    auto raster = calibration::rasterize_board(options_.calibration_board, 12, 4);
    if (!raster) return tl::unexpected(raster.error());
    ct::BoardViewOptions vo;
    vo.supersample = 2;  // one view per operator click: a little antialiasing is enough
    vo.motion_blur_samples = 1;
    board_ = std::make_unique<ct::BoardViewRenderer>(sim::CameraModel(options_.sim.camera),
                                                     std::move(*raster), vo);
    // The library's sweep is tuned for a 0.375 m board at 0.55 m: scale it to this distance.
    ct::SweepOptions so;
    const double k = options_.calibration_board_distance_m / so.distance_m;
    so.distance_m *= k;
    so.lateral_m *= k;
    so.depth_m *= k;
    board_sweep_ = std::make_unique<ct::BoardSweepTrajectory>(
        options_.calibration_board, so, options_.sim.T_body_cam, options_.sim.seed);
  }
  // Views spread over the sweep's slow cycle so successive captures differ in tilt and place.
  const double t = 0.5 + 0.83 * board_views_;
  sim::Rng rng(sim::stream_seed(options_.sim.seed, 900 + static_cast<uint64_t>(board_views_)));
  ++board_views_;
  Frame f;
  f.t_exposure_ns = clock_.now_ns();
  f.seq = static_cast<uint64_t>(board_views_);
  f.gray = board_->render({board_sweep_->camera_pose(t)}, rng);
  return f;
}

Result<std::unique_ptr<SimWorld>> SimWorld::create(SimWorldOptions options, const Clock& clock) {
  options.sim.start_ns = clock.now_ns() + s_to_ns(options.lead_s);
  auto made = sim::Simulator::create(options.sim);
  if (!made) return tl::unexpected(made.error());
  std::unique_ptr<SimWorld> w(new SimWorld(std::move(options), clock));
  w->truth_.emplace(std::move(*made));
  return w;
}

sim::GroundTruth SimWorld::truth_at(int64_t t_ns) const {
  std::lock_guard lock(mutex_);
  return truth_->truth_at(std::clamp(t_ns, truth_->start_ns(), truth_->end_ns()));
}

int64_t SimWorld::end_ns() const {
  std::lock_guard lock(mutex_);
  return truth_->end_ns();
}

CameraCalibration SimWorld::calibration() const {
  return sim::calibration_of(options_.sim);
}

Iso3 forward_T_body_cam() {
  Iso3 t = Iso3::Identity();
  Mat3 r;
  r << 0, 0, 1,  // body x (forward) = optical axis
      -1, 0, 0,  // body y (left)    = −(image x)
      0, -1, 0;  // body z (up)      = −(image y)
  t.linear() = r;
  return t;
}

std::optional<CameraCalibration> SimWorld::secondary_calibration() const {
  if (!options_.secondary_T_body_cam) return std::nullopt;
  sim::SimOptions o = options_.sim;
  o.T_body_cam = *options_.secondary_T_body_cam;
  return sim::calibration_of(o);
}

SourcesFactory SimWorld::sources_factory() {
  return [this](const Config&) -> Result<ServiceSources> {
    ServiceSources s;
    capture::SimSourceOptions so;
    so.sim = options_.sim;
    auto cam = std::make_unique<PacedSimCamera>(so, clock_);
    PacedSimCamera* cam_ptr = cam.get();
    s.camera = std::move(cam);
    s.imu_pull = [cam_ptr](int64_t t_ns) { return cam_ptr->imu_until(t_ns); };
    s.imu_source_name = "sim";
    s.imu_margin_s =
        2.0 / options_.sim.imu_rate_hz + std::max(0.0, options_.sim.timeshift_cam_imu_s);
    if (options_.secondary_T_body_cam) {
      // Same seed and trajectory, another mount: the second view of the same world.
      capture::SimSourceOptions so2 = so;
      so2.sim.T_body_cam = *options_.secondary_T_body_cam;
      so2.camera_id = 1;
      s.secondary_camera = std::make_unique<PacedSimCamera>(so2, clock_);
      CameraCalibration c2 = *secondary_calibration();
      c2.placeholder = true;
      s.secondary_fallback_calibration = c2;
    }
    // Exact numbers, but flagged as a placeholder: "intrinsics loaded" means a camchain was.
    CameraCalibration fallback = calibration();
    fallback.placeholder = true;
    s.fallback_calibration = fallback;
    s.detected_camera_count = options_.secondary_T_body_cam ? 2 : 1;
    s.calibration_frame = [this]() { return calibration_view(); };
    if (options_.rangefinder) {
      auto r = std::make_unique<rangefinder::SimRangeSensor>(
          [this](int64_t t_ns) {
            const auto t = truth_at(t_ns);
            const double cos_tilt = t.T_world_body.linear()(2, 2);  // beam along body −z
            return cos_tilt > 0.1 ? t.height_m / cos_tilt : 100.0;
          },
          clock_, options_.range);
      range_ = r.get();
      s.rangefinder = std::move(r);
      s.detected_rangefinder = "sim";
      s.suggested_mode = Mode::kOpticalFlow;
      s.suggested_mode_reason = "simulated downward camera and rangefinder";
    } else {
      s.suggested_mode = Mode::kOpticalFlowDegraded;
      s.suggested_mode_reason = "simulated downward camera, no rangefinder";
    }
    return s;
  };
}

Result<std::unique_ptr<SimFcRig>> SimFcRig::start(const mavlink::SimFcOptions& options,
                                                  const SimWorld& world, const Clock& clock) {
  std::unique_ptr<SimFcRig> rig(new SimFcRig());
  rig->clock_ = &clock;
  rig->offset_ns_ = options.clock_offset_ns;
  rig->port_ = free_udp_port();
  if (rig->port_ == 0) return fail(ErrorCode::kIo, "sim FC: no free UDP port on 127.0.0.1");
  auto url = mavlink::parse_link_url(fmt::format("udpin://127.0.0.1:{}", rig->port_));
  if (!url) return tl::unexpected(url.error());
  auto link = mavlink::make_link(*url, mavlink::LinkOptions{}, clock);
  if (!link) return tl::unexpected(link.error());
  rig->link_ = std::move(*link);
  SimFcRig* self = rig.get();
  rig->fc_ = std::make_unique<mavlink::SimFc>(
      options,
      [&world](int64_t t_ns) -> std::optional<mavlink::SimFcTruth> {
        const auto t = world.truth_at(t_ns);
        mavlink::SimFcTruth f;
        f.p_world_m = t.T_world_body.translation();
        f.v_world_m_s = t.v_world_m_s;
        f.q_world_body = Quat(t.T_world_body.linear());
        f.gyro_body_rad_s = t.omega_body_rad_s;
        f.accel_body_m_s2 =
            t.T_world_body.linear().transpose() * (t.accel_world_m_s2 + Vec3(0, 0, 9.80665));
        return f;
      },
      [self](std::span<const uint8_t> b) { return self->link_->send(b); });
  rig->link_->set_receive_handler(
      [self](std::span<const uint8_t> b) { self->fc_->on_bytes(b, self->clock_->now_ns()); });
  rig->link_->start();
  rig->thread_ = std::thread([self] {
    while (!self->stop_) {
      self->fc_->step(self->clock_->now_ns());
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  return rig;
}

SimFcRig::~SimFcRig() {
  stop();
}

void SimFcRig::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (link_) link_->stop();
}

std::string SimFcRig::companion_url() const {
  return fmt::format("udp://127.0.0.1:{}", port_);
}

Result<mavlink::Firmware> parse_sim_firmware(const std::string& name) {
  return mavlink::parse_firmware(name);
}

namespace {

// Horizontal truth velocity in body FRD (what a flow output's velocity is compared with).
Vec2 truth_velocity_frd_of(const sim::GroundTruth& truth) {
  const Vec3 v_body_flu = truth.T_world_body.linear().transpose() * truth.v_world_m_s;
  return {v_body_flu.x(), -v_body_flu.y()};
}

// Running score of the service's outputs (written on the estimator thread).
struct OutputScore {
  std::mutex mutex;
  int64_t outputs{0};
  int64_t flow_outputs{0};
  int64_t valid_flow_outputs{0};
  double quality_sum{0.0};
  double sq_err_sum{0.0};
  int64_t err_count{0};
  double max_err{0.0};
  std::optional<double> last_err;
  EstimatorState state{EstimatorState::kOff};
  int quality{0};
  int features{0};
};

}  // namespace

Result<SimSummary> run_sim_service(const SimServiceRunOptions& o, const SimServiceCallbacks& cb) {
  const Clock& clock = MonotonicClock::instance();
  if (o.truth_from_fc && o.mavlink_url.empty()) {
    return fail(ErrorCode::kInvalidArgument,
                "--truth-from-fc needs --mavlink URL: the autopilot (SITL) whose pose is flown");
  }
  // The truth: the built-in trajectory, or the pose the external autopilot reports.
  std::unique_ptr<SimWorld> world;
  std::unique_ptr<FcTruthWorld> fc_world;
  std::function<std::optional<sim::GroundTruth>(int64_t)> truth;
  int64_t shift_ns = 0;
  if (o.truth_from_fc) {
    FcTruthOptions fo;
    fo.sim = o.world.sim;
    fo.rangefinder = o.world.rangefinder;
    auto made = FcTruthWorld::create(fo, clock);
    if (!made) return tl::unexpected(made.error());
    fc_world = std::move(*made);
    const FcPoseTracker* tracker = &fc_world->tracker();
    truth = [tracker](int64_t t) { return tracker->truth_at(t); };
  } else {
    auto made = SimWorld::create(o.world, clock);
    if (!made) return tl::unexpected(made.error());
    world = std::move(*made);
    const SimWorld* w = world.get();
    truth = [w](int64_t t) { return std::optional<sim::GroundTruth>(w->truth_at(t)); };
    shift_ns = s_to_ns(world->sim_options().timeshift_cam_imu_s);
  }
  Config config = o.config;
  config.camera.width = o.world.sim.camera.width;
  config.camera.height = o.world.sim.camera.height;
  config.camera.fps = o.world.sim.camera_fps;
  std::unique_ptr<SimFcRig> rig;
  if (o.mavlink_url.empty()) {
    mavlink::SimFcOptions fo;
    fo.firmware = config.firmware;
    auto r = SimFcRig::start(fo, *world, clock);
    if (!r) return tl::unexpected(r.error());
    rig = std::move(*r);
    config.mavlink.url = rig->companion_url();
  } else {
    config.mavlink.url = o.mavlink_url;
  }
  std::filesystem::path data_dir = o.data_dir;
  if (data_dir.empty()) data_dir = std::filesystem::temp_directory_path() / "vision-nav-sim";
  config.data_dir = std::filesystem::absolute(data_dir).string();

  auto score = std::make_shared<OutputScore>();
  ServiceOptions so;
  so.config = config;
  so.sources = fc_world ? fc_world->sources_factory() : world->sources_factory();
  so.skip_profile_gate = true;  // the simulator is not a vehicle
  so.http_port = o.http_port;
  so.http_token = o.http_token;
  so.web_root = o.web_root;
  so.mirror_url = o.mirror_url;
  so.sd_notify = o.sd_notify;
  so.health_socket = o.health_socket;
  so.on_output = [score, truth, shift_ns](const EstimatorOutput& out) {
    std::lock_guard lock(score->mutex);
    ++score->outputs;
    score->state = out.state;
    score->features = out.feature_count;
    if (!out.flow) return;
    ++score->flow_outputs;
    score->quality = out.flow->flow_quality;
    score->quality_sum += out.flow->flow_quality;
    if (out.flow->flow_quality <= 0) return;
    ++score->valid_flow_outputs;
    if (auto v = flow_velocity_frd_m_s(*out.flow)) {
      // Truth at the output's sample time on the IMU (truth) clock, as run_sim scores it.
      const auto t = truth(out.t_ns + shift_ns);
      if (!t) return;
      const double err = (*v - truth_velocity_frd_of(*t)).norm();
      if (!std::isfinite(err)) return;  // no gyro for this window (NaN): nothing to score
      score->sq_err_sum += err * err;
      ++score->err_count;
      score->max_err = std::max(score->max_err, err);
      score->last_err = err;
    }
  };
  Service service(so, clock);
  if (auto r = service.start(); !r) return tl::unexpected(r.error());
  if (cb.started) {
    cb.started(fmt::format("http://{}:{}/", config.http.bind, service.http_port()),
               config.mavlink.url);
  }
  const int64_t t0 = clock.now_ns();
  const int64_t start_ns = world ? world->sim_options().start_ns : t0;
  const int64_t end_ns = world ? world->end_ns() : t0 + s_to_ns(o.world.sim.duration_s);
  const auto period_ns = s_to_ns(o.status_interval_s);
  int64_t next_status_ns = t0 + period_ns;
  int64_t outputs_at_last = 0;
  const int rc = service.run_until_signal([&] {
    const int64_t now = clock.now_ns();
    if (cb.status && now >= next_status_ns) {
      SimStatus st;
      st.t_s = ns_to_s(std::max<int64_t>(0, now - start_ns));
      st.estimator_id = std::string(to_string(service.running_mode()));
      std::lock_guard lock(score->mutex);
      st.state = score->state;
      st.flow_quality = score->quality;
      st.feature_count = score->features;
      st.output_rate_hz = static_cast<double>(score->outputs - outputs_at_last) /
                          ns_to_s(now - next_status_ns + period_ns);
      st.velocity_error_m_s = score->last_err;
      outputs_at_last = score->outputs;
      next_status_ns = now + period_ns;
      cb.status(st);
    }
    return now > end_ns;
  });
  const auto stats = service.pipeline_stats();
  service.stop();
  if (rig) rig->stop();
  if (rc != 0) return fail(ErrorCode::kInternal, "service ended with status {}", rc);

  SimSummary s;
  s.estimator_id = std::string(to_string(service.running_mode()));
  s.mode = std::string(to_string(o.config.mode));
  s.duration_s = ns_to_s(std::max<int64_t>(0, std::min(clock.now_ns(), end_ns) - start_ns));
  s.frames = static_cast<int64_t>(stats.frames_estimated);
  s.imu_samples = static_cast<int64_t>(stats.imu_samples);
  s.range_readings = static_cast<int64_t>(stats.range_readings);
  s.latency_exposure_to_estimate_ms = stats.latency.exposure_to_estimate_ms;
  s.latency_exposure_to_link_max_ms = stats.latency.exposure_to_link_ms_max;
  s.frames_dropped = static_cast<int64_t>(stats.frames_dropped);
  s.published = static_cast<int64_t>(stats.published);
  std::lock_guard lock(score->mutex);
  s.outputs = score->outputs;
  s.flow_outputs = score->flow_outputs;
  s.valid_flow_outputs = score->valid_flow_outputs;
  if (score->flow_outputs > 0) {
    s.mean_flow_quality = score->quality_sum / static_cast<double>(score->flow_outputs);
  }
  if (score->err_count > 0) {
    s.velocity_rms_m_s = std::sqrt(score->sq_err_sum / static_cast<double>(score->err_count));
    s.velocity_max_m_s = score->max_err;
  }
  return s;
}

}  // namespace vn::app
