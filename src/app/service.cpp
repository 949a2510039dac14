#include "app/service.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <systemd/sd-daemon.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "app/calib_session.hpp"
#include "app/estimator_registry.hpp"
#include "app/hardware_sources.hpp"
#include "app/health_socket.hpp"
#include "app/saved_calibration.hpp"
#include "app/signals.hpp"
#include "autodetect/auto_flip.hpp"
#include "autodetect/detect.hpp"
#include "calibration/camchain.hpp"
#include "calibration/runner.hpp"
#include "capture/convert.hpp"
#include "core/fs.hpp"
#include "estimators/null_estimator.hpp"
#include "estimators/registry.hpp"
#include "hal/fc_clock.hpp"
#include "health/prearm.hpp"
#include "imu/mavlink_imu.hpp"
#include "mavlink/link.hpp"
#include "mavlink/router.hpp"
#include "rangefinder/relay.hpp"
#include "scale/mavlink_ladder.hpp"

namespace vn::app {
namespace {

std::string mav_state_name(uint8_t s) {
  switch (s) {
    case mavlink::MAV_STATE_ACTIVE:
      return "active";
    case mavlink::MAV_STATE_CRITICAL:
      return "critical";
    case mavlink::MAV_STATE_FLIGHT_TERMINATION:
      return "terminating";
    default:
      return "standby";
  }
}

// Placeholder intrinsics for the configured image size: ~77° HFOV, flagged as placeholder so
// VIO refuses it and the snapshot says cameraIntrinsicsLoaded = false.
CameraCalibration placeholder_for(const Config& c) {
  CameraCalibration cal;
  cal.width = c.camera.width;
  cal.height = c.camera.height;
  cal.fx = cal.fy = 0.625 * c.camera.width;
  cal.cx = (c.camera.width - 1) / 2.0;
  cal.cy = (c.camera.height - 1) / 2.0;
  Mat3 r = R_body_cam_downward();
  cal.T_body_cam = Iso3::Identity();
  cal.T_body_cam.linear() = r;
  cal.placeholder = true;
  return cal;
}

double mean(const std::deque<double>& v) {
  if (v.empty()) return 0.0;
  double sum = 0.0;
  for (double x : v) sum += x;
  return sum / static_cast<double>(v.size());
}

// Rate [Hz] of the stamps in `times` over the last `window_ns` before now.
std::optional<double> rate_hz(const std::deque<int64_t>& times, int64_t now_ns, int64_t window_ns) {
  int64_t n = 0;
  int64_t oldest = now_ns;
  for (auto it = times.rbegin(); it != times.rend() && now_ns - *it <= window_ns; ++it) {
    ++n;
    oldest = *it;
  }
  if (n < 2) return n == 0 ? std::optional<double>(0.0) : std::nullopt;
  const int64_t newest = times.back();
  if (newest <= oldest) return std::nullopt;
  return static_cast<double>(n - 1) / ns_to_s(newest - oldest);
}

}  // namespace

struct Service::Impl {
  Impl(ServiceOptions o, const Clock& c, Service& s)
      : opt(std::move(o)), clock(c), self(s), registry(make_app_registry(opt.vio, clock)) {}

  ServiceOptions opt;
  const Clock& clock;
  Service& self;
  estimators::EstimatorRegistry registry;  // built-in + engine-backed VIO modes
  ConfigStore store;
  std::filesystem::path data_dir;
  ServiceSources src;
  std::unique_ptr<mavlink::Link> link;
  std::unique_ptr<mavlink::Link> mirror;  // copy of everything sent to the FC (--mirror)
  std::unique_ptr<mavlink::Router> router;
  hal::FixedFcClockMap fc_clock;
  std::unique_ptr<imu::MavlinkRawImuSource> fc_imu;
  std::unique_ptr<imu::MavlinkScaledImu2Source> fc_imu2;
  std::unique_ptr<rangefinder::DistanceSensorRelay> fc_range;  // the FC's DISTANCE_SENSOR
  scale::MavlinkLadder ladder;                                 // guarded by state_mutex
  std::unique_ptr<HttpApi> http;
  std::unique_ptr<HealthSocket> health_socket;  // JSON lines for an on-board agent
  std::vector<int> subscriptions;
  bool started{false};
  std::atomic<bool> stopping{false};
  int64_t start_ns{0};

  // Calibration in use (cal2: the secondary camera, camchain cam1).
  mutable std::mutex cal_mutex;
  CameraCalibration cal;
  std::optional<CameraCalibration> cal2;

  // Estimator: owned by the estimator thread; replacements wait in next_est.
  std::mutex swap_mutex;
  std::unique_ptr<estimators::Estimator> next_est;
  Mode next_mode{Mode::kOff};
  std::unique_ptr<estimators::Estimator> est;
  std::atomic<Mode> running_mode{Mode::kOff};
  std::atomic<Mode> requested_mode{Mode::kOff};
  std::atomic<int> est_state{static_cast<int>(EstimatorState::kOff)};
  std::atomic<bool> est_recovering{false};  // failed since it last converged (pre-arm says so)

  // Newest-frame slot per camera (0 primary, 1 secondary) between capture and estimator.
  std::mutex frame_mutex;
  std::condition_variable frame_cv;
  std::array<std::optional<Frame>, 2> pending_frame;

  // IMU samples in time order, pushed by capture (simulator) or the link thread (FC telemetry).
  std::mutex imu_mutex;
  std::condition_variable imu_cv;  // a sample arrived (the estimator may be waiting for it)
  std::deque<ImuSample> imu_queue;
  std::optional<int64_t> newest_imu_ns;  // stamp of the newest sample ever pushed

  // Live state for the health publisher.
  mutable std::mutex state_mutex;
  std::optional<EstimatorOutput> last_output;
  std::optional<EstimatorOutput> last_flow_output;  // newest record with the flow half
  std::optional<EstimatorOutput> last_vio_output;   // newest record of the VIO estimator (or half)
  std::optional<int64_t> last_vio_pose_ns;          // when a VIO pose last reached the link
  std::string estimator_error;                      // why the requested estimator is not running
  std::deque<estimators::EstimatorEvent> recent_events;  // estimator events, newest last
  std::optional<int64_t> last_output_ns;
  std::deque<int64_t> flow_output_ns;
  std::deque<int64_t> imu_sample_ns;
  std::optional<int64_t> last_valid_range_ns;
  std::optional<int64_t> last_frame_ns;
  std::string camera_problem;  // the primary camera's error while it is down ("" = delivering)
  std::atomic<int64_t> last_imu_rx_ns{-1};  // arrival of the newest IMU sample (any source)
  int64_t bad_since_ns{-1};
  std::deque<double> lat_est_ms, lat_link_ms;
  PipelineStats stats;
  health::HealthSnapshot snapshot;

  // Calibration worker.
  std::mutex calib_mutex;
  std::thread calib_thread;
  std::atomic<bool> calib_busy{false};
  int calib_jobs{0};

  // Dashboard live view: encoded on the estimator thread only while a client asked recently.
  std::atomic<int64_t> live_wanted_ns{std::numeric_limits<int64_t>::min() / 2};
  int64_t last_live_encode_ns{std::numeric_limits<int64_t>::min() / 2};  // estimator thread
  std::mutex live_mutex;
  std::deque<LiveFrame> live_frames;  // newest last

  // Calibration wizard: a still from the primary camera, handed over by its capture thread.
  std::mutex still_request_mutex;  // one capture request at a time
  std::mutex still_mutex;
  std::condition_variable still_cv;
  std::atomic<bool> still_wanted{false};
  std::optional<Frame> still_frame;
  CalibrationSession calib_session;

  std::thread capture_thread, capture2_thread, estimator_thread, health_thread;

