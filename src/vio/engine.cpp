#include "vio/engine.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <deque>
#include <iterator>
#include <string>
#include <unordered_map>
#include <utility>

#include "vio/dynamic_init.hpp"

namespace vn::vio {

struct VioEngine::Impl {
  VioOptions options;
  CameraCalibration camera;
  FeatureTracker tracker;
  MsckfFilter filter;
  int64_t shift_ns{0};
  std::deque<ImuSample> imu;           // not yet consumed by the filter (plus the init window)
  std::vector<ImuSample> since_frame;  // consumed since the previous frame (ZUPT excitation)
  std::vector<uint64_t> ids;           // this frame's feature ids (kept: no per-frame allocation)
  std::vector<Vec2> xy;                // their normalized observations, same order
  // What the camera saw over the last zupt_span_frames frames (ZUPT image test).
  struct SeenFrame {
    int64_t t_ns{0};
    Mat3 R_world_cam;
    std::optional<Mat3> R_raw;   // the raw gyro's attitude then (rate update)
    std::optional<Vec3> f_body;  // mean specific force over the frame's IMU samples
    std::unordered_map<uint64_t, Vec2> xy;
  };
  std::deque<SeenFrame> seen;
  std::vector<Vec2> residual_px;  // span test scratch: derotated motion per feature (normalized)
  std::vector<Eigen::Matrix<double, 2, 3>> rot_jacobian;  // ... and its rotation Jacobian
  // Attitude from the raw gyro alone (no bias, no filter), sample by sample: the image's
  // rotation over a still span against it measures the gyro bias. Kept a few seconds.
  struct RawAttitude {
    int64_t t_ns{0};
    Mat3 R{Mat3::Identity()};
    Vec3 gyro_rad_s{Vec3::Zero()};
  };
  std::deque<RawAttitude> raw_gyro;
  std::optional<RangeReading> last_range;
  uint64_t frame_id{0};
  double parallax_since_clone_px{0.0};   // summed mean feature motion since the last clone
  std::optional<SeenFrame> spell_start;  // the frame of the still spell's first ZUPT
  // Frames seen before initialisation (in-motion solve), oldest first; IMU clock.
  std::deque<InitFrame> init_frames;
  std::string last_init_error;  // why the last refused in-motion solve was refused (diagnosis)
  std::optional<int64_t> first_init_refusal_ns;  // IMU time of the first refused in-motion solve

  // Counters last: grouped, they leave the struct no padding between wider members.
  int frames_since_rate{0};   // frames since the last rate-update attempt (one per span)
  int frames_since_clone{0};  // frames since the last clone (clone_every_frames)
  int zupt_gate_refusals{0};  // frames in a row whose ZUPT only its chi-square gate refused
  int released_spells{0};     // still spells whose pre-spell clones were let go (diagnosis)
  int zupt_run{0};            // frames in a row with a zero-velocity update
  int reset_counter{0};
  int solved_inits{0};             // in-motion inits from the solve
  int unconfirmed_still_inits{0};  // still inits the image could not confirm (few features)

  Impl(const VioOptions& o, const CameraCalibration& c)
      : options(o), camera(c), tracker(o.tracker, c), filter(o.filter, c.T_body_cam) {
    shift_ns = static_cast<int64_t>(std::llround(c.timeshift_cam_imu_s * 1e9));
  }

  void clear() {
    tracker.reset();
    filter = MsckfFilter(options.filter, camera.T_body_cam);
    since_frame.clear();
    seen.clear();
    zupt_gate_refusals = 0;
    zupt_run = 0;
    spell_start.reset();
    frames_since_rate = 0;
    frames_since_clone = 0;
    parallax_since_clone_px = 0.0;
    init_frames.clear();
    first_init_refusal_ns.reset();
  }

  // Image test of stillness: the feature motion, rotation removed, against an earlier frame.
  // One frame's motion cannot tell a hover from a slow drift towards a far scene (0.3 m/s
  // along the axis at 6 m is < 1 px per frame); half a second can. A high quantile, not the
  // median: down a corridor most features sit at its far end and only the near walls show a
  // creep.
  // The zupt_span_quantile of the derotated motions [px] from the frame `back` frames ago to
  // this one; nullopt without that frame or with too few features seen in both.
  [[nodiscard]] std::optional<double> span_motion_px(const TrackedFrame& tracked,
                                                     const Mat3& R_world_cam, size_t back) {
    if (back == 0 || seen.size() < back) return std::nullopt;
    return motion_since_px(tracked, R_world_cam, seen[seen.size() - back]);
  }

  // The same against any earlier frame `ref`.
  [[nodiscard]] std::optional<double> motion_since_px(const TrackedFrame& tracked,
                                                      const Mat3& R_world_cam,
                                                      const SeenFrame& ref) {
    const MsckfOptions& f = options.filter;
    derotated_residuals(tracked, ref, R_world_cam.transpose() * ref.R_world_cam);
    if (residual_px.size() < static_cast<size_t>(std::max(1, f.zupt_min_span_features))) {
      return std::nullopt;
    }
    // The derotation uses the filter's gyro bias; right after a still init that bias may hold a
    // slow rotation of the init window (a real path's attitude jitter), and the image then
    // never looks still, so no ZUPT ever corrects it. Remove the rotation the bias uncertainty
    // allows (k sigma over the span), fitted to the image; more than that is motion.
    return motion_quantile_px(bias_rotation(ref));
  }

