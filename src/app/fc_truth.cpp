#include "app/fc_truth.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "mavlink/router.hpp"
#include "rangefinder/sim.hpp"
#include "sim/calibration.hpp"

namespace vn::app {
namespace {

constexpr double kEarthRadiusM = 6'378'137.0;
constexpr uint16_t kMavCmdSetMessageInterval = 511;  // common.xml MAV_CMD_SET_MESSAGE_INTERVAL

// NED / FRD ↔ the simulator's world and body axes (FLU, z up): flip y and z.
const Mat3& flip_yz() {
  static const Mat3 d = Vec3(1.0, -1.0, -1.0).asDiagonal();
  return d;
}

Mat3 rotation_from_euler_zyx(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitX()))
      .toRotationMatrix();
}

// The simulator's camera paced at its rate, rendering along the autopilot's pose.
class FcTruthCamera final : public capture::CameraSource {
 public:
  FcTruthCamera(std::shared_ptr<const sim::Simulator> renderer, const FcPoseTracker& tracker,
                const Clock& clock, double fps, std::function<void()> ask)
      : renderer_(std::move(renderer)),
        tracker_(tracker),
        clock_(clock),
        period_ns_(static_cast<int64_t>(1e9 / fps)),
        ask_(std::move(ask)) {}
  [[nodiscard]] std::string name() const override { return "sim:truth-from-fc"; }
  Status open() override {
    next_ns_ = clock_.now_ns();
    return ok();
  }
  Result<std::optional<Frame>> next(int timeout_ms) override {
    const int64_t now = clock_.now_ns();
    if (now >= next_ask_ns_ && !tracker_.has_true_state()) {
      if (ask_) ask_();  // the autopilot may have booted after us: keep asking until it streams
      next_ask_ns_ = now + 2 * kNsPerSec;
    }
    const int64_t wait_ns = next_ns_ - now;
    if (wait_ns > 0) {
      if (wait_ns > static_cast<int64_t>(timeout_ms) * kNsPerMs) {
        std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms));
        return std::optional<Frame>();
      }
      std::this_thread::sleep_for(std::chrono::nanoseconds(wait_ns));
    }
    next_ns_ += period_ns_;
    const int64_t t = clock_.now_ns();
    if (next_ns_ < t) next_ns_ = t + period_ns_;  // fell behind: skip, never burst
    const auto truth = tracker_.truth_at(t);
    if (!truth) return std::optional<Frame>();  // no pose from the autopilot: a gap, not a guess
    Frame f;
    f.gray = renderer_->render_pose(truth->T_world_body, seq_);
    f.t_exposure_ns = t;
    f.seq = seq_++;
    f.camera_id = 0;
    return std::optional<Frame>(std::move(f));
  }
  void close() override {}
  [[nodiscard]] capture::NegotiatedFormat format() const override {
    capture::NegotiatedFormat f;
    f.width = renderer_->camera().width;
    f.height = renderer_->camera().height;
    f.fps = 1e9 / static_cast<double>(period_ns_);
    f.pixel_format = capture::PixelFormat::kGrey;
    f.fourcc = "GREY";
    f.description = "simulated camera rendered along the autopilot's reported pose";
    return f;
  }
  [[nodiscard]] capture::CaptureStats stats() const override {
    capture::CaptureStats s;
    s.frames = seq_;
    return s;
  }

 private:
  std::shared_ptr<const sim::Simulator> renderer_;
  const FcPoseTracker& tracker_;
  const Clock& clock_;
  int64_t period_ns_;
  std::function<void()> ask_;
  int64_t next_ns_{0};
  int64_t next_ask_ns_{0};
  uint64_t seq_{0};
};

}  // namespace

void FcPoseTracker::set_true_state(double lat_deg, double lon_deg, double alt_msl_m,
                                   const Quat& q_ned_frd, const Vec3& v_ned_m_s,
                                   const Vec3& omega_frd_rad_s, int64_t t_rx_ns) {
  if (!origin_deg_) origin_deg_ = std::make_pair(lat_deg, lon_deg);
  const double lat0 = origin_deg_->first * M_PI / 180.0;
  const Vec3 p_ned((lat_deg - origin_deg_->first) * M_PI / 180.0 * kEarthRadiusM,
                   (lon_deg - origin_deg_->second) * M_PI / 180.0 * kEarthRadiusM * std::cos(lat0),
                   home_alt_m_ ? -(alt_msl_m - *home_alt_m_) : 0.0);
  const Mat3& d = flip_yz();
  p_world_m_ = d * p_ned;
  v_world_m_s_ = d * v_ned_m_s;
  R_world_body_ = d * q_ned_frd.normalized().toRotationMatrix() * d;
  omega_body_rad_s_ = d * omega_frd_rad_s;
  have_position_ = home_alt_m_.has_value();
  have_attitude_ = true;
  true_state_ = true;
  t_ns_ = t_rx_ns;
}

