#include "vio/dynamic_init.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>

#include "core/time.hpp"
#include "vio/msckf.hpp"

namespace vn::vio {
namespace {

using Vec6 = Eigen::Matrix<double, 6, 1>;

// The IMU integrated from the first frame, in the first frame's body axes (not rotating with
// the body): rotation, and the specific force's single and double integrals.
struct Preintegrated {
  Mat3 R_0k{Mat3::Identity()};
  Vec3 beta{Vec3::Zero()};   // ∫ R f dt
  Vec3 alpha{Vec3::Zero()};  // ∫∫ R f dt²
};

// Gyro and accel at t, linear between the samples around it (t inside the samples' span).
std::pair<Vec3, Vec3> imu_at(const std::vector<ImuSample>& imu, int64_t t_ns) {
  const auto it = std::lower_bound(imu.begin(), imu.end(), t_ns,
                                   [](const ImuSample& s, int64_t t) { return s.t_sample_ns < t; });
  if (it == imu.begin()) return {it->gyro_rad_s, it->accel_m_s2};
  if (it == imu.end()) return {imu.back().gyro_rad_s, imu.back().accel_m_s2};
  const ImuSample& a = *(it - 1);
  const ImuSample& b = *it;
  const double u = static_cast<double>(t_ns - a.t_sample_ns) /
                   static_cast<double>(std::max<int64_t>(1, b.t_sample_ns - a.t_sample_ns));
  return {a.gyro_rad_s + u * (b.gyro_rad_s - a.gyro_rad_s),
          a.accel_m_s2 + u * (b.accel_m_s2 - a.accel_m_s2)};
}

// The samples and the frame times integrated together, each step as the filter propagates
// (integrate_imu with the step's mean rate and force), gravity left out: the solve finds it.
std::vector<Preintegrated> preintegrate(const std::vector<ImuSample>& imu,
                                        const std::vector<int64_t>& t_frames_ns) {
  std::vector<int64_t> times(t_frames_ns);
  for (const ImuSample& s : imu) {
    if (s.t_sample_ns > t_frames_ns.front() && s.t_sample_ns < t_frames_ns.back()) {
      times.push_back(s.t_sample_ns);
    }
  }
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end()), times.end());
  std::vector<Preintegrated> out;
  out.reserve(t_frames_ns.size());
  ImuState cur;  // identity, at rest at the origin: the first frame's axes
  auto [w_prev, f_prev] = imu_at(imu, times.front());
  size_t next_frame = 0;
  for (size_t i = 0; i < times.size(); ++i) {
    if (i > 0) {
      const double dt = 1e-9 * static_cast<double>(times[i] - times[i - 1]);
      const auto [w, f] = imu_at(imu, times[i]);
      cur = integrate_imu(cur, 0.5 * (w_prev + w), 0.5 * (f_prev + f), dt, 0.0);
      w_prev = w;
      f_prev = f;
    }
    while (next_frame < t_frames_ns.size() && t_frames_ns[next_frame] == times[i]) {
      out.push_back({cur.R_world_body, cur.v_world_m_s, cur.p_world_m});
      ++next_frame;
    }
  }
  return out;
}

// One feature as a depth λ along its first (anchor) ray: f = c_a + λ·b_a. Each later
// observation k gives two rows lam·λ + a·x = rhs of w·(f − c_k) = 0 (w: the image rows
// (e1 − x·e3)ᵀ R_ckᵀ), x = [v0; g0]. The anchor keeps the fit from shrinking the scene towards
// the cameras, which three free coordinates per point do under noise (depth-scaled algebraic
// errors).
struct FeatureRows {
  std::vector<double> lam;
  std::vector<Vec6> a;
  std::vector<double> rhs;
  std::vector<int> frame;        // which frame each row came from
  std::vector<int> axis;         // image x (0) or y (1)
  std::vector<double> measured;  // that coordinate as seen
  Vec3 b_a{Vec3::Zero()};        // anchor ray (camera z = 1) in first-frame axes
  Vec3 c_a_known{Vec3::Zero()};
  double t_a{0.0};
};