  Status start();
  void stop();
  Status build_and_queue(const Config& config, Mode mode);
  std::vector<std::string> available_modes(const Config& c) const;
  Status mode_possible(const Config& c, Mode m) const;
  void capture_loop(capture::CameraSource& camera, int camera_id);
  void estimator_loop();
  void estimate_one(Frame& frame, int64_t& last_range_fed_ns);
  void update_live_view(const Frame& frame, int64_t now_ns);
  Result<Frame> grab_still();
  const CameraCalibration* vio_calibration(const Config& c, Mode m) const;
  void health_loop();
  health::HealthSnapshot build_snapshot(int64_t now_ns) const;
  nlohmann::json health_json() const;
  Status apply_calibration(const CameraCalibration& c,
                           const std::optional<CameraCalibration>& c2 = std::nullopt);
  void bus_log(const std::string& level, const std::string& msg);
  // Height sensors now: the companion's reading when fresh, else the FC's relayed one.
  struct RangeNow {
    std::optional<RangeReading> reading;  // the one the estimator uses
    bool from_companion{false};           // reading is the companion's (we relay it to the FC)
    bool companion_ok{false};             // companion rangefinder healthy and fresh
    bool fc_ok{false};                    // FC relay healthy and fresh
    // With no valid reading: the companion's newest fresh one, which says it cannot measure
    // (out of range, noisy, weak return), so the estimator stops holding the last good height.
    std::optional<RangeReading> companion_invalid;
    std::string problem;  // why there is no valid reading ("" when there is one)
  };
  RangeNow range_now(int64_t now_ns) const {
    RangeNow r;
    std::vector<std::string> problems;
    if (src.rangefinder) {
      const auto st = src.rangefinder->latest(now_ns);
      r.companion_ok = st.healthy && st.fresh;
      if (st.fresh && st.reading && st.reading->valid) {
        r.reading = st.reading;
        r.from_companion = true;
      } else {
        if (st.fresh && st.reading) r.companion_invalid = st.reading;
        problems.push_back(st.problem());
      }
    }
    if (fc_range) {
      const auto st = fc_range->latest(now_ns);
      r.fc_ok = st.healthy && st.fresh;
      if (!r.reading && st.fresh && st.reading && st.reading->valid) {
        r.reading = st.reading;
      } else if (!r.reading) {
        problems.push_back("FC's " + st.problem());
      }
    }
    if (r.reading) {
      r.companion_invalid.reset();
    } else {
      r.problem = fmt::format("{}", fmt::join(problems, "; "));
    }
    return r;
  }
  void apply_range_noise_limit(const Config& c) {
    if (src.rangefinder) src.rangefinder->set_noise_limit(c.rangefinder.noise_limit_m);
    if (fc_range) fc_range->set_noise_limit(c.rangefinder.noise_limit_m);
  }
  void push_imu(const ImuSample& s) {
    const int64_t now = clock.now_ns();
    // A sample from the future (an FC clock mapped wrongly) would hold back every real one after.
    if (s.t_sample_ns > now + 100 * kNsPerMs) return;
    last_imu_rx_ns = now;
    {
      std::lock_guard lock(imu_mutex);
      if (!imu_queue.empty() && s.t_sample_ns <= imu_queue.back().t_sample_ns) return;
      imu_queue.push_back(s);
      while (imu_queue.size() > 8192) imu_queue.pop_front();
      newest_imu_ns = std::max(newest_imu_ns.value_or(s.t_sample_ns), s.t_sample_ns);
    }
    imu_cv.notify_one();
  }
};

// The calibration the VIO of mode m runs on (cal_mutex held by the caller), or null.
const CameraCalibration* Service::Impl::vio_calibration(const Config& c, Mode m) const {
  if (m != Mode::kHybridOfPlusVio) return &cal;
  if (hybrid_vio_camera(c) == 0) return &cal;
  return cal2 ? &*cal2 : nullptr;
}

Status Service::Impl::mode_possible(const Config& c, Mode m) const {
  const auto& reg = registry;
  const auto id = estimators::estimator_id_for_mode(m);
  if (!reg.available(id)) {
    auto why = reg.create(id, estimators::EstimatorParams{c, CameraCalibration{}, std::nullopt});
    return fail(ErrorCode::kUnavailable, "mode {}: {}", to_string(m),
                why ? std::string("estimator unavailable") : why.error().message);
  }
  Config candidate = c;
  candidate.mode = m;
  const auto issues = validate(candidate);
  if (!issues.empty()) {
    return fail(ErrorCode::kInvalidArgument, "mode {}: {}: {}", to_string(m), issues.front().field,
                issues.front().message);
  }
  if (m == Mode::kOff) return ok();
  if (!src.camera) return fail(ErrorCode::kUnavailable, "mode {}: no camera", to_string(m));
  const bool imu = static_cast<bool>(src.imu_pull) || static_cast<bool>(link);
  if (m == Mode::kOpticalFlow && !src.rangefinder && !fc_range &&
      c.rangefinder.topology == RangefinderTopology::kNone) {
    return fail(ErrorCode::kUnavailable, "mode optical_flow: no rangefinder");
  }
  if (is_vio_mode(m) && !imu) return fail(ErrorCode::kUnavailable, "mode {}: no IMU", to_string(m));
  if (m == Mode::kHybridOfPlusVio && (!c.secondary_camera || !src.secondary_camera)) {
    return fail(ErrorCode::kUnavailable, "mode hybrid_of_plus_vio: no secondary camera");
  }
  if (is_vio_mode(m)) {
    std::lock_guard lock(cal_mutex);
    const CameraCalibration* vc = vio_calibration(c, m);
    if (vc == nullptr) {
      return fail(ErrorCode::kUnavailable, "mode {}: no calibration for the VIO camera",
                  to_string(m));
    }
    if (auto r = vio_mode_runnable(m, opt.vio.engine, *vc); !r) {
      return fail(r.error().code, "mode {}: {}", to_string(m), r.error().message);
    }
  }
  return ok();
}

std::vector<std::string> Service::Impl::available_modes(const Config& c) const {
  std::vector<std::string> out;
  for (Mode m : all_modes()) {
    if (mode_possible(c, m)) out.emplace_back(to_string(m));
  }
  return out;
}

Status Service::Impl::build_and_queue(const Config& config, Mode mode) {
  estimators::EstimatorParams p;
  p.config = config;
  p.config.mode = mode;
  {
    std::lock_guard lock(cal_mutex);
    p.camera = cal;
    p.secondary_camera = cal2;
  }
  auto made = estimators::create_for_mode(registry, p);
  if (!made) return tl::unexpected(made.error());
  {
    std::lock_guard slock(state_mutex);
    estimator_error.clear();
  }
  std::lock_guard lock(swap_mutex);
  next_est = std::move(*made);
  next_mode = mode;
  return ok();
}

Status Service::Impl::apply_calibration(const CameraCalibration& c,
                                        const std::optional<CameraCalibration>& c2) {
  {
    std::lock_guard lock(cal_mutex);
    cal = c;
    if (c2) cal2 = c2;
  }
  // The new timeshift and intrinsics reach the estimator (and its time aligner) by rebuilding it.
  return build_and_queue(*store.current(), running_mode.load());
}

Status Service::Impl::start() {
  // 0. config
  if (!opt.config_path.empty()) {
    auto loaded = load_config_file(opt.config_path);
    if (!loaded) return tl::unexpected(loaded.error());
    (void)store.replace(*loaded);
  } else if (opt.config) {
    if (auto r = store.replace(*opt.config); !r) return r;
  }
  const auto config = store.current();
  data_dir = opt.data_dir ? *opt.data_dir : std::filesystem::path(config->data_dir);
  std::error_code ec;
  std::filesystem::create_directories(data_dir, ec);
  if (ec) return fail(ErrorCode::kIo, "data dir {}: {}", data_dir.string(), ec.message());
  start_ns = clock.now_ns();

  // 1. profile gate
  if (!opt.skip_profile_gate) {
    auto profile = autodetect::detect_profile(
        hal::DeviceTree{"/"}, [](const char* n) -> std::optional<std::string> {
          const char* v = std::getenv(n);
          return v ? std::optional<std::string>(v) : std::nullopt;
        });
    if (auto r = autodetect::profile_allows_service(profile); !r) return r;
  }

  // 2. autodetect (the sources factory runs it for real hardware) and auto-flip (below, live)
  auto made = opt.sources ? opt.sources(*config) : make_hardware_sources(*config);
  if (!made) return tl::unexpected(made.error());
  src = std::move(*made);
  if (!src.camera) return fail(ErrorCode::kInvalidArgument, "sources: no camera");
  for (const auto& p : src.problems) bus_log("warn", p);

  // 3. MAVLink link and router (heartbeats, TIMESYNC = 4. clock alignment)
  auto url = mavlink::parse_link_url(config->mavlink.url);
  if (!url) return tl::unexpected(url.error());
  auto l = mavlink::make_link(*url, mavlink::LinkOptions{}, clock);
  if (!l) return tl::unexpected(l.error());
  link = std::move(*l);
  // Ids, components for the mode and per-stream rates (mavlink.rates) from the config.
  mavlink::RouterOptions ro = mavlink::router_options(*config);
  ro.critical_after_ns = opt.critical_after_ns;
  ro.heartbeat_on_change = true;  // a fault reaches the FC now, not at the next 1 Hz slot
  if (!opt.mirror_url.empty()) {
    auto mu = mavlink::parse_link_url(opt.mirror_url);
    if (!mu) return fail(ErrorCode::kInvalidArgument, "--mirror: {}", mu.error().message);
    auto m = mavlink::make_link(*mu, mavlink::LinkOptions{}, clock);
    if (!m) return fail(m.error().code, "--mirror: {}", m.error().message);
    mirror = std::move(*m);
  }
  router = std::make_unique<mavlink::Router>(ro, [this](std::span<const uint8_t> b) {
    if (mirror) (void)mirror->send(b);  // a dead mirror never holds up the autopilot's link
    return link->send(b);
  });
  link->set_receive_handler(
      [this](std::span<const uint8_t> b) { router->on_bytes(b, clock.now_ns()); });

  // 5. IMU source: the simulator's pull, a companion chip on its own thread, or the FC's stream.
  if (src.imu) {
    src.imu->set_sink([this](const ImuSample& s) { push_imu(s); });
    src.imu->start();
    if (src.imu_source_name.empty()) src.imu_source_name = std::string(src.imu->name());
  } else if (!src.imu_pull && src.fc_imu_message == ImuSourceKind::kMavlinkScaledImu2) {
    fc_imu2 = std::make_unique<imu::MavlinkScaledImu2Source>(fc_clock);
    fc_imu2->set_sink([this](const ImuSample& s) { push_imu(s); });
    router->subscribe<mavlink::ScaledImu2>(
        [this](const mavlink::ScaledImu2& m, const mavlink::RxMeta&) { fc_imu2->on_message(m); });
    src.imu_source_name = "mavlink_scaled_imu2";
  } else if (!src.imu_pull) {
    fc_imu = std::make_unique<imu::MavlinkRawImuSource>(fc_clock);
    fc_imu->set_sink([this](const ImuSample& s) { push_imu(s); });
    router->subscribe<mavlink::RawImu>(
        [this](const mavlink::RawImu& m, const mavlink::RxMeta&) { fc_imu->on_message(m); });
    if (src.imu_source_name.empty()) src.imu_source_name = "mavlink_raw_imu";
  }
  // The FC's own rangefinder (topology fc or both): relayed from its DISTANCE_SENSOR, used for
  // the auto-flip and as the estimator's height when no companion reading is fresh.
  if (config->rangefinder.topology == RangefinderTopology::kFc ||
      config->rangefinder.topology == RangefinderTopology::kBoth) {
    fc_range = std::make_unique<rangefinder::DistanceSensorRelay>(&fc_clock, clock);
    router->subscribe<mavlink::DistanceSensor>(
        [this](const mavlink::DistanceSensor& m, const mavlink::RxMeta& meta) {
          fc_range->on_message(m, meta.t_rx_ns);
        });
  }
  // Scale source: the MAVLink height ladder from the FC's telemetry.
  router->subscribe<mavlink::GlobalPositionInt>(
      [this](const mavlink::GlobalPositionInt& m, const mavlink::RxMeta& meta) {
        std::lock_guard lock(state_mutex);
        ladder.on_global_position_int(meta.t_rx_ns, m.relative_alt_mm / 1000.0);
      });
  router->subscribe<mavlink::VfrHud>([this](const mavlink::VfrHud& m, const mavlink::RxMeta& meta) {
    std::lock_guard lock(state_mutex);
    ladder.on_vfr_hud(meta.t_rx_ns, static_cast<double>(m.alt_m));
  });
  if (src.attach_router) src.attach_router(*router);
  link->start();
  if (mirror) mirror->start();

  // 6. capture
  if (auto r = src.camera->open(); !r) return r;
  capture_thread = std::thread([this] { capture_loop(*src.camera, 0); });
  if (src.secondary_camera) {
    if (auto r = src.secondary_camera->open(); !r) return r;
    capture2_thread = std::thread([this] { capture_loop(*src.secondary_camera, 1); });
  }
  // 7. rangefinder
  apply_range_noise_limit(*config);
  if (src.rangefinder) src.rangefinder->start();

  // 8. saved calibration (camchain in the data dir; placeholder intrinsics when none)
  CameraCalibration loaded =
      src.fallback_calibration ? *src.fallback_calibration : placeholder_for(*config);
  std::optional<CameraCalibration> loaded2 = src.secondary_fallback_calibration;
  if (auto saved = load_saved_calibration(data_dir); !saved) {
    bus_log("warn", fmt::format("saved camchain ignored: {}", saved.error().message));
  } else if (*saved) {
    loaded = (*saved)->front();
    if ((*saved)->size() > 1) loaded2 = (**saved)[1];
  }
  {
    std::lock_guard lock(cal_mutex);
    cal = loaded;
    cal2 = loaded2;
  }

  // 9. estimator (the pre-arm gate is pure and evaluated on each health tick)
  requested_mode = config->mode;
  const auto first = autodetect::resolve_mode(
      config->mode, {static_cast<bool>(src.rangefinder), static_cast<bool>(fc_range)});
  if (auto r = build_and_queue(*config, first.effective); !r) {
    // A VIO mode whose engine or calibration is missing must not keep the service (and its
    // heartbeats, API and calibration path) down: it idles with the reason in the snapshot, the
    // pre-arm gate blocks, and a camchain upload or a new mode rebuilds it.
    if (!is_vio_mode(first.effective)) return r;
    bus_log("error",
            fmt::format("mode {} cannot start: {}", to_string(first.effective), r.error().message));
    {
      std::lock_guard slock(state_mutex);
      estimator_error = r.error().message;
    }
    std::lock_guard lock(swap_mutex);
    next_est = std::make_unique<estimators::NullEstimator>();
    next_mode = first.effective;
  }
  running_mode = first.effective;

  // 10. pipeline and health (the health socket exists before the thread that feeds it)
  if (!opt.health_socket.empty()) {
    health_socket = std::make_unique<HealthSocket>(HealthSocketOptions{.path = opt.health_socket});
    if (auto r = health_socket->start(); !r) return r;
  }
  estimator_thread = std::thread([this] { estimator_loop(); });
  health_thread = std::thread([this] { health_loop(); });

  // 11. event handlers and the API
  subscriptions.push_back(self.bus_.subscribe(Topic::kSetMode, [this](const Event& e) {
    if (e.payload.contains("mode") && e.payload["mode"].is_string()) {
      auto r = self.set_mode(e.payload["mode"].get<std::string>());
      if (!r) bus_log("warn", r.error().message);
    }
  }));
  subscriptions.push_back(self.bus_.subscribe(Topic::kUploadCalibration, [this](const Event& e) {
    if (e.payload.contains("camchain") && e.payload["camchain"].is_string()) {
      auto r = self.upload_camchain(e.payload["camchain"].get<std::string>());
      if (!r) bus_log("warn", r.error().message);
    }
  }));
  subscriptions.push_back(self.bus_.subscribe(Topic::kRecalibrateImuBiases, [this](const Event&) {
    if (src.imu && src.imu->recalibrate_bias()) {
      bus_log("info", fmt::format("recalibrate_imu_biases: {} re-estimates its gyro bias (keep the "
                                  "vehicle still for a second)",
                                  src.imu->name()));
    } else {
      bus_log("warn", fmt::format("recalibrate_imu_biases: the IMU is {}, whose bias the flight "
                                  "controller keeps; calibrate it there",
                                  src.imu_source_name));
    }
  }));
  if (opt.http) {
    HttpApiOptions ho;
    ho.bind = config->http.bind;
    ho.port = opt.http_port ? *opt.http_port : config->http.port;
    ho.web_root = opt.web_root;
    ho.token = opt.http_token;
    if (ho.token.empty()) {
      auto t = load_token_file(config->http.token_file);
      if (t) ho.token = *t;  // without a token mutating calls are refused
    }
    http = std::make_unique<HttpApi>(ho, self, self.bus_);
    if (auto r = http->start(); !r) return r;
  }
  started = true;
  if (opt.sd_notify) sd_notify(0, "READY=1");
  return ok();
}

void Service::Impl::stop() {
  if (stopping.exchange(true)) return;
  if (opt.sd_notify) sd_notify(0, "STOPPING=1");
  if (http) http->stop();
  if (health_socket) health_socket->stop();
  for (int id : subscriptions) self.bus_.unsubscribe(id);
  subscriptions.clear();
  frame_cv.notify_all();
  imu_cv.notify_all();
  still_cv.notify_all();
  calib_session.shutdown();
  if (calib_thread.joinable()) calib_thread.join();
  if (estimator_thread.joinable()) estimator_thread.join();
  if (health_thread.joinable()) health_thread.join();
  if (src.rangefinder) src.rangefinder->stop();
  if (src.imu) src.imu->stop();
  if (capture_thread.joinable()) capture_thread.join();
  if (capture2_thread.joinable()) capture2_thread.join();
  if (src.camera) src.camera->close();
  if (src.secondary_camera) src.secondary_camera->close();
  if (router && link) {
    const uint64_t before = link->stats().frames_sent;
    const uint64_t hb_before = router->stats().frames_out;
    router->shutdown(clock.now_ns());
    const uint64_t queued = router->stats().frames_out - hb_before;
    // Let the I/O thread write the FLIGHT_TERMINATION heartbeats before the link closes.
    for (int i = 0; i < 50 && link->stats().frames_sent < before + queued; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  if (link) link->stop();
  if (mirror) mirror->stop();
}

void Service::Impl::bus_log(const std::string& level, const std::string& msg) {
  self.bus_.publish(Event{Topic::kLog, {{"level", level}, {"msg", msg}}, clock.now_ns()});
}

void Service::Impl::capture_loop(capture::CameraSource& camera, int camera_id) {
  const auto slot = static_cast<std::size_t>(camera_id);
  const auto note_problem = [&](std::string problem) {
    if (camera_id != 0) return;
    std::lock_guard lock(state_mutex);
    camera_problem = std::move(problem);
  };
  bool down = false;  // the source failed: reopen it until it delivers again (unplug/replug)
  int64_t retry_ns = 0;
  while (!stopping) {
    if (down) {
      if (clock.now_ns() < retry_ns) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        continue;
      }
      camera.close();
      if (auto o = camera.open(); !o) {
        note_problem(fmt::format("{}: {} (reopening)", camera.name(), o.error().message));
        retry_ns = clock.now_ns() + opt.camera_retry_ns;
        continue;
      }
      down = false;
      bus_log("info", fmt::format("capture {}: reopened", camera.name()));
    }
    auto r = camera.next(100);
    if (!r) {
      // Not the end of the service: the camera may come back (a loose cable, a driver reset).
      bus_log("error", fmt::format("capture {}: {} (reopening)", camera.name(), r.error().message));
      note_problem(fmt::format("{}: {}", camera.name(), r.error().message));
      down = true;
      retry_ns = clock.now_ns() + opt.camera_retry_ns;
      continue;
    }
    if (!*r) {
      if (camera.exhausted()) return;
      continue;
    }
    Frame f = std::move(**r);
    f.camera_id = camera_id;
    if (camera_id == 0 && still_wanted.load()) {
      std::lock_guard lock(still_mutex);
      still_frame = Frame{f.t_exposure_ns, f.seq, 0, f.gray.clone()};  // camera buffers are reused
      still_wanted = false;
      still_cv.notify_all();
    }
    if (src.imu_pull && camera_id == 0) {  // the IMU rides on the primary camera's clock
      for (const auto& s : src.imu_pull(f.t_exposure_ns + s_to_ns(src.imu_margin_s))) push_imu(s);
    }
    {
      std::lock_guard lock(frame_mutex);
      std::lock_guard slock(state_mutex);
      ++stats.frames_captured;
      if (camera_id == 0) camera_problem.clear();
      if (pending_frame[slot]) ++stats.frames_dropped;  // the estimator takes the newest frame
      pending_frame[slot] = std::move(f);
    }
    frame_cv.notify_one();
  }
}

void Service::Impl::estimator_loop() {
  uint64_t watchdog_usec = 0;
  const bool watchdog = opt.sd_notify && sd_watchdog_enabled(0, &watchdog_usec) > 0;
  int64_t next_ping_ns = 0;
  int64_t last_range_fed_ns = -1;
  while (!stopping) {
    {
      std::lock_guard lock(swap_mutex);
      if (next_est) {
        const bool swap = static_cast<bool>(est);
        est = std::move(next_est);
        est_recovering = false;  // a new estimator starts, nothing of it has failed
        running_mode = next_mode;
        last_range_fed_ns = -1;
        if (swap) {
          std::lock_guard slock(state_mutex);
          ++stats.estimator_swaps;
          // The old estimator's flow/VIO figures (scale source, quality) describe what no longer
          // runs: unknown until the new one speaks, not a stale "rangefinder" after a flip.
          last_flow_output.reset();
          last_vio_output.reset();
        }
      }
    }
    // The watchdog is fed from this loop only: a stuck estimator stops the pings.
    if (watchdog && clock.now_ns() >= next_ping_ns) {
      sd_notify(0, "WATCHDOG=1");
      next_ping_ns = clock.now_ns() + static_cast<int64_t>(watchdog_usec) * 1000 / 2;
    }
    std::vector<Frame> frames;
    {
      std::unique_lock lock(frame_mutex);
      auto any = [this] { return pending_frame[0].has_value() || pending_frame[1].has_value(); };
      frame_cv.wait_for(lock, std::chrono::milliseconds(100),
                        [&] { return any() || stopping.load(); });
      if (!any() || !est) continue;
      // Only hybrid consumes the second camera; other modes must never see its frames.
      const bool both = running_mode.load() == Mode::kHybridOfPlusVio;
      for (auto& p : pending_frame) {
        if (!p) continue;
        if (p->camera_id == 0 || both) frames.push_back(std::move(*p));
        p.reset();
      }
      if (frames.empty()) continue;
    }
    std::sort(frames.begin(), frames.end(),
              [](const Frame& x, const Frame& y) { return x.t_exposure_ns < y.t_exposure_ns; });
    std::deque<ImuSample> imu;
    {
      // Wait (bounded) until the IMU covers the newest frame on the IMU clock, so the estimator
      // can close that frame's window now rather than one frame later. Without any IMU yet there
      // is nothing to wait for.
      int64_t shift_ns = 0;
      {
        std::lock_guard clock_guard(cal_mutex);
        shift_ns = s_to_ns(cal.timeshift_cam_imu_s);
      }
      const int64_t need_ns = frames.back().t_exposure_ns + shift_ns;
      std::unique_lock lock(imu_mutex);
      // An IMU already further behind than the wait allows (stopped, or a link slower than
      // imu_wait_ns) is not waited for: every frame would pay the whole wait for nothing.
      auto covered = [&] {
        return !newest_imu_ns || *newest_imu_ns >= need_ns ||
               *newest_imu_ns < need_ns - opt.imu_wait_ns || stopping.load();
      };
      if (!imu_cv.wait_for(lock, std::chrono::nanoseconds(opt.imu_wait_ns), covered)) {
        std::lock_guard slock(state_mutex);
        ++stats.imu_late;
      }
      imu.swap(imu_queue);
    }
    for (const auto& s : imu) est->add_imu(s);
    {
      std::lock_guard lock(state_mutex);
      stats.imu_samples += imu.size();
      for (const auto& s : imu) imu_sample_ns.push_back(s.t_sample_ns);
      while (imu_sample_ns.size() > 4000) imu_sample_ns.pop_front();
    }
    for (auto& f : frames) estimate_one(f, last_range_fed_ns);
    for (auto& e : est->drain_events()) {
      bus_log(e.level, e.text);
      std::lock_guard lock(state_mutex);
      recent_events.push_back(std::move(e));
      while (recent_events.size() > 20) recent_events.pop_front();
    }
  }
}

void Service::Impl::estimate_one(Frame& frame, int64_t& last_range_fed_ns) {
  const auto ranges = range_now(clock.now_ns());
  const std::optional<RangeReading>& range = ranges.reading;
  // An invalid reading goes to the estimator too: it is the sensor saying it cannot measure.
  const std::optional<RangeReading>& fed = range ? range : ranges.companion_invalid;
  if (fed && fed->t_sample_ns != last_range_fed_ns) {
    est->add_range(*fed);
    last_range_fed_ns = fed->t_sample_ns;
  }
  const int64_t now_feed = clock.now_ns();
  if (running_mode.load() == Mode::kOpticalFlowDegraded) {
    std::lock_guard lock(state_mutex);
    est->add_scale(ladder.pick(now_feed), now_feed);
  }
  auto out = est->add_frame(frame);
  const int64_t t_done = clock.now_ns();
  update_live_view(frame, t_done);
  const EstimatorState state_now = est->state();
  if (state_now == EstimatorState::kFailed) est_recovering = true;
  if (state_now == EstimatorState::kConverged) est_recovering = false;
  est_state = static_cast<int>(state_now);
  mavlink::Refusal refusal = mavlink::Refusal::kNoOutput;
  int64_t t_link = t_done;
  if (out && requested_mode.load() == Mode::kOpticalFlow &&
      running_mode.load() == Mode::kOpticalFlowDegraded &&
      (out->state == EstimatorState::kConverged || out->state == EstimatorState::kConverging)) {
    // Auto-flipped: the operator asked for rangefinder-scaled flow, so what runs is degraded,
    // and the heartbeat says so (CRITICAL after critical_after_ns).
    out->state = EstimatorState::kDegraded;
  }
  if (out) {
    // Only the companion's own reading goes to the FC: echoing its DISTANCE_SENSOR back is noise.
    refusal = router->publish(*out, ranges.from_companion ? &*range : nullptr, t_done);
    t_link = clock.now_ns();
    if (opt.on_output) opt.on_output(*out);  // outside state_mutex: it may read the snapshot
  }
  std::lock_guard lock(state_mutex);
  ++stats.frames_estimated;
  last_frame_ns = t_done;
  if (range) {
    last_valid_range_ns = range->t_sample_ns;
    ++stats.range_readings;
  }
  if (!out) return;
  ++stats.outputs;
  if (refusal == mavlink::Refusal::kNone) ++stats.published;
  // Liveness (pre-arm, heartbeat, rate) counts only outputs fresh enough to be sent.
  const bool stale = mavlink::refusal_is_staleness(refusal);
  if (stale) ++stats.refused_stale;
  // Hybrid: each record carries its own half's state; the service is judged on the worse.
  const EstimatorState judged =
      running_mode.load() == Mode::kHybridOfPlusVio ? est->state() : out->state;
  const bool bad = judged == EstimatorState::kDegraded || judged == EstimatorState::kFailed;
  if (!stale) bad_since_ns = bad ? (bad_since_ns < 0 ? t_done : bad_since_ns) : -1;
  last_output = *out;
  if (out->flow) last_flow_output = *out;
  if (out->vio || out->extras.count("vio_engine_running") != 0) last_vio_output = *out;
  if (out->vio && refusal == mavlink::Refusal::kNone) last_vio_pose_ns = t_link;
  if (stale) return;
  last_output_ns = t_done;
  if (out->flow) flow_output_ns.push_back(t_done);
  while (flow_output_ns.size() > 400) flow_output_ns.pop_front();
  lat_est_ms.push_back(static_cast<double>(t_done - frame.t_exposure_ns) / 1e6);
  lat_link_ms.push_back(static_cast<double>(t_link - t_done) / 1e6);
  while (lat_est_ms.size() > 100) lat_est_ms.pop_front();
  while (lat_link_ms.size() > 100) lat_link_ms.pop_front();
  stats.latency.samples++;
  stats.latency.exposure_to_estimate_ms = mean(lat_est_ms);
  stats.latency.estimate_to_link_ms = mean(lat_link_ms);
  stats.latency.exposure_to_link_ms_max =
      std::max(stats.latency.exposure_to_link_ms_max,
               static_cast<double>(t_link - frame.t_exposure_ns) / 1e6);
}

void Service::Impl::update_live_view(const Frame& frame, int64_t now) {
  const auto& lo = opt.live_view;
  if (now - live_wanted_ns.load() > lo.idle_after_ns || now - last_live_encode_ns < lo.period_ns)
    return;
  auto feats = est->tracked_features();
  // Show the camera the estimator tracks (hybrid: the flow camera), and only points that belong
  // to this very frame; without tracked points, the primary camera.
  if (feats && (feats->camera_id != frame.camera_id || feats->t_exposure_ns != frame.t_exposure_ns))
    return;
  if (!feats && frame.camera_id != 0) return;
  if (frame.gray.empty() || frame.gray.cols <= 0) return;
  last_live_encode_ns = now;
  const double scale = std::min(1.0, static_cast<double>(lo.max_width_px) / frame.gray.cols);
  cv::Mat small;
  if (scale < 1.0) {
    cv::resize(frame.gray, small,
               cv::Size(std::max(1, static_cast<int>(std::lround(frame.gray.cols * scale))),
                        std::max(1, static_cast<int>(std::lround(frame.gray.rows * scale)))),
               0, 0, cv::INTER_AREA);
  } else {
    small = frame.gray;
  }
  auto jpeg = capture::encode_gray_jpeg(small, lo.jpeg_quality);
  if (!jpeg) return;
  LiveFrame lf;
  lf.t_ns = frame.t_exposure_ns;
  lf.width = small.cols;
  lf.height = small.rows;
  lf.source_width = frame.gray.cols;
  lf.source_height = frame.gray.rows;
  lf.jpeg = std::move(*jpeg);
  lf.features_available = feats.has_value();
  if (feats) {
    // Pixel centres map as (u + 0.5) · s − 0.5 (OpenCV convention on both images).
    const double sx = static_cast<double>(small.cols) / frame.gray.cols;
    const double sy = static_cast<double>(small.rows) / frame.gray.rows;
    lf.points.reserve(feats->points_px.size());
    for (const auto& p : feats->points_px)
      lf.points.push_back({(p.x() + 0.5) * sx - 0.5, (p.y() + 0.5) * sy - 0.5});
  }
  std::lock_guard lock(live_mutex);
  live_frames.push_back(std::move(lf));
  while (live_frames.size() > std::max<std::size_t>(1, lo.kept)) live_frames.pop_front();
}

Result<Frame> Service::Impl::grab_still() {
  std::lock_guard request(still_request_mutex);
  if (src.calibration_frame) return src.calibration_frame();
  std::unique_lock lock(still_mutex);
  still_frame.reset();
  still_wanted = true;
  // A camera delivers within a frame period; a second covers slow USB cameras at 1–5 fps.
  if (!still_cv.wait_for(lock, std::chrono::seconds(1),
                         [&] { return still_frame.has_value() || stopping.load(); }) ||
      !still_frame) {
    still_wanted = false;
    return fail(ErrorCode::kTimeout, "calibration session: no frame from camera {} within 1 s",
                src.camera ? std::string(src.camera->name()) : std::string("?"));
  }
  Frame f = std::move(*still_frame);
  still_frame.reset();
  return f;
}

void Service::Impl::health_loop() {
  int64_t next_health_ns = clock.now_ns();
  while (!stopping) {
    const int64_t now = clock.now_ns();
    router->tick(now);
    const auto tm = router->time_map();
    // Invalid (no TIMESYNC yet, or a clock jump being confirmed): FC samples wait rather than
    // being mapped with an offset that may be seconds wrong.
    fc_clock.set_offset_ns(tm.valid ? std::optional<int64_t>(-tm.offset_ns) : std::nullopt);
    // Auto-flip, live: optical_flow without a healthy, fresh rangefinder runs degraded (and
    // flips back). Give the rangefinder a second after start before judging it.
    if (now - start_ns > kNsPerSec) {
      const auto ranges = range_now(now);
      const auto res =
          autodetect::resolve_mode(requested_mode.load(), {ranges.companion_ok, ranges.fc_ok});
      Mode pending_or_running = running_mode.load();
      {
        std::lock_guard lock(swap_mutex);
        if (next_est) pending_or_running = next_mode;
      }
      if (res.effective != pending_or_running) {
        auto r = build_and_queue(*store.current(), res.effective);
        bus_log(r ? "warn" : "error",
                r ? fmt::format("mode {} runs as {}: {}", to_string(requested_mode.load()),
                                to_string(res.effective),
                                res.reason.empty() ? "rangefinder back" : res.reason)
                  : r.error().message);
      }
    }
    if (now >= next_health_ns) {
      next_health_ns = now + opt.health_period_ns;
      auto snap = build_snapshot(now);
      {
        std::lock_guard lock(state_mutex);
        snapshot = snap;
      }
      auto j = health_json();
      self.bus_.publish(Event{Topic::kHealth, j, now});
      // Strings from devices and files may be invalid UTF-8: dump() would throw on this thread
      // and end the service, so bad bytes become U+FFFD.
      constexpr auto kReplace = nlohmann::json::error_handler_t::replace;
      if (health_socket) health_socket->publish(j.dump(-1, ' ', false, kReplace));
      if (auto w =
              write_file_atomic(data_dir / opt.state_file, j.dump(2, ' ', false, kReplace) + "\n");
          !w) {
        bus_log("warn", w.error().message);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

health::HealthSnapshot Service::Impl::build_snapshot(int64_t now) const {
  const auto config = store.current();
  health::HealthSnapshot s;
  const Mode running = running_mode.load();
  const Mode requested = requested_mode.load();
  const auto& reg = registry;
  s.available_estimators = available_modes(*config);
  s.optical_flow_supported =
      src.camera && reg.available(estimators::estimator_id_for_mode(Mode::kOpticalFlow));
  bool engine_installed = false;  // any registered engine's binary, by the supervisor's lookup
  for (const auto& e : shim::engine_registry()) {
    engine_installed = engine_installed ||
                       static_cast<bool>(shim::resolve_engine_binary(e.binary, opt.vio.engine));
  }
  s.vio_supported = src.camera && (src.imu_pull || link) && engine_installed &&
                    reg.available(estimators::estimator_id_for_mode(Mode::kVio));
  s.rangefinder_topology = std::string(to_string(config->rangefinder.topology));
  s.recommended_camera_id = src.camera ? src.camera->name() : std::string();
  s.mode = std::string(to_string(running));
  s.estimator_state = std::string(to_string(static_cast<EstimatorState>(est_state.load())));
  s.imu_source = src.imu_source_name;
  s.detected_camera_count = src.detected_camera_count;
  if (!src.detected_rangefinder.empty()) s.detected_rangefinder_driver = src.detected_rangefinder;
  if (src.suggested_mode) {
    s.suggested_mode = std::string(to_string(*src.suggested_mode));
    s.suggested_mode_reason = src.suggested_mode_reason;
  }
  bool intrinsics = false;
  {
    std::lock_guard lock(cal_mutex);
    intrinsics = !cal.placeholder;
  }
  s.camera_intrinsics_loaded = intrinsics;

  health::PreArmInputs in;
  in.mode = std::string(to_string(requested));  // the operator's mode: a flip to degraded blocks
  in.now_ns = now;
  in.intrinsics_loaded = intrinsics;
  in.extrinsics_loaded = intrinsics;
  {
    const auto ranges = range_now(now);
    in.rangefinder_healthy = ranges.companion_ok || ranges.fc_ok;
    in.rangefinder_problem = ranges.problem;
  }
  std::lock_guard lock(state_mutex);
  s.imu_rate_hz =
      rate_hz(imu_sample_ns, imu_sample_ns.empty() ? now : imu_sample_ns.back(), 2 * kNsPerSec);
  s.flow_rate_hz = rate_hz(flow_output_ns, now, 2 * kNsPerSec);
  in.pipeline_running = !stopping && last_frame_ns && now - *last_frame_ns < 500 * kNsPerMs;
  in.last_frame_ns = last_frame_ns;
  in.camera_problem = camera_problem;
  if (const int64_t t = last_imu_rx_ns.load(); t >= 0) in.last_imu_ns = t;
  in.fc_link_observable = config->firmware != Firmware::kInav;
  if (router) {
    const auto rs = router->stats();
    if (rs.last_fc_heartbeat_ns >= 0) {
      in.last_fc_heartbeat_ns = rs.last_fc_heartbeat_ns;
      s.fc_heartbeat_age_ms = static_cast<double>(now - rs.last_fc_heartbeat_ns) / 1e6;
    }
    if (rs.last_inbound_ns >= 0) in.last_fc_frame_ns = rs.last_inbound_ns;
    if (rs.inbound_gap_ns > 0) in.fc_frame_gap_ns = rs.inbound_gap_ns;
  }
  in.last_output_ns = last_output_ns;
  in.estimator_state = static_cast<EstimatorState>(est_state.load());
  in.estimator_recovering = est_recovering.load();
  in.last_range_ns = last_valid_range_ns;
  // The ladder's pick right now, labelled with its true rung (static when the FC says nothing).
  in.scale_pick = ladder.pick(now);
  in.scale_pick_ns = now;
  if (last_output) {
    // VIO modes judge features on the VIO records (hybrid interleaves flow records).
    const auto& o = is_vio_mode(running) && last_vio_output ? *last_vio_output : *last_output;
    s.estimator_feature_count = o.feature_count;
    s.estimator_drift_estimate_m = o.drift_estimate_m;
    s.camera_imu_sync_offset_ms = o.sync_offset_ms;
    in.sync_offset_ms = o.sync_offset_ms;
    in.feature_count = o.feature_count;
  }
  if (last_flow_output && is_flow_mode(running)) {
    const auto& f = *last_flow_output->flow;
    s.flow_quality = f.flow_quality;
    in.flow_quality = f.flow_quality;
    if (f.flow_distance_m > 0) s.flow_distance_m = f.flow_distance_m;
    s.flow_scale_source = std::string(to_string(f.flow_scale_source));
  }
  if (last_vio_output && is_vio_mode(running)) {
    const auto& v = *last_vio_output;
    s.vio_state = std::string(to_string(v.state));
    if (v.vio) {
      s.vio_reset_counter = v.vio->reset_counter;
      s.vio_quality = health::vio_quality_percent(v.state, *v.vio);
    } else if (auto it = v.extras.find("vio_engine_restarts"); it != v.extras.end()) {
      s.vio_reset_counter = static_cast<int>(it->second);
    }
  } else if (is_vio_mode(running)) {
    s.vio_state = std::string(to_string(EstimatorState::kOff));  // nothing running yet
  }
  const auto comp = mavlink::component_state(
      last_output ? std::optional<EstimatorState>(last_output->state) : std::nullopt, bad_since_ns,
      last_output_ns.value_or(-1), now, opt.critical_after_ns, stopping.load());
  s.companion_state = mav_state_name(comp);
  health::PreArmOptions po;
  po.flow_quality_min = config->flow_quality_min;
  s.pre_arm_report = health::evaluate_prearm(in, po);
  // Judged by the same rule in every mode (off has no checks to carry it).
  if (in.fc_link_observable) {
    s.fc_link_alive = health::check_fc_link(in, po).severity == health::CheckSeverity::kOk;
  }
  return s;
}

nlohmann::json Service::Impl::health_json() const {
  std::lock_guard lock(state_mutex);
  auto j = health::to_json(snapshot);
  j["pipeline"] = {
      {"framesCaptured", stats.frames_captured},
      {"framesEstimated", stats.frames_estimated},
      {"framesDropped", stats.frames_dropped},
      {"framesImuLate", stats.imu_late},
      {"outputs", stats.outputs},
      {"published", stats.published},
      {"refusedStale", stats.refused_stale},
      {"estimatorSwaps", stats.estimator_swaps},
      {"latencyExposureToEstimateMs", stats.latency.exposure_to_estimate_ms},
      {"latencyEstimateToLinkMs", stats.latency.estimate_to_link_ms},
      {"latencyExposureToLinkMaxMs", stats.latency.exposure_to_link_ms_max},
  };
  if (router) {
    // The FC clock mapping (TIMESYNC): how inbound FC stamps are read right now.
    const auto tm = router->time_map();
    const auto cs = router->clock_stats();
    j["timesync"] = {{"valid", tm.valid},
                     {"offsetMs", tm.valid ? nlohmann::json(static_cast<double>(tm.offset_ns) / 1e6)
                                           : nlohmann::json(nullptr)},
                     {"accepted", cs.accepted},
                     {"jumps", cs.jumps}};
  }
  const Mode running = running_mode.load();
  if (is_vio_mode(running)) {
    // What the autopilot is (not) getting from VIO right now, and why.
    nlohmann::json v = {{"engineRunning", nullptr},
                        {"poseAgeMs", nullptr},
                        {"engineRestarts", nullptr},
                        {"lastPoseSentAgeMs", nullptr},
                        {"error", estimator_error.empty() ? nlohmann::json(nullptr)
                                                          : nlohmann::json(estimator_error)}};
    if (last_vio_output) {
      const auto& x = last_vio_output->extras;
      if (auto it = x.find("vio_engine_running"); it != x.end())
        v["engineRunning"] = it->second > 0;
      if (auto it = x.find("vio_pose_age_ms"); it != x.end()) v["poseAgeMs"] = it->second;
      if (auto it = x.find("vio_engine_restarts"); it != x.end()) v["engineRestarts"] = it->second;
    }
    if (last_vio_pose_ns) {
      v["lastPoseSentAgeMs"] = static_cast<double>(clock.now_ns() - *last_vio_pose_ns) / 1e6;
    }
    nlohmann::json ev = nlohmann::json::array();
    for (const auto& e : recent_events) ev.push_back({{"level", e.level}, {"text", e.text}});
    v["events"] = ev;
    j["vio"] = v;
  }
  if (running == Mode::kHybridOfPlusVio) {
    // The hybrid marks every record (either half) with whether VIO is down, restarts included.
    bool vio_down = !last_vio_output || last_vio_output->state == EstimatorState::kFailed ||
                    last_vio_output->state == EstimatorState::kOff;
    if (last_output) {
      if (auto it = last_output->extras.find("hybrid_vio_failed"); it != last_output->extras.end())
        vio_down = vio_down || it->second > 0.0;
    }
    j["hybrid"] = {
        {"vioState", last_vio_output ? std::string(to_string(last_vio_output->state)) : "off"},
        {"flowState", last_flow_output ? std::string(to_string(last_flow_output->state)) : "off"},
        {"vioDown", vio_down},
        {"banner", vio_down ? nlohmann::json("VIO is down: optical flow only (position will drift)")
                            : nlohmann::json(nullptr)},
    };
  }
  return j;
}

// ---------------------------------------------------------------------------------------------

Service::Service(ServiceOptions options, const Clock& clock)
    : impl_(std::make_unique<Impl>(std::move(options), clock, *this)) {}

Service::~Service() {
  stop();
}

Status Service::start() {
  auto r = impl_->start();
  if (!r) stop();
  return r;
}

void Service::stop() {
  impl_->stop();
}

Status Service::reload() {
  if (impl_->opt.config_path.empty())
    return fail(ErrorCode::kUnavailable, "reload: no config file");
  auto loaded = load_config_file(impl_->opt.config_path);
  if (!loaded)
    return fail(loaded.error().code, "reload refused, old config kept: {}", loaded.error().message);
  return apply_config(*loaded);
}

Status Service::apply_config(const Config& config) {
  const auto issues = validate(config);
  if (!issues.empty()) {
    return fail(ErrorCode::kInvalidArgument, "config refused, old config kept: {}: {}",
                issues.front().field, issues.front().message);
  }
  if (auto r = impl_->mode_possible(config, config.mode); !r) {
    return fail(r.error().code, "config refused, old config kept: {}", r.error().message);
  }
  if (auto r = impl_->build_and_queue(config, config.mode); !r) {
    return fail(r.error().code, "config refused, old config kept: {}", r.error().message);
  }
  if (auto r = impl_->store.replace(config); !r) return r;
  impl_->requested_mode = config.mode;
  impl_->apply_range_noise_limit(config);
  return ok();
}

int Service::run_until_signal(const std::function<bool()>& until) {
  SignalWatcher signals;
  while (!(until && until())) {
    const auto sig = signals.wait(100);
    if (!sig) continue;
    if (*sig == SIGHUP) {
      auto r = reload();
      impl_->bus_log(r ? "info" : "error", r ? "config reloaded" : r.error().message);
      continue;
    }
    break;  // SIGTERM / SIGINT
  }
  stop();
  return 0;
}

nlohmann::json Service::health() {
  // Built now, not the last 1 Hz tick: a fault shows in the API within the gate's own thresholds.
  auto snap = impl_->build_snapshot(impl_->clock.now_ns());
  {
    std::lock_guard lock(impl_->state_mutex);
    impl_->snapshot = std::move(snap);
  }
  return impl_->health_json();
}

std::string Service::config_yaml() {
  return to_yaml(*impl_->store.current());
}

Status Service::set_mode(const std::string& name) {
  auto mode = parse_mode(name);
  if (!mode) return tl::unexpected(mode.error());
  Config candidate = *impl_->store.current();
  candidate.mode = *mode;
  return apply_config(candidate);
}

Status Service::upload_camchain(const std::string& yaml) {
  calibration::CamchainWarnings w;
  auto chain = calibration::parse_camchain(yaml, &w);
  if (!chain)
    return fail(chain.error().code, "camchain refused, saved one kept: {}", chain.error().message);
  if (chain->cameras.empty())
    return fail(ErrorCode::kInvalidArgument, "camchain refused: no cameras");
  auto text = calibration::write_camchain(*chain);
  if (!text) return tl::unexpected(text.error());
  if (auto r = write_file_atomic(camchain_path(), *text); !r) return r;
  CameraCalibration c = chain->cameras.front().calibration;
  c.placeholder = false;
  std::optional<CameraCalibration> c2;
  if (chain->cameras.size() > 1) {
    c2 = chain->cameras[1].calibration;
    c2->placeholder = false;
  }
  return impl_->apply_calibration(c, c2);
}

Result<nlohmann::json> Service::start_calibration(const std::string& bundle_json) {
  std::lock_guard lock(impl_->calib_mutex);
  if (impl_->calib_busy) return fail(ErrorCode::kUnavailable, "a calibration is already running");
  if (impl_->calib_thread.joinable()) impl_->calib_thread.join();
  impl_->calib_busy = true;
  const int job = ++impl_->calib_jobs;
  impl_->calib_thread = std::thread([this, job, bundle = bundle_json] {
    Impl& m = *impl_;
    auto progress = [&](std::string_view stage, double percent, std::string_view detail) {
      bus_.publish(Event{Topic::kCalibrationProgress,
                         {{"job", job}, {"stage", stage}, {"percent", percent}, {"detail", detail}},
                         m.clock.now_ns()});
    };
    auto input = calibration::parse_bundle_json(bundle);
    calibration::RunnerOptions ro;
    ro.data_dir = m.data_dir;
    Result<calibration::CalibrationResult> result =
        input ? calibration::run_calibration(*input, ro, progress)
              : Result<calibration::CalibrationResult>(tl::unexpected(input.error()));
    if (result) {
      CameraCalibration c = result->calibration;
      c.placeholder = false;
      auto applied = m.apply_calibration(c);
      bus_.publish(Event{Topic::kCalibrationComplete,
                         {{"job", job},
                          {"result",
                           {{"fx", result->fx},
                            {"fy", result->fy},
                            {"cx", result->cx},
                            {"cy", result->cy},
                            {"timeshiftCamImuS", result->timeshift_cam_imu_s},
                            {"reprojectionRmsPx", result->reprojection_rms_px},
                            {"framesUsed", result->frames_used},
                            {"camchainPath", result->camchain_path.string()},
                            {"applied", static_cast<bool>(applied)}}}},
                         m.clock.now_ns()});
    } else {
      bus_.publish(Event{Topic::kCalibrationComplete,
                         {{"job", job}, {"error", result.error().message}},
                         m.clock.now_ns()});
    }
    m.calib_busy = false;
  });
  return nlohmann::json{{"job", job}, {"status", "queued"}};
}

Result<LiveFrame> Service::live_frame(std::optional<int64_t> t_ns) {
  Impl& m = *impl_;
  m.live_wanted_ns = m.clock.now_ns();
  std::lock_guard lock(m.live_mutex);
  if (m.live_frames.empty()) {
    return fail(ErrorCode::kNotFound,
                "no camera frame yet: the live view starts with the next estimated frame");
  }
  if (!t_ns) return m.live_frames.back();
  for (const auto& f : m.live_frames) {
    if (f.t_ns == *t_ns) return f;
  }
  return fail(ErrorCode::kNotFound, "frame t_ns={} is no longer kept (newest is {})", *t_ns,
              m.live_frames.back().t_ns);
}

Result<nlohmann::json> Service::calibration_session_start(const std::string& body) {
  auto grid = parse_session_start(body);
  if (!grid) return tl::unexpected(grid.error());
  return impl_->calib_session.start(*grid, calibration());
}

Result<nlohmann::json> Service::calibration_session_capture() {
  if (impl_->calib_session.current() == CalibSessionState::kIdle) {
    return fail(ErrorCode::kUnavailable,
                "calibration session: not started (POST /api/v1/calibration/session first)");
  }
  auto f = impl_->grab_still();
  if (!f) return tl::unexpected(f.error());
  return impl_->calib_session.capture(*f);
}

Result<nlohmann::json> Service::calibration_session_state() {
  return impl_->calib_session.state();
}

Result<nlohmann::json> Service::calibration_session_solve() {
  Impl& m = *impl_;
  auto progress = [this](std::string_view stage, double percent, std::string_view detail) {
    bus_.publish(
        Event{Topic::kCalibrationProgress,
              {{"session", true}, {"stage", stage}, {"percent", percent}, {"detail", detail}},
              impl_->clock.now_ns()});
  };
  auto done = [this](const nlohmann::json& state) {
    nlohmann::json payload = {{"session", true}};
    if (!state["error"].is_null())
      payload["error"] = state["error"];
    else
      payload["result"] = state["result"];
    bus_.publish(Event{Topic::kCalibrationComplete, payload, impl_->clock.now_ns()});
  };
  if (auto st = m.calib_session.solve(progress, done); !st) return tl::unexpected(st.error());
  return m.calib_session.state();
}

Result<nlohmann::json> Service::calibration_session_apply() {
  auto yaml = impl_->calib_session.camchain_for_apply();
  if (!yaml) return tl::unexpected(yaml.error());
  // The same validation, atomic write and live apply as a camchain upload.
  if (auto st = upload_camchain(*yaml); !st) return tl::unexpected(st.error());
  impl_->calib_session.mark_applied();
  return nlohmann::json{{"ok", true}, {"camchainPath", camchain_path().string()}};
}

Status Service::calibration_session_cancel() {
  return impl_->calib_session.cancel();
}

int Service::http_port() const {
  return impl_->http ? impl_->http->port() : 0;
}

health::HealthSnapshot Service::snapshot() const {
  std::lock_guard lock(impl_->state_mutex);
  return impl_->snapshot;
}

health::HealthSnapshot Service::build_snapshot(int64_t now_ns) const {
  return impl_->build_snapshot(now_ns);
}

PipelineStats Service::pipeline_stats() const {
  std::lock_guard lock(impl_->state_mutex);
  return impl_->stats;
}

Mode Service::running_mode() const {
  return impl_->running_mode.load();
}

CameraCalibration Service::calibration() const {
  std::lock_guard lock(impl_->cal_mutex);
  return impl_->cal;
}

std::filesystem::path Service::camchain_path() const {
  return impl_->data_dir / "camchain.yaml";
}

std::filesystem::path Service::state_file_path() const {
  return impl_->data_dir / impl_->opt.state_file;
}

std::vector<std::string> Service::available_modes() const {
  return impl_->available_modes(*impl_->store.current());
}

}  // namespace vn::app