  // The zupt_span_quantile of the residual_px motions [px] once the extra camera rotation
  // `delta` is removed (residual_px not empty).
  [[nodiscard]] double motion_quantile_px(const Vec3& delta) const {
    const MsckfOptions& f = options.filter;
    std::vector<double> motion_px;
    motion_px.reserve(residual_px.size());
    for (size_t i = 0; i < residual_px.size(); ++i) {
      motion_px.push_back(f.focal_px * (residual_px[i] - rot_jacobian[i] * delta).norm());
    }
    const double q = std::clamp(f.zupt_span_quantile, 0.0, 1.0);
    const auto k = std::min(motion_px.size() - 1,
                            static_cast<size_t>(q * static_cast<double>(motion_px.size())));
    const auto at = motion_px.begin() + static_cast<std::ptrdiff_t>(k);
    std::nth_element(motion_px.begin(), at, motion_px.end());
    return *at;
  }

  // Fills residual_px / rot_jacobian: each feature seen in `ref` and now, against where the
  // rotation R_cur_ref (camera frames) alone would have moved it.
  void derotated_residuals(const TrackedFrame& tracked, const SeenFrame& ref,
                           const Mat3& R_cur_ref) {
    residual_px.clear();
    rot_jacobian.clear();
    for (const FeatureObservation& o : tracked.features) {
      const auto it = ref.xy.find(o.id);
      if (it == ref.xy.end()) continue;
      const Vec3 d = R_cur_ref * Vec3(it->second.x(), it->second.y(), 1.0);
      if (d.z() < 1e-3) continue;
      const Vec2 p = d.head<2>() / d.z();
      residual_px.push_back(o.xy_norm - p);
      // Image motion of p under a small extra camera rotation δ (d → d + δ × d).
      Eigen::Matrix<double, 2, 3> J;
      J << -p.x() * p.y(), 1.0 + p.x() * p.x(), -p.y(), -(1.0 + p.y() * p.y()), p.x() * p.y(),
          p.x();
      rot_jacobian.push_back(J);
    }
  }

  // Normal equations of the camera rotation that best explains residual_px (Gauss-Newton on
  // rot_jacobian): A·δ = b.
  [[nodiscard]] std::pair<Mat3, Vec3> rotation_normal_equations() const {
    Mat3 A = Mat3::Zero();
    Vec3 b = Vec3::Zero();
    for (size_t i = 0; i < residual_px.size(); ++i) {
      A += rot_jacobian[i].transpose() * rot_jacobian[i];
      b += rot_jacobian[i].transpose() * residual_px[i];
    }
    return {A, b};
  }

  // Least-squares rotation of the span's residuals, shrunk to the gyro-bias uncertainty.
  [[nodiscard]] Vec3 bias_rotation(const SeenFrame& ref) const {
    const MsckfOptions& f = options.filter;
    if (!(f.zupt_bias_rotation_sigmas > 0.0) || !filter.initialized()) return Vec3::Zero();
    const double span_s = 1e-9 * static_cast<double>(filter.state().t_ns - ref.t_ns);
    const double bias_sigma =
        std::sqrt(std::max(0.0, filter.covariance().block<3, 3>(kBg, kBg).diagonal().maxCoeff()));
    const double max_rad = f.zupt_bias_rotation_sigmas * bias_sigma * std::max(0.0, span_s);
    if (!(max_rad > 0.0)) return Vec3::Zero();
    const auto [A, b] = rotation_normal_equations();
    Vec3 delta = A.ldlt().solve(b);
    if (!delta.allFinite()) return Vec3::Zero();
    if (delta.norm() > max_rad) delta *= max_rad / delta.norm();
    return delta;
  }

  // Still over one span, and over two (the stronger test that may force a ZUPT through its
  // gate); records this frame (the filter's predicted attitude) for the later ones.
  std::pair<bool, bool> still_over_span(const TrackedFrame& tracked) {
    const MsckfOptions& f = options.filter;
    const Mat3 R_world_cam = filter.state().R_world_body * camera.T_body_cam.linear();
    const auto span = static_cast<size_t>(std::max(1, f.zupt_span_frames));
    const auto one = span_motion_px(tracked, R_world_cam, span);
    const auto two = span_motion_px(tracked, R_world_cam, 2 * span);
    const bool still = one && *one < f.zupt_max_span_disparity_px;
    const bool long_still = still && two && *two < f.zupt_max_span_disparity_px;
    SeenFrame cur;
    cur.t_ns = filter.state().t_ns;
    cur.R_world_cam = R_world_cam;
    cur.R_raw = raw_attitude(cur.t_ns);
    if (!since_frame.empty()) {
      Vec3 f_sum = Vec3::Zero();
      for (const ImuSample& s : since_frame) f_sum += s.accel_m_s2;
      cur.f_body = f_sum / static_cast<double>(since_frame.size());
    }
    cur.xy.reserve(tracked.features.size());
    for (const FeatureObservation& o : tracked.features) cur.xy.emplace(o.id, o.xy_norm);
    seen.push_back(std::move(cur));
    while (seen.size() > 2 * span) seen.pop_front();
    return {still, long_still};
  }