void FcPoseTracker::on_sim_state(const mavlink::SimState& m, int64_t t_rx_ns) {
  std::lock_guard lock(mutex_);
  const Quat q_ned_frd(m.q1, m.q2, m.q3, m.q4);
  if (q_ned_frd.norm() < 0.5) return;  // an all-zero quaternion: no attitude
  const double lat = m.lat_int_degE7 != 0 ? m.lat_int_degE7 * 1e-7 : static_cast<double>(m.lat_deg);
  const double lon = m.lon_int_degE7 != 0 ? m.lon_int_degE7 * 1e-7 : static_cast<double>(m.lon_deg);
  set_true_state(lat, lon, static_cast<double>(m.alt_m), q_ned_frd,
                 Vec3(m.vn_m_s, m.ve_m_s, m.vd_m_s),
                 Vec3(m.xgyro_rad_s, m.ygyro_rad_s, m.zgyro_rad_s), t_rx_ns);
}

void FcPoseTracker::on_hil_state_quaternion(const mavlink::HilStateQuaternion& m, int64_t t_rx_ns) {
  std::lock_guard lock(mutex_);
  const auto& q = m.attitude_quaternion;
  const Quat q_ned_frd(q[0], q[1], q[2], q[3]);
  if (q_ned_frd.norm() < 0.5) return;
  set_true_state(m.lat_degE7 * 1e-7, m.lon_degE7 * 1e-7, m.alt_mm / 1000.0, q_ned_frd,
                 Vec3(m.vx_cm_s, m.vy_cm_s, m.vz_cm_s) / 100.0,
                 Vec3(m.rollspeed_rad_s, m.pitchspeed_rad_s, m.yawspeed_rad_s), t_rx_ns);
}

void FcPoseTracker::on_global_position(const mavlink::GlobalPositionInt& m, int64_t) {
  std::lock_guard lock(mutex_);
  if (!home_alt_m_) home_alt_m_ = (m.alt_mm - m.relative_alt_mm) / 1000.0;
}

void FcPoseTracker::on_local_position(const mavlink::LocalPositionNed& m, int64_t t_rx_ns) {
  std::lock_guard lock(mutex_);
  if (true_state_) return;  // the simulator's truth wins; the EKF's estimate is the fallback
  const Mat3& d = flip_yz();
  p_world_m_ = d * Vec3(m.x_m, m.y_m, m.z_m);
  v_world_m_s_ = d * Vec3(m.vx_m_s, m.vy_m_s, m.vz_m_s);
  have_position_ = true;
  t_ns_ = t_rx_ns;
}

void FcPoseTracker::on_attitude(const mavlink::Attitude& m, int64_t t_rx_ns) {
  std::lock_guard lock(mutex_);
  if (true_state_) return;
  const Mat3& d = flip_yz();
  R_world_body_ = d * rotation_from_euler_zyx(m.roll_rad, m.pitch_rad, m.yaw_rad) * d;
  omega_body_rad_s_ = d * Vec3(m.rollspeed_rad_s, m.pitchspeed_rad_s, m.yawspeed_rad_s);
  have_attitude_ = true;
  if (!t_ns_) t_ns_ = t_rx_ns;
}

std::optional<sim::GroundTruth> FcPoseTracker::truth_at(int64_t t_ns, int64_t max_age_ns) const {
  std::lock_guard lock(mutex_);
  if (!t_ns_ || !have_position_ || !have_attitude_) return std::nullopt;
  const int64_t age = t_ns - *t_ns_;
  if (age > max_age_ns) return std::nullopt;  // the autopilot went quiet: no frames from a guess
  const double dt = ns_to_s(std::max<int64_t>(0, age));
  sim::GroundTruth g;
  g.t_ns = t_ns;
  g.T_world_body = Iso3::Identity();
  g.T_world_body.linear() = R_world_body_ * exp_so3(omega_body_rad_s_ * dt);
  g.T_world_body.translation() = p_world_m_ + v_world_m_s_ * dt;
  // The camera must stay above the floor even on the ground before take-off.
  g.T_world_body.translation().z() = std::max(0.05, g.T_world_body.translation().z());
  g.v_world_m_s = v_world_m_s_;
  g.omega_body_rad_s = omega_body_rad_s_;
  g.height_m = g.T_world_body.translation().z();
  return g;
}

bool FcPoseTracker::has_true_state() const {
  std::lock_guard lock(mutex_);
  return true_state_;
}