// min xᵀHx − 2bᵀx (x = [v0; g0]) with |g0| = G: the gravity's magnitude is known, and under a
// constant acceleration it is what fixes the scale (the trajectory and the points scale
// together otherwise). g0 by the secular equation of the 3×3 problem left once v0 is
// eliminated; lambda is its multiplier (≤ that problem's smallest eigenvalue).
struct GravitySolution {
  Vec6 x{Vec6::Zero()};
  double lambda{0.0};
  Mat3 H_g{Mat3::Zero()};  // the 3×3 problem: H_g g = b_g unconstrained
  Vec3 b_g{Vec3::Zero()};
};
std::optional<GravitySolution> solve_with_gravity_norm(const Mat6& H, const Vec6& b, double G) {
  const Mat3 H_vv = H.topLeftCorner<3, 3>();
  const Eigen::SelfAdjointEigenSolver<Mat3> vv_eig(H_vv);
  if (vv_eig.info() != Eigen::Success ||
      !(vv_eig.eigenvalues()(0) > 1e-12 * vv_eig.eigenvalues()(2))) {
    return std::nullopt;
  }
  const Eigen::LDLT<Mat3> vv(H_vv);
  const Mat3 H_vg = H.topRightCorner<3, 3>();
  GravitySolution out;
  out.H_g = H.bottomRightCorner<3, 3>() - H_vg.transpose() * vv.solve(H_vg);
  out.H_g = 0.5 * (out.H_g + out.H_g.transpose());
  out.b_g = b.tail<3>() - H_vg.transpose() * vv.solve(b.head<3>());
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(out.H_g);
  if (eig.info() != Eigen::Success) return std::nullopt;
  const Vec3& lam = eig.eigenvalues();
  const Vec3 c = eig.eigenvectors().transpose() * out.b_g;
  auto norm_at = [&](double l) {
    double sum = 0.0;
    for (int i = 0; i < 3; ++i) sum += std::pow(c(i) / (lam(i) - l), 2);
    return std::sqrt(sum);
  };
  // |g(l)| grows monotonically towards the smallest eigenvalue; below lo it is < G.
  double hi = lam(0);
  double lo = lam(0) - out.b_g.norm() / G - 1e-12;
  const double eps = 1e-12 * std::max(1.0, std::abs(lam(2)));
  if (!(norm_at(hi - eps) >= G)) return std::nullopt;  // the hard case: direction ambiguous
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    (norm_at(mid) < G ? lo : hi) = mid;
  }
  out.lambda = 0.5 * (lo + hi);
  Vec3 y;
  for (int i = 0; i < 3; ++i) y(i) = c(i) / (lam(i) - out.lambda);
  Vec3 g = eig.eigenvectors() * y;
  g *= G / g.norm();
  out.x << vv.solve(b.head<3>() - H_vg * g), g;
  return out;
}

}  // namespace

Mat3 attitude_from_specific_force(const Vec3& f_body) {
  const Vec3 z = f_body.normalized();
  Vec3 x = Vec3::UnitX() - Vec3::UnitX().dot(z) * z;
  if (x.norm() < 1e-3) x = Vec3::UnitY() - Vec3::UnitY().dot(z) * z;  // nose straight up
  x.normalize();
  const Vec3 y = z.cross(x);
  Mat3 R_body_world;
  R_body_world.col(0) = x;
  R_body_world.col(1) = y;
  R_body_world.col(2) = z;
  return R_body_world.transpose();
}