  void add_raw_gyro(const ImuSample& s) {
    constexpr int64_t kKeepNs = 5'000'000'000;
    constexpr double kMaxGapS = 0.1;  // longer: the rotation in between is unknown
    RawAttitude next;
    next.t_ns = s.t_sample_ns;
    next.gyro_rad_s = s.gyro_rad_s;
    if (!raw_gyro.empty()) {
      const RawAttitude& last = raw_gyro.back();
      const double dt_s = 1e-9 * static_cast<double>(s.t_sample_ns - last.t_ns);
      if (dt_s > kMaxGapS) {
        raw_gyro.clear();  // `next` starts a new history at identity
      } else {
        next.R = last.R * exp_so3(0.5 * (last.gyro_rad_s + s.gyro_rad_s) * dt_s);
      }
    }
    raw_gyro.push_back(next);
    while (raw_gyro.size() > 2 && raw_gyro.front().t_ns < s.t_sample_ns - kKeepNs) {
      raw_gyro.pop_front();
    }
  }

  // The raw gyro's attitude at t_ns, interpolated between samples; nullopt outside the history.
  [[nodiscard]] std::optional<Mat3> raw_attitude(int64_t t_ns) const {
    if (raw_gyro.empty() || t_ns < raw_gyro.front().t_ns) return std::nullopt;
    const auto it = std::upper_bound(raw_gyro.begin(), raw_gyro.end(), t_ns,
                                     [](int64_t t, const RawAttitude& r) { return t < r.t_ns; });
    const RawAttitude& prev = *std::prev(it);
    if (it == raw_gyro.end()) {
      const double dt_s = 1e-9 * static_cast<double>(t_ns - prev.t_ns);
      if (dt_s > 0.02) return std::nullopt;
      return Mat3(prev.R * exp_so3(prev.gyro_rad_s * dt_s));
    }
    const double frac =
        static_cast<double>(t_ns - prev.t_ns) / static_cast<double>(it->t_ns - prev.t_ns);
    return Mat3(prev.R * exp_so3(frac * log_so3(prev.R.transpose() * it->R)));
  }

  // Gyro bias the image shows over the still span ending at this frame: the raw gyro's
  // rotation against the rotation the tracks made (the raw rate is the true rate plus the
  // bias). A still-init bias holding a slow turn of its window (a real path's sway) is
  // otherwise only corrected through the tilt it builds up, and a hover has no parallax for
  // that. A small translation looks like a rotation too: the update's noise allows for the
  // motion a still span may hide (rate_update_translation_px).
  bool rate_update(const TrackedFrame& tracked) {
    const MsckfOptions& f = options.filter;
    const auto span = static_cast<size_t>(std::max(1, f.zupt_span_frames));
    // Two spans: a hover's translation is bounded, the bias's rotation grows with the time.
    if (seen.size() < 2 * span) return false;
    const SeenFrame& cur = seen.back();
    const SeenFrame& ref = seen.front();
    if (!cur.R_raw || !ref.R_raw || !ref.f_body || !cur.f_body) return false;
    const double span_s = 1e-9 * static_cast<double>(cur.t_ns - ref.t_ns);
    if (!(span_s > 0.0)) return false;
    // A still image and a still gyro are also what a slow sideways start over a far, flat scene
    // looks like (its translation fits a rotation): the IMU saw that start, so the filter's
    // velocity must be consistent with rest.
    const Vec3& v = filter.state().v_world_m_s;
    const Mat3 S = filter.covariance().block<3, 3>(kVel, kVel) +
                   f.zupt_velocity_sigma_m_s * f.zupt_velocity_sigma_m_s * Mat3::Identity();
    if (v.dot(S.ldlt().solve(v)) > chi2_95(3)) return false;
    for (const ImuSample& s : since_frame) {
      // Fast turns: timing and rolling-shutter errors there are not the bias.
      if ((s.gyro_rad_s - filter.state().gyro_bias_rad_s).norm() > f.rate_update_max_gyro_rad_s) {
        return false;
      }
    }
    const Mat3& R_bc = camera.T_body_cam.linear();
    const Mat3 R_cur_ref = R_bc.transpose() * cur.R_raw->transpose() * *ref.R_raw * R_bc;
    derotated_residuals(tracked, ref, R_cur_ref);
    if (residual_px.size() < static_cast<size_t>(std::max(1, f.zupt_min_span_features))) {
      return false;
    }
    const auto [A, b] = rotation_normal_equations();
    const Eigen::LDLT<Mat3> ldlt(A);
    const Vec3 delta_cam = ldlt.solve(b);  // exp(δ) = true · raw-predicted⁻¹ (camera frame)
    if (!delta_cam.allFinite()) return false;
    const double pixel_norm = f.pixel_noise_px / f.focal_px;
    const double fit_var =
        2.0 * pixel_norm * pixel_norm * ldlt.solve(Mat3::Identity()).diagonal().maxCoeff();
    const double hidden = f.rate_update_translation_px / f.focal_px;
    const double sigma_rad_s = std::sqrt((fit_var + hidden * hidden) / (span_s * span_s) +
                                         f.gyro_noise_density * f.gyro_noise_density / span_s);
    // Rotating in place, the specific force turns with the body and nothing else: a start (or
    // a stop) of motion within the span shows as the rest, even where the image is fooled.
    const Mat3 R_cur_ref_body = R_bc * exp_so3(delta_cam) * R_cur_ref * R_bc.transpose();
    if ((*cur.f_body - R_cur_ref_body * *ref.f_body).norm() > f.zupt_max_mean_accel_m_s2) {
      return false;
    }
    return filter.gyro_bias_update(R_bc * delta_cam / span_s, sigma_rad_s);
  }