mavlink::CommandLong message_interval_request(uint8_t target_system, uint8_t target_component,
                                              uint32_t msg_id, double hz) {
  mavlink::CommandLong c;
  c.target_system = target_system;
  c.target_component = target_component;
  c.command = kMavCmdSetMessageInterval;
  c.param1 = static_cast<float>(msg_id);
  c.param2 = static_cast<float>(hz > 0.0 ? 1e6 / hz : -1.0);  // interval [us]; -1 disables
  return c;
}

FcTruthWorld::FcTruthWorld(FcTruthOptions options, const Clock& clock, sim::Simulator simulator)
    : options_(std::move(options)),
      clock_(clock),
      renderer_(std::make_shared<const sim::Simulator>(std::move(simulator))) {}

Result<std::unique_ptr<FcTruthWorld>> FcTruthWorld::create(FcTruthOptions options,
                                                           const Clock& clock) {
  // Only the renderer, camera model and texture are used; the trajectory is a placeholder.
  options.sim.trajectory = "hover";
  auto sim = sim::Simulator::create(options.sim);
  if (!sim) return tl::unexpected(sim.error());
  return std::unique_ptr<FcTruthWorld>(
      new FcTruthWorld(std::move(options), clock, std::move(*sim)));
}

SourcesFactory FcTruthWorld::sources_factory() {
  return [this](const Config& config) -> Result<ServiceSources> {
    ServiceSources s;
    auto router = std::make_shared<mavlink::Router*>(nullptr);
    const auto target_sys = static_cast<uint8_t>(config.mavlink.fc_system_id);
    const auto target_comp = static_cast<uint8_t>(config.mavlink.fc_component_id);
    auto ask = [router, target_sys, target_comp, o = options_] {
      if (*router == nullptr) return;
      // Both truth streams are asked for; each SITL accepts its own (ArduPilot SIM_STATE, PX4
      // GROUND_TRUTH = HIL_STATE_QUATERNION) and refuses the other.
      (*router)->send(message_interval_request(target_sys, target_comp, mavlink::SimState::kId,
                                               o.pose_rate_hz));
      (*router)->send(message_interval_request(target_sys, target_comp,
                                               mavlink::HilStateQuaternion::kId, o.pose_rate_hz));
      (*router)->send(
          message_interval_request(target_sys, target_comp, mavlink::RawImu::kId, o.imu_rate_hz));
      (*router)->send(
          message_interval_request(target_sys, target_comp, mavlink::GlobalPositionInt::kId, 5.0));
    };
    s.camera =
        std::make_unique<FcTruthCamera>(renderer_, tracker_, clock_, options_.sim.camera_fps, ask);
    s.imu_source_name = "mavlink_raw_imu";  // the autopilot's own IMU, as on a vehicle
    s.fallback_calibration = sim::calibration_of(options_.sim);
    if (options_.rangefinder) {
      s.rangefinder = std::make_unique<rangefinder::SimRangeSensor>(
          [this](int64_t t_ns) {
            const auto t = tracker_.truth_at(t_ns);
            if (!t) return 100.0;  // out of range: reported invalid, not made up
            const double cos_tilt = t->T_world_body.linear()(2, 2);  // beam along body −z
            return cos_tilt > 0.1 ? t->height_m / cos_tilt : 100.0;
          },
          clock_);
      s.detected_rangefinder = "sim";
    }
    s.attach_router = [this, router, ask](mavlink::Router& r) {
      *router = &r;
      r.subscribe<mavlink::SimState>(
          [this](const mavlink::SimState& m, const mavlink::RxMeta& meta) {
            tracker_.on_sim_state(m, meta.t_rx_ns);
          });
      r.subscribe<mavlink::HilStateQuaternion>(
          [this](const mavlink::HilStateQuaternion& m, const mavlink::RxMeta& meta) {
            tracker_.on_hil_state_quaternion(m, meta.t_rx_ns);
          });
      r.subscribe<mavlink::GlobalPositionInt>(
          [this](const mavlink::GlobalPositionInt& m, const mavlink::RxMeta& meta) {
            tracker_.on_global_position(m, meta.t_rx_ns);
          });
      r.subscribe<mavlink::LocalPositionNed>(
          [this](const mavlink::LocalPositionNed& m, const mavlink::RxMeta& meta) {
            tracker_.on_local_position(m, meta.t_rx_ns);
          });
      r.subscribe<mavlink::Attitude>(
          [this](const mavlink::Attitude& m, const mavlink::RxMeta& meta) {
            tracker_.on_attitude(m, meta.t_rx_ns);
          });
    };
    return s;
  };
}

}  // namespace vn::app