Result<DynamicInitResult> solve_dynamic_init(const std::vector<InitFrame>& frames,
                                             const std::vector<ImuSample>& imu,
                                             const Iso3& T_body_cam,
                                             const DynamicInitOptions& options) {
  if (frames.size() < 3) {
    return fail(ErrorCode::kInvalidArgument, "dynamic init: {} frames, needs >= 3", frames.size());
  }
  // A driver may deliver a frame a sample or two before the IMU reaching its time: the last
  // sample is held over that gap, as the filter's propagation holds it.
  const int64_t hold_ns = s_to_ns(std::max(0.0, options.max_imu_hold_s));
  if (imu.size() < 2 || imu.front().t_sample_ns > frames.front().t_ns ||
      imu.back().t_sample_ns + hold_ns < frames.back().t_ns) {
    return fail(ErrorCode::kInvalidArgument, "dynamic init: the IMU does not cover the frames");
  }
  std::vector<int64_t> t_frames;
  t_frames.reserve(frames.size());
  for (const InitFrame& f : frames) t_frames.push_back(f.t_ns);
  if (!std::is_sorted(t_frames.begin(), t_frames.end()) ||
      std::adjacent_find(t_frames.begin(), t_frames.end()) != t_frames.end()) {
    return fail(ErrorCode::kInvalidArgument, "dynamic init: frame times not increasing");
  }
  const std::vector<Preintegrated> pre = preintegrate(imu, t_frames);
  const Mat3& R_bc = T_body_cam.linear();
  const Vec3 p_bc = T_body_cam.translation();

  // Tracks: feature id → (frame index, xy).
  std::map<uint64_t, std::vector<std::pair<int, Vec2>>> tracks;
  for (size_t k = 0; k < frames.size(); ++k) {
    for (const auto& [id, xy] : frames[k].features) {
      tracks[id].emplace_back(static_cast<int>(k), xy);
    }
  }
  std::vector<FeatureRows> features;
  for (const auto& [id, obs] : tracks) {
    if (static_cast<int>(obs.size()) < std::max(2, options.min_observations)) continue;
    FeatureRows fr;
    double spread = 0.0;
    Vec3 ray_a = Vec3::Zero();
    for (size_t o = 0; o < obs.size(); ++o) {
      const auto& [k, xy] = obs[o];
      const double t = 1e-9 * static_cast<double>(t_frames[static_cast<size_t>(k)] - t_frames[0]);
      const Preintegrated& p = pre[static_cast<size_t>(k)];
      const Mat3 R_0c = p.R_0k * R_bc;
      const Vec3 c_known = p.alpha + p.R_0k * p_bc;
      const Vec3 b = R_0c * Vec3(xy.x(), xy.y(), 1.0);
      if (o == 0) {
        fr.b_a = b;
        fr.c_a_known = c_known;
        fr.t_a = t;
        ray_a = b.normalized();
        continue;
      }
      const double angle = std::acos(std::clamp(b.normalized().dot(ray_a), -1.0, 1.0));
      spread = std::max(spread, angle);
      // The rows' coefficients hold the measured rays: where the parallax to the anchor is
      // not well above the image noise, that noise shrinks the solution towards zero velocity
      // (least squares with noisy regressors). Such rows say little anyway.
      if (angle < options.min_parallax_rad) continue;
      const Eigen::RowVector3d wx =
          (Vec3::UnitX() - xy.x() * Vec3::UnitZ()).transpose() * R_0c.transpose();
      const Eigen::RowVector3d wy =
          (Vec3::UnitY() - xy.y() * Vec3::UnitZ()).transpose() * R_0c.transpose();
      for (int axis = 0; axis < 2; ++axis) {
        const Eigen::RowVector3d& w = axis == 0 ? wx : wy;
        fr.axis.push_back(axis);
        fr.measured.push_back(xy(axis));
        Vec6 a_row;
        a_row << (fr.t_a - t) * w.transpose(), 0.5 * (fr.t_a * fr.t_a - t * t) * w.transpose();
        fr.lam.push_back(w.dot(fr.b_a));
        fr.a.push_back(a_row);
        fr.rhs.push_back(w.dot(c_known - fr.c_a_known));
        fr.frame.push_back(k);
      }
    }
    if (spread < options.min_parallax_rad) continue;
    features.push_back(std::move(fr));
  }
  if (static_cast<int>(features.size()) < options.min_features) {
    return fail(ErrorCode::kUnavailable,
                "dynamic init: {} features with {} observations and {:.3f} rad of parallax, "
                "needs {}",
                features.size(), options.min_observations, options.min_parallax_rad,
                options.min_features);
  }
  // The longest tracks say the most; bound the count.
  std::sort(features.begin(), features.end(),
            [](const FeatureRows& a, const FeatureRows& b) { return a.a.size() > b.a.size(); });
  if (features.size() > static_cast<size_t>(std::max(1, options.max_features))) {
    features.resize(static_cast<size_t>(std::max(1, options.max_features)));
  }

  // First the algebraic rows (linear, but biased under noise: depth-scaled, noisy coefficients),
  // then Gauss–Newton on the image error from there.
  Vec6 x = Vec6::Zero();
  Mat6 H = Mat6::Zero();
  std::vector<double> depth_a(features.size(), 0.0);
  double rss = 0.0;
  int rows = 0;
  GravitySolution gravity;
  // A feature whose point lands behind a camera (or at no depth) has no parallax worth the name
  // under this solution: it leaves the next pass rather than pull the others.
  std::vector<char> active(features.size(), 1);
  double free_gravity_m_s2 = std::numeric_limits<double>::quiet_NaN();  // unconstrained, pass 0
  constexpr int kPasses = 6;  // one algebraic, then Gauss–Newton
  constexpr double kMinDepthM = 0.1;
  constexpr double kMaxDepthM = 200.0;
  for (int pass = 0; pass < kPasses; ++pass) {
    if (std::count(active.begin(), active.end(), 1) < options.min_features) {
      return fail(ErrorCode::kUnavailable,
                  "dynamic init: too few features keep a positive depth ({} of {}, needs {}); "
                  "the window alone says gravity {:.2f} m/s^2",
                  std::count(active.begin(), active.end(), 1), features.size(),
                  options.min_features, free_gravity_m_s2);
    }
    H.setZero();
    Vec6 g = Vec6::Zero();
    std::vector<double> btb(features.size(), 0.0);
    std::vector<Vec6> bta(features.size(), Vec6::Zero());
    std::vector<double> btb_rhs(features.size(), 0.0);
    for (size_t j = 0; j < features.size(); ++j) {
      if (!active[j]) continue;
      const FeatureRows& fr = features[j];
      Mat6 AtA = Mat6::Zero();
      Vec6 Atb = Vec6::Zero();
      for (size_t i = 0; i < fr.a.size(); ++i) {
        const double l = fr.lam[i];
        const Vec6& a_row = fr.a[i];
        const double rhs = fr.rhs[i];
        btb[j] += l * l;
        bta[j] += l * a_row;
        btb_rhs[j] += l * rhs;
        AtA += a_row * a_row.transpose();
        Atb += a_row * rhs;
      }
      if (!(btb[j] > 0.0)) {
        active[j] = 0;
        continue;
      }
      H += AtA - bta[j] * bta[j].transpose() / btb[j];
      g += Atb - bta[j] * btb_rhs[j] / btb[j];
    }
    auto solution = solve_with_gravity_norm(H, g, options.gravity_m_s2);
    if (!solution) {
      return fail(ErrorCode::kUnavailable,
                  "dynamic init: velocity and gravity not observable from this window");
    }
    x = solution->x;
    gravity = *solution;
    if (pass == 0) free_gravity_m_s2 = H.ldlt().solve(g).tail<3>().norm();
    // Back-substitute the depths; relinearize every row about this solution (Gauss–Newton on
    // the image error: its coefficients hold predicted rays, not the noisy measured ones).
    rss = 0.0;
    rows = 0;
    for (size_t j = 0; j < features.size(); ++j) {
      if (!active[j]) continue;
      FeatureRows& fr = features[j];
      depth_a[j] = (btb_rhs[j] - bta[j].dot(x)) / btb[j];
      if (!(depth_a[j] > kMinDepthM && depth_a[j] < kMaxDepthM)) active[j] = 0;
      for (size_t i = 0; i < fr.a.size(); ++i) {
        const double e = fr.lam[i] * depth_a[j] + fr.a[i].dot(x) - fr.rhs[i];
        if (pass == kPasses - 1) {
          rss += e * e;
          ++rows;
        }
        const auto k = static_cast<size_t>(fr.frame[i]);
        const double t = 1e-9 * static_cast<double>(t_frames[k] - t_frames[0]);
        const Preintegrated& p = pre[k];
        const Mat3 R_0c = p.R_0k * R_bc;
        const double dt = fr.t_a - t;
        const double dt2 = 0.5 * (fr.t_a * fr.t_a - t * t);
        const Vec3 d = x.head<3>() * dt + x.tail<3>() * dt2 + fr.c_a_known -
                       (p.alpha + p.R_0k * p_bc) + depth_a[j] * fr.b_a;
        const Vec3 P = R_0c.transpose() * d;
        if (!(P.z() > kMinDepthM && P.z() < kMaxDepthM)) {
          active[j] = 0;
          continue;
        }
        const int axis = fr.axis[i];
        const double predicted = P(axis) / P.z();
        const Vec3 u = R_0c * ((Vec3::Unit(axis) - predicted * Vec3::UnitZ()) / P.z());
        fr.lam[i] = u.dot(fr.b_a);
        fr.a[i] << dt * u, dt2 * u;
        fr.rhs[i] = fr.a[i].dot(x) + fr.lam[i] * depth_a[j] - (predicted - fr.measured[i]);
      }
    }
  }
  const auto used = static_cast<int>(std::count(active.begin(), active.end(), 1));
  const int dof = rows - 6 - used;
  const double rms = std::sqrt(rss / std::max(1, rows));
  if (!(rms < options.max_rms_norm)) {
    return fail(ErrorCode::kUnavailable,
                "dynamic init: tracks fit the IMU motion to {:.4f} (normalized), worse than {}",
                rms, options.max_rms_norm);
  }
  const double sigma2 =
      std::max(options.pixel_sigma_norm * options.pixel_sigma_norm, rss / std::max(1, dof));
  const double G = options.gravity_m_s2;
  const Vec3 g0 = x.tail<3>();
  const Vec3 v0 = x.head<3>();
  // Where the window says |g| by itself (not a constant acceleration), it must say 9.81: a
  // mis-scaled accelerometer or a wrong time offset shows there.
  const Vec3 g_dir = g0 / G;
  const Eigen::LDLT<Mat3> g_ldlt(gravity.H_g);
  const double g_norm_sigma = std::sqrt(sigma2 * g_dir.dot(g_ldlt.solve(g_dir)));
  double g_norm = G;
  if (g_ldlt.info() == Eigen::Success && std::isfinite(g_norm_sigma) &&
      g_norm_sigma < options.gravity_tolerance * G / 3.0) {
    g_norm = g_ldlt.solve(gravity.b_g).norm();
    if (!(std::abs(g_norm - G) <= options.gravity_tolerance * G)) {
      return fail(ErrorCode::kUnavailable,
                  "dynamic init: solved gravity {:.2f} m/s^2, expected {:.2f} within {:.0f} %",
                  g_norm, G, 100.0 * options.gravity_tolerance);
    }
  }
  // Covariance on the constraint's tangent: [v0, δ] with g = g0 + B δ, B ⟂ g0.
  Eigen::Matrix<double, 3, 2> B;
  B.col(0) = g_dir.unitOrthogonal();
  B.col(1) = g_dir.cross(B.col(0));
  Eigen::Matrix<double, 5, 5> H_t;
  H_t.topLeftCorner<3, 3>() = H.topLeftCorner<3, 3>();
  H_t.topRightCorner<3, 2>() = H.topRightCorner<3, 3>() * B;
  H_t.bottomLeftCorner<2, 3>() = H_t.topRightCorner<3, 2>().transpose();
  H_t.bottomRightCorner<2, 2>() =
      B.transpose() * (H.bottomRightCorner<3, 3>() - gravity.lambda * Mat3::Identity()) * B;
  const Eigen::Matrix<double, 5, 5> cov =
      sigma2 * H_t.ldlt().solve(Eigen::Matrix<double, 5, 5>::Identity());
  const double T = 1e-9 * static_cast<double>(t_frames.back() - t_frames.front());
  const Preintegrated& last = pre.back();
  Eigen::Matrix<double, 3, 5> J;
  J << Mat3::Identity(), T * B;
  const Mat3 cov_v = J * cov * J.transpose();
  const Eigen::Matrix2d cov_g = cov.bottomRightCorner<2, 2>();
  if (!cov_v.allFinite() || !cov_g.allFinite()) {
    return fail(ErrorCode::kUnavailable, "dynamic init: the solve's covariance is not finite");
  }

  DynamicInitResult out;
  const Mat3 R_world_b0 = attitude_from_specific_force(-g0);
  out.R_world_body = R_world_b0 * last.R_0k;
  out.v_world_m_s = R_world_b0 * (v0 + g0 * T + last.beta);
  out.velocity_sigma_m_s =
      std::sqrt(std::max(0.0, Eigen::SelfAdjointEigenSolver<Mat3>(cov_v).eigenvalues()(2)));
  out.attitude_sigma_rad =
      std::sqrt(
          std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov_g).eigenvalues()(1))) /
      G;
  if (!(out.velocity_sigma_m_s <= options.max_velocity_sigma_m_s)) {
    // Without acceleration the scale of the scene, so the speed, is not in the window.
    return fail(ErrorCode::kUnavailable,
                "dynamic init: velocity not observable from this window (sigma {:.2f} m/s)",
                out.velocity_sigma_m_s);
  }
  out.gravity_m_s2 = g_norm;
  out.rms_norm = rms;
  out.features = used;
  return out;
}

}  // namespace vn::vio