  // Static (still) or in-motion initialisation from the IMU window ending at t_ns.
  bool try_initialize(const TrackedFrame& tracked, int64_t t_ns) {
    const MsckfOptions& f = options.filter;
    const auto window_ns = static_cast<int64_t>(f.init_window_s * 1e9);
    std::vector<const ImuSample*> win;
    for (const ImuSample& s : imu) {
      if (s.t_sample_ns > t_ns - window_ns && s.t_sample_ns <= t_ns) win.push_back(&s);
    }
    if (win.size() < 10) return false;
    const int64_t span = win.back()->t_sample_ns - win.front()->t_sample_ns;
    if (static_cast<double>(span) < 0.8 * static_cast<double>(window_ns)) return false;
    Vec3 a_mean = Vec3::Zero();
    Vec3 w_mean = Vec3::Zero();
    for (const ImuSample* s : win) {
      a_mean += s->accel_m_s2;
      w_mean += s->gyro_rad_s;
    }
    const auto count = static_cast<double>(win.size());
    a_mean /= count;
    w_mean /= count;
    double a_var = 0.0;
    for (const ImuSample* s : win) a_var += (s->accel_m_s2 - a_mean).squaredNorm();
    const double a_std = std::sqrt(a_var / count);
    // An IMU cannot tell rest from a constant velocity; the image can. A cruise taken for rest
    // would start at v = 0 with a rest's confidence (a corridor joined at 1.4 m/s: scale 0.2).
    bool still = a_std < f.init_still_accel_std_m_s2 && w_mean.norm() < 0.05;
    // Rest the image cannot confirm (too few features seen across the window): a drone on a
    // dark pad, or a cruise over a featureless stretch, which reads exactly like rest to the
    // IMU. The IMU's means are the best guess, but with an in-motion start's sigmas, so a
    // cruise is not started at v = 0 with a rest's confidence.
    bool rest_unconfirmed = false;
    if (still) {
      const InitImageMotion image = init_image_motion(tracked, t_ns, window_ns);
      if (image.history_short) return false;  // the next frame can judge
      if (!image.moved_px) {
        rest_unconfirmed = true;
      } else if (*image.moved_px > f.zupt_max_span_disparity_px) {
        still = false;
      }
    }
    const bool rest_confirmed = still && !rest_unconfirmed;
    ImuState state;
    state.t_ns = t_ns;
    state.R_world_body = attitude_from_specific_force(a_mean);
    state.gyro_bias_rad_s = still ? w_mean : Vec3::Zero();
    double att = rest_confirmed ? f.init_attitude_sigma_rad : f.init_attitude_sigma_moving_rad;
    double vel = rest_confirmed ? f.init_velocity_sigma_m_s : f.init_velocity_sigma_moving_m_s;
    if (!still) {
      if (!f.dynamic_init) return false;
      // Give a still start the chance first: in motion only once two windows have passed.
      if (imu.empty() || t_ns - imu.front().t_sample_ns < 2 * window_ns) return false;
      // The accel mean is not gravity in motion, and v = 0 may be metres per second off: the
      // first feature update then pulls the state through the wrong minimum (a gyro bias of
      // 0.17 rad/s from a 1.5 m/s start over a floor). Solve both from the tracks when we can.
      const bool patient =
          !first_init_refusal_ns ||
          static_cast<double>(t_ns - *first_init_refusal_ns) < f.dynamic_init_patience_s * 1e9;
      if (f.dynamic_init_solve && patient) {
        const auto dyn_window_ns = static_cast<int64_t>(f.dynamic_init_window_s * 1e9);
        if (init_frames.empty() ||
            static_cast<double>(init_frames.back().t_ns - init_frames.front().t_ns) <
                0.8 * static_cast<double>(dyn_window_ns)) {
          return false;
        }
        const auto solved = solve_in_motion();
        if (!solved) {
          if (!first_init_refusal_ns) first_init_refusal_ns = t_ns;
          last_init_error = solved.error().message;
          return false;
        }
        const double k = f.dynamic_init_sigma_scale;
        ++solved_inits;
        last_init_error.clear();
        state.R_world_body = solved->R_world_body;
        state.v_world_m_s = solved->v_world_m_s;
        att = std::clamp(k * solved->attitude_sigma_rad, f.dynamic_init_min_attitude_sigma_rad,
                         f.init_attitude_sigma_moving_rad);
        vel = std::clamp(k * solved->velocity_sigma_m_s, f.dynamic_init_min_velocity_sigma_m_s,
                         f.init_velocity_sigma_moving_m_s);
      }
    }
    Mat15 P = Mat15::Zero();
    // Unconfirmed rest: the gyro mean may be a slow turn as much as the bias.
    const double bg = rest_confirmed ? f.init_still_gyro_bias_sigma_rad_s
                      : still        ? std::max(f.init_gyro_bias_sigma_rad_s, w_mean.norm())
                                     : f.init_gyro_bias_sigma_rad_s;
    if (rest_unconfirmed) ++unconfirmed_still_inits;
    P.block<3, 3>(kTheta, kTheta).diagonal() << att * att, att * att,
        f.init_yaw_sigma_rad * f.init_yaw_sigma_rad;
    P.block<3, 3>(kPos, kPos) =
        f.init_position_sigma_m * f.init_position_sigma_m * Mat3::Identity();
    P.block<3, 3>(kVel, kVel) = vel * vel * Mat3::Identity();
    P.block<3, 3>(kBg, kBg) = bg * bg * Mat3::Identity();
    P.block<3, 3>(kBa, kBa) =
        f.init_accel_bias_sigma_m_s2 * f.init_accel_bias_sigma_m_s2 * Mat3::Identity();
    filter.initialize(state, P);
    init_frames.clear();
    // The filter starts at t_ns: samples up to it are spent.
    std::vector<ImuSample> up_to;
    while (!imu.empty() && imu.front().t_sample_ns <= t_ns) {
      up_to.push_back(imu.front());
      imu.pop_front();
    }
    filter.propagate(up_to, t_ns);
    return true;
  }

  // What the image says about the init window: moved_px when it can judge; history_short
  // when it cannot judge yet (the first frame, or frames from before the IMU's first sample):
  // wait for the next frame rather than judge blind.
  struct InitImageMotion {
    std::optional<double> moved_px;  ///< image motion [px]; nullopt: too few features to judge
    bool history_short{false};       ///< no earlier frame the raw gyro covers yet
  };

  // The image motion [px] over the init window as the ZUPT's span test judges it: the raw
  // gyro's rotation removed, and as much more as a still init's bias uncertainty allows,
  // fitted to the image (the window may hold a slow turn the bias will take). No motion with
  // too few features seen at both ends.
  [[nodiscard]] InitImageMotion init_image_motion(const TrackedFrame& tracked, int64_t t_ns,
                                                  int64_t window_ns) {
    const MsckfOptions& f = options.filter;
    auto ref = std::find_if(init_frames.begin(), init_frames.end(),
                            [&](const InitFrame& x) { return x.t_ns >= t_ns - window_ns; });
    // A camera slower than the window has no earlier frame inside it: take the newest before.
    if (ref != init_frames.begin() && (ref == init_frames.end() || ref->t_ns >= t_ns)) --ref;
    if (ref == init_frames.end() || ref->t_ns >= t_ns) return {std::nullopt, true};
    const auto R_ref = raw_attitude(ref->t_ns);
    const auto R_cur = raw_attitude(t_ns);
    if (!R_ref || !R_cur) {
      // A camera that started before the IMU: the window slides past those frames.
      return {std::nullopt, raw_gyro.empty() || ref->t_ns < raw_gyro.front().t_ns};
    }
    SeenFrame before;
    before.xy.reserve(ref->features.size());
    for (const auto& [id, xy_ref] : ref->features) before.xy.emplace(id, xy_ref);
    const Mat3& R_bc = camera.T_body_cam.linear();
    derotated_residuals(tracked, before, R_bc.transpose() * R_cur->transpose() * *R_ref * R_bc);
    if (residual_px.size() < static_cast<size_t>(std::max(1, f.zupt_min_span_features))) {
      return {};
    }
    const double span_s = 1e-9 * static_cast<double>(t_ns - ref->t_ns);
    const double max_rad =
        f.init_image_rotation_sigmas * f.init_still_gyro_bias_sigma_rad_s * span_s;
    const auto [A, b] = rotation_normal_equations();
    Vec3 delta = A.ldlt().solve(b);
    if (!delta.allFinite()) delta.setZero();
    if (delta.norm() > max_rad) delta *= max_rad / std::max(delta.norm(), 1e-12);
    return {motion_quantile_px(delta), false};
  }

  // Velocity and attitude from the frames before init and the IMU under them.
  [[nodiscard]] Result<DynamicInitResult> solve_in_motion() const {
    const MsckfOptions& f = options.filter;
    const std::vector<InitFrame> frames(init_frames.begin(), init_frames.end());
    std::vector<ImuSample> window;
    for (const ImuSample& s : imu) {
      if (s.t_sample_ns >= frames.front().t_ns - 100'000'000) window.push_back(s);
    }
    DynamicInitOptions o;
    o.gravity_m_s2 = f.gravity_m_s2;
    o.pixel_sigma_norm = f.pixel_noise_px / f.focal_px;
    return solve_dynamic_init(frames, window, camera.T_body_cam, o);
  }

  // Keeps the frames the in-motion solve may use (the last dynamic_init_window_s).
  void remember_init_frame(const TrackedFrame& tracked, int64_t t_imu_ns) {
    InitFrame frame;
    frame.t_ns = t_imu_ns;
    frame.features.reserve(tracked.features.size());
    for (const FeatureObservation& o : tracked.features)
      frame.features.emplace_back(o.id, o.xy_norm);
    init_frames.push_back(std::move(frame));
    const auto keep_ns = static_cast<int64_t>(options.filter.dynamic_init_window_s * 1e9);
    while (!init_frames.empty() && init_frames.front().t_ns < t_imu_ns - keep_ns) {
      init_frames.pop_front();
    }
  }

  // Propagates to the frame's IMU time; returns the gyro-predicted camera rotation prev → cur.
  std::optional<Mat3> prepare(int64_t t_imu_ns) {
    since_frame.clear();
    if (!filter.initialized()) return std::nullopt;
    const Mat3 R_prev = filter.state().R_world_body;
    while (!imu.empty() && imu.front().t_sample_ns <= t_imu_ns) {
      since_frame.push_back(imu.front());
      imu.pop_front();
    }
    // The queue is time-ordered and propagate() stops at the first sample past the frame (it
    // interpolates towards it), so that sample is all it needs beyond the consumed ones.
    const bool lookahead = !imu.empty();
    if (lookahead) since_frame.push_back(imu.front());
    filter.propagate(since_frame, t_imu_ns);
    if (lookahead) since_frame.pop_back();
    const Mat3& R_bc = camera.T_body_cam.linear();
    return Mat3(R_bc.transpose() * filter.state().R_world_body.transpose() * R_prev * R_bc);
  }

  std::optional<VioEstimate> finish(const TrackedFrame& tracked, int64_t t_imu_ns) {
    ++frame_id;
    if (!filter.initialized()) {
      remember_init_frame(tracked, t_imu_ns);
      if (!try_initialize(tracked, t_imu_ns)) {
        trim_imu(t_imu_ns);
        return std::nullopt;
      }
    }
    bool zupt = false;
    const auto [image_still, image_long_still] = still_over_span(tracked);
    if (options.filter.rate_update &&
        ++frames_since_rate >= 2 * std::max(1, options.filter.zupt_span_frames) &&
        image_long_still) {
      rate_update(tracked);
      frames_since_rate = 0;  // spans that do not overlap: their errors are independent
    }
    if (options.filter.zupt && !tracked.features.empty() && frame_id > 1 &&
        tracked.mean_parallax_px < options.filter.zupt_max_disparity_px && image_still) {
      const bool force =
          image_long_still && zupt_gate_refusals >= std::max(1, options.filter.zupt_force_after);
      zupt = filter.zero_velocity_update(since_frame, force);
      const bool gate_refused = !zupt && filter.stats().zupt_refused == ZuptRefusal::kGate;
      zupt_gate_refusals = gate_refused ? zupt_gate_refusals + 1 : 0;
    } else {
      zupt_gate_refusals = 0;
    }
    // No clone is taken during a still spell, so the window still holds the ones from before
    // it, tied to the present by the ZUPTs' "no motion". A creep below the span test (a slow
    // start: 0.1 m in 5 s) makes that tie wrong in one direction for seconds, which the
    // per-frame ZUPT noise does not admit: the first updates after the spell would pin the
    // velocity to the ZUPTs' rest, confidently. If the image moved over the whole spell, the
    // spell's end lets those clones go; a hover that stayed put keeps them (its anchor). The
    // bounds come from the hover test: its spells of 5 s and more moved ≤ 3.5 px, its shorter
    // ones up to 6.2 px (2.1 s); the corridor's 9 s creep moved 9.2-9.6 px.
    if (zupt) {
      if (zupt_run++ == 0 && !seen.empty()) spell_start = seen.back();
    } else {
      if (options.filter.zupt_release_clones && spell_start &&
          zupt_run >= std::max(1, options.filter.zupt_release_min_frames)) {
        const Mat3 R_world_cam = filter.state().R_world_body * camera.T_body_cam.linear();
        const auto moved = motion_since_px(tracked, R_world_cam, *spell_start);
        if (moved && *moved > options.filter.zupt_release_motion_px) {
          filter.marginalize_all_clones();
          ++released_spells;
        }
      }
      zupt_run = 0;
      spell_start.reset();
    }
    // The window's time span is what makes scale observable (the IMU's double integral against
    // the parallax); cloning every Nth frame stretches it at the same cost.
    // A downward camera low over the floor sees its tracks leave within a few frames: there
    // the image motion, not the time, says when the next clone is due.
    bool clone_added = false;
    parallax_since_clone_px += tracked.mean_parallax_px;
    if (!zupt && (++frames_since_clone >= std::max(1, options.filter.clone_every_frames) ||
                  parallax_since_clone_px >= options.filter.clone_parallax_px)) {
      filter.augment(frame_id);
      frames_since_clone = 0;
      parallax_since_clone_px = 0.0;
      clone_added = true;
    }
    ids.clear();
    xy.clear();
    for (const FeatureObservation& f : tracked.features) {
      ids.push_back(f.id);
      xy.push_back(f.xy_norm);
    }
    filter.update_features(frame_id, ids, xy, clone_added);
    if (last_range) {
      const double age_s = std::abs(static_cast<double>(t_imu_ns - last_range->t_sample_ns)) * 1e-9;
      if (age_s <= options.filter.range_max_age_s) filter.range_update(*last_range);
      last_range.reset();
    }
    VioEstimate est = estimate(static_cast<int>(tracked.features.size()));
    est.zero_velocity = zupt;
    est.image_still = image_still;
    if (filter.check_divergence() != Divergence::kNone) {
      est.state = EstimatorState::kFailed;
      ++reset_counter;
      est.reset_counter = reset_counter;
      clear();
    }
    return est;
  }

  // Keeps only the init window of not-yet-consumed IMU while uninitialised.
  void trim_imu(int64_t t_ns) {
    // ... and what the in-motion solve needs under its frames.
    const double keep_s =
        std::max(4.0 * options.filter.init_window_s, options.filter.dynamic_init_window_s + 0.2);
    const auto keep_ns = static_cast<int64_t>(keep_s * 1e9);
    while (!imu.empty() && imu.front().t_sample_ns < t_ns - keep_ns) imu.pop_front();
  }

  [[nodiscard]] VioEstimate estimate(int feature_count) const {
    const ImuState& s = filter.state();
    const MatX& P = filter.covariance();
    VioEstimate e;
    e.t_ns = s.t_ns;
    e.T_world_body.linear() = s.R_world_body;
    e.T_world_body.translation() = s.p_world_m;
    e.v_world_m_s = s.v_world_m_s;
    e.pose_covariance.topLeftCorner<3, 3>() = P.block<3, 3>(kPos, kPos);
    e.pose_covariance.topRightCorner<3, 3>() = P.block<3, 3>(kPos, kTheta);
    e.pose_covariance.bottomLeftCorner<3, 3>() = P.block<3, 3>(kTheta, kPos);
    e.pose_covariance.bottomRightCorner<3, 3>() = P.block<3, 3>(kTheta, kTheta);
    e.velocity_covariance = P.block<3, 3>(kVel, kVel);
    e.feature_count = feature_count;
    e.reset_counter = reset_counter;
    e.gyro_bias_rad_s = s.gyro_bias_rad_s;
    e.accel_bias_m_s2 = s.accel_bias_m_s2;
    const FilterStats& st = filter.stats();
    if (filter.starved_frames() >= options.filter.degraded_starved_frames) {
      e.state = EstimatorState::kDegraded;
    } else if (st.feature_updates + st.zupt_updates >= options.filter.converged_after_updates &&
               std::sqrt(e.velocity_covariance.diagonal().maxCoeff()) <=
                   options.filter.converged_max_velocity_sigma_m_s) {
      e.state = EstimatorState::kConverged;
    } else {
      e.state = EstimatorState::kConverging;
    }
    return e;
  }
};

Result<VioEngine> VioEngine::create(const VioOptions& options, const CameraCalibration& camera) {
  if (!(camera.fx > 0.0) || !(camera.fy > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "vio camera: focal length must be > 0, got {} {}",
                camera.fx, camera.fy);
  }
  if (camera.width <= 0 || camera.height <= 0) {
    return fail(ErrorCode::kInvalidArgument, "vio camera: image size must be > 0, got {}x{}",
                camera.width, camera.height);
  }
  const MsckfOptions& f = options.filter;
  if (f.max_clones < 2) {
    return fail(ErrorCode::kInvalidArgument, "vio filter.max_clones: must be >= 2, got {}",
                f.max_clones);
  }
  if (f.min_track_length < 2 || f.min_track_length > f.max_clones + 1) {
    return fail(ErrorCode::kInvalidArgument,
                "vio filter.min_track_length: must be in [2, max_clones + 1], got {}",
                f.min_track_length);
  }
  if (!(f.pixel_noise_px > 0.0) || !(f.gyro_noise_density > 0.0) ||
      !(f.accel_noise_density > 0.0) || !(f.gravity_m_s2 > 0.0)) {
    return fail(ErrorCode::kInvalidArgument,
                "vio filter: pixel_noise_px, noise densities and gravity must be > 0");
  }
  if (!(f.init_window_s > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "vio filter.init_window_s: must be > 0, got {}",
                f.init_window_s);
  }
  if (!(f.unresolved_baseline_sigmas >= 0.0) || !(f.unresolved_baseline_max_noise_sigmas >= 0.0)) {
    return fail(ErrorCode::kInvalidArgument,
                "vio filter: unresolved_baseline_sigmas and its noise cap must be >= 0, got {} {}",
                f.unresolved_baseline_sigmas, f.unresolved_baseline_max_noise_sigmas);
  }
  if (!(f.ground_plane_member_band > 0.0 && f.ground_plane_member_band < 0.5) ||
      !(f.ground_plane_member_parallax > 0.0) || f.ground_plane_member_min_tracks < 1) {
    return fail(ErrorCode::kInvalidArgument,
                "vio filter: ground_plane_member_band must be in (0, 0.5), got {}; "
                "ground_plane_member_parallax > 0, got {}; ground_plane_member_min_tracks >= 1, "
                "got {}",
                f.ground_plane_member_band, f.ground_plane_member_parallax,
                f.ground_plane_member_min_tracks);
  }
  if (f.update_iterations < 1 || f.update_iterations > 10) {
    return fail(ErrorCode::kInvalidArgument, "vio filter.update_iterations: must be 1..10, got {}",
                f.update_iterations);
  }
  if (!(f.dynamic_init_patience_s >= 0.0)) {
    return fail(ErrorCode::kInvalidArgument,
                "vio filter.dynamic_init_patience_s: must be >= 0, got {}",
                f.dynamic_init_patience_s);
  }
  if (!(f.converged_max_velocity_sigma_m_s > 0.0)) {
    return fail(ErrorCode::kInvalidArgument,
                "vio filter.converged_max_velocity_sigma_m_s: must be > 0, got {}",
                f.converged_max_velocity_sigma_m_s);
  }
  VioOptions resolved = options;
  resolved.filter.focal_px = 0.5 * (camera.fx + camera.fy);
  return VioEngine(std::make_unique<Impl>(resolved, camera));
}

VioEngine::VioEngine(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VioEngine::VioEngine(VioEngine&&) noexcept = default;
VioEngine& VioEngine::operator=(VioEngine&&) noexcept = default;
VioEngine::~VioEngine() = default;

void VioEngine::add_imu(const ImuSample& sample) {
  if (!sample.gyro_rad_s.allFinite() || !sample.accel_m_s2.allFinite()) return;
  if (!impl_->imu.empty() && sample.t_sample_ns <= impl_->imu.back().t_sample_ns) return;
  if (impl_->filter.initialized() && sample.t_sample_ns <= impl_->filter.state().t_ns) return;
  impl_->imu.push_back(sample);
  impl_->add_raw_gyro(sample);
}

void VioEngine::add_range(const RangeReading& reading) {
  if (reading.valid) impl_->last_range = reading;
}

std::optional<VioEstimate> VioEngine::add_frame(const Frame& frame) {
  return add_frame(frame, {});
}

std::optional<VioEstimate> VioEngine::add_frame(const Frame& frame,
                                                const std::function<void(TrackedFrame&)>& inspect) {
  const int64_t t_imu = imu_time_ns(frame.t_exposure_ns);
  if (impl_->filter.initialized() && t_imu <= impl_->filter.state().t_ns) return std::nullopt;
  const std::optional<Mat3> R_cur_prev_cam = impl_->prepare(t_imu);
  TrackedFrame tracked = impl_->tracker.track(frame.gray, frame.t_exposure_ns, R_cur_prev_cam);
  if (inspect) inspect(tracked);
  return impl_->finish(tracked, t_imu);
}

std::optional<VioEstimate> VioEngine::add_tracked(const TrackedFrame& tracked) {
  const int64_t t_imu = imu_time_ns(tracked.t_cam_ns);
  if (impl_->filter.initialized() && t_imu <= impl_->filter.state().t_ns) return std::nullopt;
  impl_->prepare(t_imu);
  return impl_->finish(tracked, t_imu);
}

void VioEngine::reset() {
  impl_->clear();
  impl_->imu.clear();
  impl_->raw_gyro.clear();
  ++impl_->reset_counter;
}

int64_t VioEngine::imu_time_ns(int64_t t_cam_ns) const {
  return t_cam_ns + impl_->shift_ns;
}

int VioEngine::reset_counter() const {
  return impl_->reset_counter;
}

const MsckfFilter& VioEngine::filter() const {
  return impl_->filter;
}

const std::string& VioEngine::last_init_error() const {
  return impl_->last_init_error;
}

int VioEngine::solved_inits() const {
  return impl_->solved_inits;
}

int VioEngine::unconfirmed_still_inits() const {
  return impl_->unconfirmed_still_inits;
}

int VioEngine::released_still_spells() const {
  return impl_->released_spells;
}

}  // namespace vn::vio
