#include "vio/msckf.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <unordered_set>

namespace vn::vio {
namespace {

// Γ1 (left Jacobian of SO(3)) and Γ2 (its integral / θ) for the rotation vector phi: with a
// constant body rate, ∫R(s)ds = R0·Γ1·dt and ∫∫R = R0·Γ2·dt².
void gammas(const Vec3& phi, Mat3& gamma1, Mat3& gamma2) {
  const double theta = phi.norm();
  const Mat3 k = skew(phi);
  if (theta < 1e-6) {
    gamma1 = Mat3::Identity() + 0.5 * k + (1.0 / 6.0) * k * k;
    gamma2 = 0.5 * Mat3::Identity() + (1.0 / 6.0) * k + (1.0 / 24.0) * k * k;
    return;
  }
  const double t2 = theta * theta;
  const double t3 = t2 * theta;
  const double t4 = t2 * t2;
  gamma1 =
      Mat3::Identity() + (1.0 - std::cos(theta)) / t2 * k + (theta - std::sin(theta)) / t3 * k * k;
  gamma2 = 0.5 * Mat3::Identity() + (theta - std::sin(theta)) / t3 * k +
           (t2 + 2.0 * std::cos(theta) - 2.0) / (2.0 * t4) * k * k;
}

Vec3 gravity_vec(double g) {
  return Vec3(0.0, 0.0, -g);
}

}  // namespace

ImuState integrate_imu(const ImuState& state, const Vec3& omega_rad_s, const Vec3& accel_m_s2,
                       double dt_s, double gravity_m_s2) {
  Mat3 g1;
  Mat3 g2;
  const Vec3 phi = omega_rad_s * dt_s;
  gammas(phi, g1, g2);
  const Vec3 g = gravity_vec(gravity_m_s2);
  ImuState out = state;
  out.R_world_body = state.R_world_body * exp_so3(phi);
  out.v_world_m_s = state.v_world_m_s + g * dt_s + state.R_world_body * g1 * accel_m_s2 * dt_s;
  out.p_world_m = state.p_world_m + state.v_world_m_s * dt_s + 0.5 * g * dt_s * dt_s +
                  state.R_world_body * g2 * accel_m_s2 * dt_s * dt_s;
  out.t_ns = state.t_ns + static_cast<int64_t>(std::llround(dt_s * 1e9));
  return out;
}

Mat15 imu_transition(const ImuState& state, const Vec3& omega_rad_s, const Vec3& accel_m_s2,
                     double dt_s) {
  // Closed-form blocks for a constant body rate over the interval (the same Γ1, Γ2 as the mean),
  // second-order terms for the bias-gyro couplings through the attitude.
  const Mat3& R = state.R_world_body;
  Mat3 g1;
  Mat3 g2;
  gammas(omega_rad_s * dt_s, g1, g2);
  const double dt2 = dt_s * dt_s;
  const Vec3 dv = R * g1 * accel_m_s2 * dt_s;
  const Vec3 dp = R * g2 * accel_m_s2 * dt2;
  const Mat3 Ra = skew(R * accel_m_s2);
  Mat15 phi = Mat15::Identity();
  phi.block<3, 3>(kTheta, kBg) = -R * g1 * dt_s;
  phi.block<3, 3>(kPos, kTheta) = -skew(dp);
  phi.block<3, 3>(kPos, kVel) = Mat3::Identity() * dt_s;
  phi.block<3, 3>(kPos, kBg) = Ra * R * (dt2 * dt_s / 6.0);
  phi.block<3, 3>(kPos, kBa) = -R * g2 * dt2;
  phi.block<3, 3>(kVel, kTheta) = -skew(dv);
  phi.block<3, 3>(kVel, kBg) = Ra * R * (0.5 * dt2);
  phi.block<3, 3>(kVel, kBa) = -R * g1 * dt_s;
  return phi;
}

Mat15 imu_process_noise(const ImuState& state, const Mat15& phi, double dt_s,
                        const MsckfOptions& options) {
  const Mat3& R = state.R_world_body;
  const double sg = options.gyro_noise_density;
  const double sa = options.accel_noise_density;
  const double swg = options.gyro_random_walk;
  const double swa = options.accel_random_walk;
  // G·Qc·Gᵀ with G = [−R 0 0 0; 0 0 0 0; 0 −R 0 0; 0 0 I 0; 0 0 0 I]; R·Rᵀ = I keeps it diagonal.
  Mat15 gqg = Mat15::Zero();
  gqg.block<3, 3>(kTheta, kTheta) = sg * sg * R * R.transpose();
  gqg.block<3, 3>(kVel, kVel) = sa * sa * R * R.transpose();
  gqg.block<3, 3>(kBg, kBg) = swg * swg * Mat3::Identity();
  gqg.block<3, 3>(kBa, kBa) = swa * swa * Mat3::Identity();
  // Trapezoid over the interval: noise entering at its start is carried by Φ.
  Mat15 q = 0.5 * (phi * gqg * phi.transpose() + gqg) * dt_s;
  return 0.5 * (q + q.transpose());
}

Iso3 camera_pose(const Clone& clone, const Iso3& T_body_cam) {
  Iso3 T_world_body = Iso3::Identity();
  T_world_body.linear() = clone.R_world_body;
  T_world_body.translation() = clone.p_world_m;
  return T_world_body * T_body_cam;
}

std::optional<Vec2> project_point(const Clone& clone, const Iso3& T_body_cam, const Vec3& p_world,
                                  Eigen::Matrix<double, 2, 6>* H_clone,
                                  Eigen::Matrix<double, 2, 3>* H_point) {
  const Mat3& R = clone.R_world_body;
  const Vec3 d = p_world - clone.p_world_m;
  const Vec3 p_body = R.transpose() * d;
  const Mat3 R_cb = T_body_cam.linear().transpose();
  const Vec3 p_cam = R_cb * (p_body - T_body_cam.translation());
  if (p_cam.z() <= 1e-6) return std::nullopt;
  const double iz = 1.0 / p_cam.z();
  Eigen::Matrix<double, 2, 3> J_pi;
  J_pi << iz, 0.0, -p_cam.x() * iz * iz, 0.0, iz, -p_cam.y() * iz * iz;
  if (H_clone != nullptr) {
    // p_body = R̂ᵀ(p − p̂) − R̂ᵀ[δθ]×(p − p̂) → ∂/∂δθ = R̂ᵀ[d]×, ∂/∂δp = −R̂ᵀ.
    H_clone->leftCols<3>() = J_pi * R_cb * R.transpose() * skew(d);
    H_clone->rightCols<3>() = -J_pi * R_cb * R.transpose();
  }
  if (H_point != nullptr) *H_point = J_pi * R_cb * R.transpose();
  return Vec2(p_cam.x() * iz, p_cam.y() * iz);
}

std::optional<Vec3> triangulate(const std::vector<Iso3>& T_world_cam, const std::vector<Vec2>& xy,
                                double min_depth_m, double max_depth_m, double max_rms_norm,
                                double min_ray_angle_rad, const std::optional<PlanePrior>& plane) {
  const size_t n = T_world_cam.size();
  if (n < 2 || xy.size() != n) return std::nullopt;
  const Iso3 T_anchor_world = T_world_cam[0].inverse();
  // Linear guess in the anchor frame: Σ(I − bbᵀ)(p − c_j) = 0 over the rays.
  Mat3 A = Mat3::Zero();
  Vec3 rhs = Vec3::Zero();
  double max_angle = 0.0;
  const Vec3 b0 = Vec3(xy[0].x(), xy[0].y(), 1.0).normalized();
  std::vector<Iso3> T_cam_anchor(n);
  for (size_t j = 0; j < n; ++j) {
    const Iso3 T_anchor_cam = T_anchor_world * T_world_cam[j];
    T_cam_anchor[j] = T_anchor_cam.inverse();
    const Vec3 b = (T_anchor_cam.linear() * Vec3(xy[j].x(), xy[j].y(), 1.0)).normalized();
    const Mat3 proj = Mat3::Identity() - b * b.transpose();
    A += proj;
    rhs += proj * T_anchor_cam.translation();
    max_angle = std::max(max_angle, std::acos(std::clamp(b.dot(b0), -1.0, 1.0)));
  }
  // Plane row in the anchor frame: z_world = r3·p_anchor + c_z.
  const Eigen::RowVector3d r3 = T_world_cam[0].linear().row(2);
  const double c_z = T_world_cam[0].translation().z();
  Vec3 p0;
  if (plane) {
    // The anchor ray meets the floor: the depth comes from the plane, parallax or not.
    const double down = r3.dot(b0);
    if (down > -0.05) return std::nullopt;  // ray does not hit the floor in front
    p0 = b0 * ((plane->z_world_m - c_z) / down);
  } else {
    if (max_angle < min_ray_angle_rad) return std::nullopt;
    const Eigen::SelfAdjointEigenSolver<Mat3> eig(A);
    if (eig.eigenvalues()(0) < 1e-9 * eig.eigenvalues()(2)) return std::nullopt;
    p0 = A.ldlt().solve(rhs);
  }
  if (!p0.allFinite() || p0.z() < min_depth_m) return std::nullopt;

  // Gauss-Newton (damped) on anchored inverse depth (α, β, ρ) = (x/z, y/z, 1/z).
  Vec3 x(p0.x() / p0.z(), p0.y() / p0.z(), 1.0 / p0.z());
  double lambda = 1e-3;
  auto cost = [&](const Vec3& s, double& total) {
    total = 0.0;
    for (size_t j = 0; j < n; ++j) {
      const Vec3 h = T_cam_anchor[j].linear() * Vec3(s.x(), s.y(), 1.0) +
                     s.z() * T_cam_anchor[j].translation();
      if (h.z() <= 1e-9) return false;
      total += (xy[j] - h.head<2>() / h.z()).squaredNorm();
    }
    if (plane) {
      const double e =
          plane->weight * (plane->z_world_m - c_z - r3.dot(Vec3(s.x(), s.y(), 1.0)) / s.z());
      total += e * e;
    }
    return true;
  };
  double current = 0.0;
  if (!cost(x, current)) return std::nullopt;
  for (int iter = 0; iter < 10; ++iter) {
    Mat3 JtJ = Mat3::Zero();
    Vec3 Jte = Vec3::Zero();
    for (size_t j = 0; j < n; ++j) {
      const Mat3& Rj = T_cam_anchor[j].linear();
      const Vec3& tj = T_cam_anchor[j].translation();
      const Vec3 h = Rj * Vec3(x.x(), x.y(), 1.0) + x.z() * tj;
      const double iz = 1.0 / h.z();
      Eigen::Matrix<double, 2, 3> J_pi;
      J_pi << iz, 0.0, -h.x() * iz * iz, 0.0, iz, -h.y() * iz * iz;
      Mat3 dh;
      dh.col(0) = Rj.col(0);
      dh.col(1) = Rj.col(1);
      dh.col(2) = tj;
      const Eigen::Matrix<double, 2, 3> J = J_pi * dh;
      const Vec2 e = xy[j] - h.head<2>() * iz;
      JtJ += J.transpose() * J;
      Jte += J.transpose() * e;
    }
    if (plane) {
      const double rho = x.z();
      const Vec3 p_a(x.x() / rho, x.y() / rho, 1.0 / rho);
      Mat3 dp;
      dp << 1.0 / rho, 0.0, -x.x() / (rho * rho), 0.0, 1.0 / rho, -x.y() / (rho * rho), 0.0, 0.0,
          -1.0 / (rho * rho);
      const Eigen::RowVector3d J = plane->weight * r3 * dp;
      const double e = plane->weight * (plane->z_world_m - c_z - r3.dot(p_a));
      JtJ += J.transpose() * J;
      Jte += J.transpose() * e;
    }
    const Vec3 step = (JtJ + lambda * Mat3(JtJ.diagonal().asDiagonal())).ldlt().solve(Jte);
    if (!step.allFinite()) return std::nullopt;
    double next = 0.0;
    const Vec3 candidate = x + step;
    if (cost(candidate, next) && next < current) {
      x = candidate;
      const bool converged = current - next < 1e-12;
      current = next;
      lambda = std::max(lambda * 0.1, 1e-8);
      if (converged || step.norm() < 1e-10) break;
    } else {
      lambda *= 10.0;
      if (lambda > 1e4) break;
    }
  }
  if (x.z() <= 0.0) return std::nullopt;
  const double depth = 1.0 / x.z();
  if (depth < min_depth_m || depth > max_depth_m) return std::nullopt;
  if (std::sqrt(current / static_cast<double>(plane ? n + 1 : n)) > max_rms_norm) {
    return std::nullopt;
  }
  const Vec3 p_anchor(x.x() * depth, x.y() * depth, depth);
  for (size_t j = 0; j < n; ++j) {
    if ((T_cam_anchor[j] * p_anchor).z() < min_depth_m) return std::nullopt;
  }
  return T_world_cam[0] * p_anchor;
}

double chi2_95(int dof) {
  // Exact table up to 30 dof; Wilson-Hilferty (within 0.1 % there) beyond.
  static constexpr std::array<double, 31> kTable{
      0.0,    3.841,  5.991,  7.815,  9.488,  11.070, 12.592, 14.067, 15.507, 16.919, 18.307,
      19.675, 21.026, 22.362, 23.685, 24.996, 26.296, 27.587, 28.869, 30.144, 31.410, 32.671,
      33.924, 35.172, 36.415, 37.652, 38.885, 40.113, 41.337, 42.557, 43.773};
  if (dof <= 0) return 0.0;
  if (dof < static_cast<int>(kTable.size())) return kTable[static_cast<size_t>(dof)];
  constexpr double kZ = 1.6448536269514722;
  const double k = static_cast<double>(dof);
  const double a = 2.0 / (9.0 * k);
  const double c = 1.0 - a + kZ * std::sqrt(a);
  return k * c * c * c;
}

MsckfFilter::MsckfFilter(const MsckfOptions& options, const Iso3& T_body_cam)
    : options_(options), T_body_cam_(T_body_cam) {}

void MsckfFilter::initialize(const ImuState& state, const Mat15& covariance) {
  state_ = state;
  P_ = covariance;
  clones_.clear();
  tracks_.clear();
  last_imu_.reset();
  floor_z_m_.reset();
  stats_ = FilterStats{};
  starved_frames_ = 0;
  feature_starved_frames_ = 0;
  high_chi2_frames_ = 0;
  range_rejected_in_row_ = 0;
  zupt_this_frame_ = false;
  fej_p_world_m_ = state.p_world_m;
  fej_v_world_m_s_ = state.v_world_m_s;
  initialized_ = true;
}

void MsckfFilter::propagate(const std::vector<ImuSample>& imu, int64_t t_ns) {
  if (!initialized_) return;
  auto step = [&](const Vec3& gyro, const Vec3& accel, int64_t t_to) {
    if (t_to <= state_.t_ns) return;
    const double dt = static_cast<double>(t_to - state_.t_ns) * 1e-9;
    const Vec3 w = gyro - state_.gyro_bias_rad_s;
    const Vec3 a = accel - state_.accel_bias_m_s2;
    Mat15 phi = imu_transition(state_, w, a, dt);
    const ImuState next = integrate_imu(state_, w, a, dt, options_.gravity_m_s2);
    if (options_.first_estimate_jacobians) {
      // Linearise at the propagated (pre-update) p, v, so that Φ carries the yaw nullspace
      // (δθ = e3, δp = e3×p, δv = e3×v) of one step onto the next: without it each update's
      // correction makes yaw look observable and the filter grows overconfident (Huang et al.).
      const Vec3 g = gravity_vec(options_.gravity_m_s2);
      phi.block<3, 3>(kPos, kTheta) =
          -skew(next.p_world_m - fej_p_world_m_ - fej_v_world_m_s_ * dt - 0.5 * g * dt * dt);
      phi.block<3, 3>(kVel, kTheta) = -skew(next.v_world_m_s - fej_v_world_m_s_ - g * dt);
    }
    const Mat15 q = imu_process_noise(state_, phi, dt, options_);
    const auto n = P_.rows();
    const auto nc = n - kImuDim;
    const Mat15 Pii = P_.topLeftCorner<kImuDim, kImuDim>();
    P_.topLeftCorner<kImuDim, kImuDim>() = phi * Pii * phi.transpose() + q;
    if (nc > 0) {
      const MatX Pic = phi * P_.topRightCorner(kImuDim, nc);
      P_.topRightCorner(kImuDim, nc) = Pic;
      P_.bottomLeftCorner(nc, kImuDim) = Pic.transpose();
    }
    state_ = next;
    state_.t_ns = t_to;
    fej_p_world_m_ = state_.p_world_m;
    fej_v_world_m_s_ = state_.v_world_m_s;
  };
  for (const ImuSample& s : imu) {
    if (s.t_sample_ns <= state_.t_ns) {
      if (!last_imu_ || s.t_sample_ns >= last_imu_->t_sample_ns) last_imu_ = s;
      continue;
    }
    if (s.t_sample_ns > t_ns) {
      // Interpolate the sample at t_ns between the last one and this one.
      if (last_imu_) {
        const double span = static_cast<double>(s.t_sample_ns - last_imu_->t_sample_ns);
        const double f =
            span > 0.0 ? static_cast<double>(t_ns - last_imu_->t_sample_ns) / span : 1.0;
        const Vec3 g_end = last_imu_->gyro_rad_s + f * (s.gyro_rad_s - last_imu_->gyro_rad_s);
        const Vec3 a_end = last_imu_->accel_m_s2 + f * (s.accel_m_s2 - last_imu_->accel_m_s2);
        step(0.5 * (last_imu_->gyro_rad_s + g_end), 0.5 * (last_imu_->accel_m_s2 + a_end), t_ns);
      } else {
        step(s.gyro_rad_s, s.accel_m_s2, t_ns);
      }
      return;
    }
    if (last_imu_) {
      step(0.5 * (last_imu_->gyro_rad_s + s.gyro_rad_s),
           0.5 * (last_imu_->accel_m_s2 + s.accel_m_s2), s.t_sample_ns);
    } else {
      step(s.gyro_rad_s, s.accel_m_s2, s.t_sample_ns);
    }
    last_imu_ = s;
  }
  // No sample beyond t_ns yet: hold the last one.
  if (last_imu_ && state_.t_ns < t_ns) step(last_imu_->gyro_rad_s, last_imu_->accel_m_s2, t_ns);
}

void MsckfFilter::augment(uint64_t frame_id) {
  if (!initialized_) return;
  const auto n = P_.rows();
  Eigen::Matrix<double, kCloneDim, Eigen::Dynamic> J = Eigen::MatrixXd::Zero(kCloneDim, n);
  J.block<3, 3>(0, kTheta) = Mat3::Identity();
  J.block<3, 3>(3, kPos) = Mat3::Identity();
  const MatX JP = J * P_;
  MatX P_new(n + kCloneDim, n + kCloneDim);
  P_new.topLeftCorner(n, n) = P_;
  P_new.bottomLeftCorner(kCloneDim, n) = JP;
  P_new.topRightCorner(n, kCloneDim) = JP.transpose();
  P_new.bottomRightCorner<kCloneDim, kCloneDim>() = JP * J.transpose();
  P_ = std::move(P_new);
  // An update between the propagation and this clone moved the mean, not the linearisation point.
  clones_.push_back(
      Clone{frame_id, state_.t_ns, state_.R_world_body, state_.p_world_m, fej_p_world_m_});
}

int MsckfFilter::clone_index(uint64_t frame_id) const {
  for (size_t i = 0; i < clones_.size(); ++i) {
    if (clones_[i].frame_id == frame_id) return static_cast<int>(i);
  }
  return -1;
}

void MsckfFilter::marginalize_oldest() {
  if (clones_.empty()) return;
  const uint64_t oldest = clones_.front().frame_id;
  const auto n = P_.rows();
  const auto keep_tail = n - kImuDim - kCloneDim;
  MatX P_new(n - kCloneDim, n - kCloneDim);
  P_new.topLeftCorner<kImuDim, kImuDim>() = P_.topLeftCorner<kImuDim, kImuDim>();
  P_new.topRightCorner(kImuDim, keep_tail) = P_.topRightCorner(kImuDim, keep_tail);
  P_new.bottomLeftCorner(keep_tail, kImuDim) = P_.bottomLeftCorner(keep_tail, kImuDim);
  P_new.bottomRightCorner(keep_tail, keep_tail) = P_.bottomRightCorner(keep_tail, keep_tail);
  P_ = std::move(P_new);
  clones_.pop_front();
  for (auto it = tracks_.begin(); it != tracks_.end();) {
    Track& t = it->second;
    if (!t.frames.empty() && t.frames.front() == oldest) {
      t.frames.erase(t.frames.begin());
      t.xy.erase(t.xy.begin());
    }
    if (t.frames.empty()) {
      it = tracks_.erase(it);
    } else {
      ++it;
    }
  }
}

bool MsckfFilter::feature_jacobian(const Track& track, bool use_plane, MatX& H_out,
                                   VecX& r_out) const {
  std::vector<Iso3> poses;
  std::vector<Vec2> xy;
  std::vector<int> idx;
  for (size_t k = 0; k < track.frames.size(); ++k) {
    const int i = clone_index(track.frames[k]);
    if (i < 0) continue;
    poses.push_back(camera_pose(clones_[static_cast<size_t>(i)], T_body_cam_));
    xy.push_back(track.xy[k]);
    idx.push_back(i);
  }
  const auto m = static_cast<int>(idx.size());
  if (m < std::max(2, options_.min_track_length)) return false;
  // The floor fixes the depth, so a scale error shows as misfit: leave that to the gate.
  const double max_rms =
      options_.max_triangulation_rms_px / options_.focal_px * (use_plane ? 4.0 : 1.0);
  const double sigma_norm = options_.pixel_noise_px / options_.focal_px;
  std::optional<PlanePrior> plane;
  if (use_plane && floor_z_m_) {
    plane = PlanePrior{*floor_z_m_, sigma_norm / options_.ground_plane_sigma_m};
  }
  const auto p_f = triangulate(poses, xy, options_.min_depth_m, options_.max_depth_m, max_rms,
                               options_.min_ray_angle_rad, plane);
  if (!p_f) return false;
  const auto n = P_.rows();
  const int extra = plane ? 1 : 0;
  MatX H_x = MatX::Zero(2 * m + extra, n);
  Eigen::MatrixXd H_f = Eigen::MatrixXd::Zero(2 * m + extra, 3);
  VecX r(2 * m + extra);
  if (plane) {
    // The floor as a whitened measurement of the point's height (no state Jacobian).
    const Eigen::Index plane_row = Eigen::Index{2} * m;
    H_f(plane_row, 2) = plane->weight;
    r(plane_row) = plane->weight * (plane->z_world_m - p_f->z());
  }
  for (int j = 0; j < m; ++j) {
    Eigen::Matrix<double, 2, 6> Hc;
    Eigen::Matrix<double, 2, 3> Hf;
    const auto h = project_point(clones_[static_cast<size_t>(idx[static_cast<size_t>(j)])],
                                 T_body_cam_, *p_f, &Hc, &Hf);
    if (!h) return false;
    if (options_.first_estimate_jacobians) {
      // ∂/∂δθ = Hf·[p_f − p_c]×, taken at the clone's first estimate (the point its yaw
      // nullspace e3×p was propagated to); the residual stays at the current estimate.
      const Clone& c = clones_[static_cast<size_t>(idx[static_cast<size_t>(j)])];
      Hc.leftCols<3>() += Hf * skew(c.p_world_m - c.p_first_world_m);
    }
    const Eigen::Index row = Eigen::Index{2} * j;
    const Eigen::Index col = kImuDim + Eigen::Index{kCloneDim} * idx[static_cast<size_t>(j)];
    H_x.block<2, 6>(row, col) = Hc;
    H_f.block<2, 3>(row, 0) = Hf;
    r.segment<2>(row) = xy[static_cast<size_t>(j)] - *h;
  }
  if (options_.unresolved_baseline_sigmas > 0.0 && !plane) {
    // Clones that barely moved apart in the estimate (a creep the zero-velocity updates took
    // for rest) give a baseline whose direction is noise; the tracks fit to it triangulate at
    // tiny depths, and their translation Jacobian (∝ 1/depth) would pin the speed near the
    // estimate's wrong zero. What the baseline's uncertainty could move such a track by becomes
    // noise. On the floor the depth is known, so a short baseline is no hazard there.
    const auto a = kImuDim + kCloneDim * idx.front() + 3;
    const auto c = kImuDim + kCloneDim * idx.back() + 3;
    const Vec3 b = clones_[static_cast<size_t>(idx.back())].p_world_m -
                   clones_[static_cast<size_t>(idx.front())].p_world_m;
    const Mat3 cov =
        P_.block<3, 3>(a, a) + P_.block<3, 3>(c, c) - P_.block<3, 3>(a, c) - P_.block<3, 3>(c, a);
    const double sigma_b = std::sqrt(std::max(0.0, cov.trace()));
    if (b.norm() <= options_.unresolved_baseline_sigmas * sigma_b) {
      double depth_min = std::numeric_limits<double>::infinity();
      for (int j = 0; j < m; ++j) {
        const Iso3& T_wc = poses[static_cast<size_t>(j)];
        depth_min = std::min(depth_min, (T_wc.inverse() * *p_f).z());
      }
      // Capped: uncapped, a slow ramp's weakened updates grow the baseline's sigma, which
      // weakens the next ones (corridor seed 2 lost its speed over a 0.04 m/s² ramp).
      const double extra_norm =
          std::min(sigma_b / std::max(depth_min, options_.min_depth_m),
                   options_.unresolved_baseline_max_noise_sigmas * sigma_norm);
      const double w = sigma_norm / std::sqrt(sigma_norm * sigma_norm + extra_norm * extra_norm);
      H_x *= w;  // whitened to the pixel noise the caller assumes for every row
      H_f *= w;
      r *= w;
    }
  }
  // Project onto the left nullspace of H_f so the point's error drops out.
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(H_f);
  const auto rows = 2 * m + extra - 3;
  H_x.applyOnTheLeft(qr.householderQ().adjoint());  // the sequence, never the full Q
  r.applyOnTheLeft(qr.householderQ().adjoint());
  H_out = H_x.bottomRows(rows);
  r_out = r.tail(rows);
  return true;
}

bool MsckfFilter::plane_usable() const {
  if (!options_.ground_plane || !floor_z_m_) return false;
  const Vec3 axis_world = state_.R_world_body * T_body_cam_.linear().col(2);
  return -axis_world.z() > options_.ground_plane_min_down;
}

std::vector<bool> MsckfFilter::floor_tracks(const std::vector<Track>& tracks) const {
  std::vector<bool> out(tracks.size(), false);
  if (!options_.ground_plane || !options_.ground_plane_tracks || !floor_z_m_ || plane_usable()) {
    return out;
  }
  // Scale-free: each track's first view, sent to the floor along its ray, fits its last view
  // for one factor k on the filter's baseline between the two. A floor point gives the true k;
  // a point z above the floor gives k·h/(h − z), larger; the ceiling a negative k. So the floor
  // is the densest low cluster of k, found without trusting the filter's scale.
  std::vector<double> k(tracks.size(), std::numeric_limits<double>::quiet_NaN());
  std::vector<double> ks;
  for (size_t t = 0; t < tracks.size(); ++t) {
    const Track& tr = tracks[t];
    int first = -1;
    int last = -1;
    size_t kf = 0;
    size_t kl = 0;
    for (size_t v = 0; v < tr.frames.size(); ++v) {
      const int c = clone_index(tr.frames[v]);
      if (c < 0) continue;
      if (first < 0) {
        first = c;
        kf = v;
      }
      last = c;
      kl = v;
    }
    if (first < 0 || last == first) continue;
    const Iso3 Ti = camera_pose(clones_[static_cast<size_t>(first)], T_body_cam_);
    const Iso3 Tj = camera_pose(clones_[static_cast<size_t>(last)], T_body_cam_);
    const Vec3 m = Ti.linear() * Vec3(tr.xy[kf].x(), tr.xy[kf].y(), 1.0);
    const double h = Ti.translation().z() - *floor_z_m_;
    if (!(m.z() < -0.05) || !(h > options_.min_depth_m)) continue;  // the ray must hit the floor
    const Vec3 a = Tj.linear().transpose() * (-h / m.z() * m);
    const Vec3 b = Tj.linear().transpose() * (Tj.translation() - Ti.translation());
    const Vec3 xj(tr.xy[kl].x(), tr.xy[kl].y(), 1.0);
    const Vec3 xb = xj.cross(b);
    const Vec3 xa = xj.cross(a);
    // The baseline must move the point across its ray, or k is unresolved.
    if (!(xb.norm() > options_.ground_plane_member_parallax * a.norm())) continue;
    k[t] = xb.dot(xa) / xb.squaredNorm();
    if (k[t] > 0.0) ks.push_back(k[t]);
  }
  if (static_cast<int>(ks.size()) < options_.ground_plane_member_min_tracks) return out;
  std::sort(ks.begin(), ks.end());
  const double band = options_.ground_plane_member_band;
  size_t best = 0;
  double best_k = 0.0;
  for (size_t lo = 0, hi = 0; lo < ks.size(); ++lo) {
    while (hi < ks.size() && ks[hi] <= ks[lo] * (1.0 + 2.0 * band)) ++hi;
    if (hi - lo > best) {  // strictly more: ties keep the lower cluster
      best = hi - lo;
      best_k = ks[lo] * (1.0 + band);
    }
  }
  if (static_cast<int>(best) < options_.ground_plane_member_min_tracks) return out;
  for (size_t t = 0; t < tracks.size(); ++t) {
    out[t] = std::isfinite(k[t]) && std::abs(k[t] / best_k - 1.0) < band;
  }
  return out;
}

namespace {

// Kalman gain of measurement Jacobian H against covariance P, isotropic noise variance.
MatX kalman_gain(const MatX& P, const MatX& H, double noise_var) {
  const MatX HP = H * P;
  MatX S = HP * H.transpose();
  S.diagonal().array() += noise_var;
  return S.ldlt().solve(HP).transpose();
}

// P after the update with gain K; the Joseph form keeps P symmetric positive semi-definite
// under round-off.
void joseph_update(MatX& P, const MatX& K, const MatX& H, double noise_var) {
  const auto n = P.rows();
  const MatX IKH = MatX::Identity(n, n) - K * H;
  const MatX P_new = IKH * P * IKH.transpose() + noise_var * K * K.transpose();
  P = 0.5 * (P_new + P_new.transpose());
}

// QR compression: the same information in at most H.cols() rows (the noise stays isotropic).
void compress_rows(MatX& H, VecX& r) {
  const auto n = H.cols();
  if (H.rows() <= n) return;
  const Eigen::HouseholderQR<MatX> qr(H);
  r.applyOnTheLeft(qr.householderQ().adjoint());
  const MatX R_full = qr.matrixQR().topRows(n).triangularView<Eigen::Upper>();
  H = R_full;
  const VecX r_head = r.head(n);
  r = r_head;
}

// Stacks per-track residuals and Jacobians into one system, QR-compressed.
void stack_rows(const std::vector<MatX>& Hs, const std::vector<VecX>& rs, Eigen::Index cols,
                MatX& H, VecX& r) {
  Eigen::Index total_rows = 0;
  for (const MatX& Ht : Hs) total_rows += Ht.rows();
  H.resize(total_rows, cols);
  r.resize(total_rows);
  Eigen::Index row = 0;
  for (size_t i = 0; i < Hs.size(); ++i) {
    H.middleRows(row, Hs[i].rows()) = Hs[i];
    r.segment(row, rs[i].rows()) = rs[i];
    row += Hs[i].rows();
  }
  compress_rows(H, r);
}

}  // namespace

void MsckfFilter::stack_tracks(const std::vector<const Track*>& tracks,
                               const std::vector<bool>& use_plane, MatX& H, VecX& r) const {
  std::vector<MatX> Hs;
  std::vector<VecX> rs;
  for (size_t i = 0; i < tracks.size(); ++i) {
    MatX Ht;
    VecX rt;
    if (!feature_jacobian(*tracks[i], use_plane[i], Ht, rt)) continue;
    Hs.push_back(std::move(Ht));
    rs.push_back(std::move(rt));
  }
  stack_rows(Hs, rs, P_.rows(), H, r);
}

void MsckfFilter::update_with_tracks(std::vector<Track>& tracks) {
  stats_.features_used = 0;
  stats_.features_rejected = 0;
  stats_.plane_features = 0;
  if (tracks.empty()) return;
  // The longest tracks carry the most information; bound the count for real time.
  std::sort(tracks.begin(), tracks.end(),
            [](const Track& a, const Track& b) { return a.frames.size() > b.frames.size(); });
  if (tracks.size() > static_cast<size_t>(options_.max_features_per_update)) {
    tracks.resize(static_cast<size_t>(options_.max_features_per_update));
  }
  const double sigma = options_.pixel_noise_px / options_.focal_px;
  const double var = sigma * sigma;
  std::vector<const Track*> used;
  std::vector<MatX> Hs;  // the gate's linearisation of the used tracks: the first pass's
  std::vector<VecX> rs;
  double ratio_sum = 0.0;
  int candidates = 0;
  // Over a known floor only floor-consistent tracks are used: a free triangulation would take
  // its depth from the filter's own (possibly wrong) scale and confirm it. (The state does not
  // change before the stacked update below, so this holds for every track.)
  const bool on_plane = plane_usable();
  std::vector<bool> used_plane;
  const std::vector<bool> floor = floor_tracks(tracks);
  for (size_t ti = 0; ti < tracks.size(); ++ti) {
    const Track& t = tracks[ti];
    MatX H;
    VecX r;
    const bool plane = on_plane || floor[ti];
    if (!feature_jacobian(t, plane, H, r)) {
      ++stats_.features_rejected;
      continue;
    }
    const MatX S = H * P_ * H.transpose() + var * MatX::Identity(H.rows(), H.rows());
    const double gamma = r.dot(S.ldlt().solve(r));
    const double gate = chi2_95(static_cast<int>(H.rows()));
    ratio_sum += gamma / gate;
    ++candidates;
    if (!std::isfinite(gamma) || gamma > gate * options_.chi2_multiplier) {
      ++stats_.features_rejected;
      continue;
    }
    if (plane) ++stats_.plane_features;
    used.push_back(&t);
    used_plane.push_back(plane);
    Hs.push_back(std::move(H));
    rs.push_back(std::move(r));
  }
  stats_.features_rejected_total += stats_.features_rejected;
  if (candidates > 0) {
    stats_.last_chi2_ratio = ratio_sum / candidates;
    high_chi2_frames_ =
        stats_.last_chi2_ratio > options_.diverge_chi2_ratio ? high_chi2_frames_ + 1 : 0;
  }
  if (used.empty()) return;
  const Vec3 v_before = state_.v_world_m_s;
  MatX H;
  VecX r;
  stack_rows(Hs, rs, P_.rows(), H, r);
  if (options_.update_iterations <= 1) {
    ekf_update(H, r, var);
  } else {
    // Iterated EKF (Gauss-Newton on the same prior): x_{i+1} = x0 ⊕ K_i (r_i + H_i (x_i ⊖ x0)),
    // with H_i, r_i re-triangulated at x_i; the covariance takes the last linearisation.
    const auto n = P_.rows();
    const ImuState state0 = state_;
    const std::deque<Clone> clones0 = clones_;
    VecX delta = VecX::Zero(n);
    for (int it = 0;; ++it) {
      const MatX K = kalman_gain(P_, H, var);
      VecX rhs = r;
      rhs.noalias() += H * delta;
      const VecX dx = K * rhs;
      state_ = state0;
      clones_ = clones0;
      inject(dx);
      const bool converged = (dx - delta).norm() < 1e-9;
      delta = dx;
      MatX H_next;
      VecX r_next;
      if (!converged && it + 1 < options_.update_iterations) {
        stack_tracks(used, used_plane, H_next, r_next);
      }
      if (H_next.rows() == 0) {
        // Last iteration (or nothing triangulates at the new estimate): P from this K and H.
        joseph_update(P_, K, H, var);
        break;
      }
      H = std::move(H_next);
      r = std::move(r_next);
    }
  }
  stats_.features_used = static_cast<int>(used.size());
  stats_.last_update_dv_m_s = state_.v_world_m_s - v_before;
  ++stats_.feature_updates;
}

void MsckfFilter::update_features(uint64_t frame_id, const std::vector<uint64_t>& ids,
                                  const std::vector<Vec2>& xy_norm, bool clone_added) {
  if (!initialized_) return;
  if (clone_added) {
    for (size_t i = 0; i < ids.size() && i < xy_norm.size(); ++i) {
      Track& t = tracks_[ids[i]];
      t.frames.push_back(frame_id);
      t.xy.push_back(xy_norm[i]);
    }
  }
  const std::unordered_set<uint64_t> live(ids.begin(), ids.end());
  std::vector<Track> finished;
  const bool window_full = clones_.size() > static_cast<size_t>(options_.max_clones);
  const uint64_t oldest = clones_.empty() ? 0 : clones_.front().frame_id;
  const auto min_len = static_cast<size_t>(std::max(2, options_.min_track_length));
  for (auto it = tracks_.begin(); it != tracks_.end();) {
    const bool lost = live.count(it->first) == 0;
    const bool leaving = window_full && it->second.frames.front() == oldest;
    if (lost || leaving) {
      const bool usable = it->second.frames.size() >= min_len;
      if (usable) finished.push_back(std::move(it->second));
      if (lost || usable) {
        it = tracks_.erase(it);
        continue;
      }
    }
    ++it;
  }
  const int updates_before = stats_.feature_updates;
  update_with_tracks(finished);
  if (window_full) marginalize_oldest();
  if (stats_.feature_updates > updates_before || zupt_this_frame_) {
    starved_frames_ = 0;
    feature_starved_frames_ = 0;
  } else {
    ++starved_frames_;
    // Plenty of tracks without an update is a hover (no parallax yet), not a blind camera.
    const bool few = ids.size() < static_cast<size_t>(std::max(0, options_.starved_max_features));
    feature_starved_frames_ = few ? feature_starved_frames_ + 1 : 0;
  }
  zupt_this_frame_ = false;
}

bool MsckfFilter::zero_velocity_update(const std::vector<ImuSample>& imu_since_last_frame,
                                       bool force) {
  if (!initialized_ || imu_since_last_frame.empty()) return false;
  const Vec3 f_gravity_body =
      state_.R_world_body.transpose() * Vec3(0.0, 0.0, options_.gravity_m_s2);
  Vec3 mean_residual = Vec3::Zero();
  for (const ImuSample& s : imu_since_last_frame) {
    if ((s.gyro_rad_s - state_.gyro_bias_rad_s).norm() > options_.zupt_max_gyro_rad_s) {
      stats_.zupt_refused = ZuptRefusal::kGyro;
      return false;
    }
    const Vec3 residual = s.accel_m_s2 - state_.accel_bias_m_s2 - f_gravity_body;
    if (residual.norm() > options_.zupt_max_accel_m_s2) {
      stats_.zupt_refused = ZuptRefusal::kAccelSample;
      return false;
    }
    mean_residual += residual;
  }
  // A vehicle setting off accelerates gently (0.1-0.3 m/s² while still under 0.1 m/s): the
  // per-sample gate is sized for noise spikes, the frame mean (noise ~0.01 m/s²) sees the start.
  mean_residual /= static_cast<double>(imu_since_last_frame.size());
  if (mean_residual.norm() > options_.zupt_max_mean_accel_m_s2) {
    stats_.zupt_refused = ZuptRefusal::kAccelMean;
    return false;
  }
  const auto n = P_.rows();
  MatX H = MatX::Zero(3, n);
  H.block<3, 3>(0, kVel) = Mat3::Identity();
  const VecX r = -state_.v_world_m_s;
  const double var = options_.zupt_velocity_sigma_m_s * options_.zupt_velocity_sigma_m_s;
  const Mat3 S = P_.block<3, 3>(kVel, kVel) + var * Mat3::Identity();
  const double gamma = r.dot(S.ldlt().solve(r));
  if (!std::isfinite(gamma)) return false;
  if (gamma > chi2_95(3) * options_.zupt_chi2_multiplier) {
    stats_.zupt_refused = ZuptRefusal::kGate;
    if (!force) return false;
    // Overconfident velocity (it drifted between updates while its covariance did not grow):
    // make the error it shows plausible, then let the measurement correct it.
    const Vec3 rv = r;
    P_.block<3, 3>(kVel, kVel) += rv * rv.transpose();
    ++stats_.zupt_forced;
  }
  ekf_update(H, r, var);
  stats_.zupt_refused = ZuptRefusal::kNone;
  ++stats_.zupt_updates;
  zupt_this_frame_ = true;
  return true;
}

bool MsckfFilter::gyro_bias_update(const Vec3& gyro_bias_rad_s, double sigma_rad_s) {
  if (!initialized_ || !gyro_bias_rad_s.allFinite() || !(sigma_rad_s > 0.0)) return false;
  const auto n = P_.rows();
  MatX H = MatX::Zero(3, n);
  H.block<3, 3>(0, kBg) = Mat3::Identity();
  const VecX r = gyro_bias_rad_s - state_.gyro_bias_rad_s;
  const double var = sigma_rad_s * sigma_rad_s;
  const Mat3 S = P_.block<3, 3>(kBg, kBg) + var * Mat3::Identity();
  const double gamma = r.dot(S.ldlt().solve(r));
  if (!std::isfinite(gamma) || gamma > chi2_95(3) * options_.rate_update_chi2_multiplier) {
    ++stats_.rate_rejected;
    return false;
  }
  ekf_update(H, r, var);
  ++stats_.rate_updates;
  return true;
}

void MsckfFilter::marginalize_all_clones() {
  while (!clones_.empty()) marginalize_oldest();
}

bool MsckfFilter::range_update(const RangeReading& reading) {
  if (!initialized_ || !reading.valid || !std::isfinite(reading.range_m)) return false;
  const Mat3& R = state_.R_world_body;
  const double cos_tilt = R(2, 2);
  if (cos_tilt < std::cos(options_.range_max_tilt_rad)) return false;
  if (!floor_z_m_) {
    floor_z_m_ = state_.p_world_m.z() - reading.range_m * cos_tilt;
    return false;
  }
  const double h = state_.p_world_m.z() - *floor_z_m_;
  const double predicted = h / cos_tilt;
  const auto n = P_.rows();
  MatX H = MatX::Zero(1, n);
  // Written through the data pointer: GCC 12 at -O2 (the TSan CI build) reports H(0, j) on a
  // dynamic 1×n matrix as a "potential null pointer dereference" (-Werror). 1×n: column j is
  // row[j].
  double* row = H.data();
  if (row == nullptr) return false;
  row[kPos + 2] = 1.0 / cos_tilt;
  // cos_tilt = e3ᵀ·exp(δθ)·R̂·e3 → ∂/∂δθ = −e3ᵀ[R̂e3]×; predicted = h / cos_tilt.
  // With a = R̂e3 (body z in world), −e3ᵀ[a]× = (a_y, −a_x, 0).
  const double k = -h / (cos_tilt * cos_tilt);
  row[kTheta] = k * R(1, 2);
  row[kTheta + 1] = -k * R(0, 2);
  VecX r(1);
  r(0) = reading.range_m - predicted;
  const double var = options_.range_sigma_m * options_.range_sigma_m;
  const double S = (H * P_ * H.transpose())(0, 0) + var;
  const double gamma = r(0) * r(0) / S;
  if (!std::isfinite(gamma) || gamma > chi2_95(1) * options_.range_chi2_multiplier) {
    ++stats_.range_rejected;
    if (++range_rejected_in_row_ >= options_.range_relearn_after) {
      floor_z_m_.reset();  // the floor moved (step, table): learn it again
      range_rejected_in_row_ = 0;
    }
    return false;
  }
  range_rejected_in_row_ = 0;
  ekf_update(H, r, var);
  ++stats_.range_updates;
  return true;
}

void MsckfFilter::ekf_update(const MatX& H, const VecX& r, double noise_var) {
  const MatX K = kalman_gain(P_, H, noise_var);
  const VecX dx = K * r;
  joseph_update(P_, K, H, noise_var);
  inject(dx);
}

void MsckfFilter::inject(const VecX& dx) {
  state_.R_world_body = exp_so3(dx.segment<3>(kTheta)) * state_.R_world_body;
  state_.p_world_m += dx.segment<3>(kPos);
  state_.v_world_m_s += dx.segment<3>(kVel);
  state_.gyro_bias_rad_s += dx.segment<3>(kBg);
  state_.accel_bias_m_s2 += dx.segment<3>(kBa);
  for (size_t i = 0; i < clones_.size(); ++i) {
    const auto o = static_cast<Eigen::Index>(kImuDim + kCloneDim * i);
    if (o + kCloneDim > dx.size()) break;
    clones_[i].R_world_body = exp_so3(dx.segment<3>(o)) * clones_[i].R_world_body;
    clones_[i].p_world_m += dx.segment<3>(o + 3);
  }
  // Re-orthonormalise (accumulated exp products drift slowly).
  const Eigen::Quaterniond q(state_.R_world_body);
  state_.R_world_body = q.normalized().toRotationMatrix();
}

Divergence MsckfFilter::check_divergence() const {
  if (!initialized_) return Divergence::kNone;
  if (!P_.allFinite() || !state_.p_world_m.allFinite() || !state_.v_world_m_s.allFinite() ||
      !state_.R_world_body.allFinite()) {
    return Divergence::kCovariance;
  }
  const double pos_var = P_.block<3, 3>(kPos, kPos).diagonal().maxCoeff();
  const double max_sigma = options_.diverge_max_position_sigma_m;
  if (pos_var > max_sigma * max_sigma || P_.diagonal().minCoeff() < -1e-9) {
    return Divergence::kCovariance;
  }
  if (state_.v_world_m_s.norm() > options_.diverge_max_speed_m_s) return Divergence::kVelocity;
  if (high_chi2_frames_ >= options_.diverge_chi2_frames) return Divergence::kInnovation;
  if (feature_starved_frames_ >= options_.diverge_starved_frames) return Divergence::kStarvation;
  return Divergence::kNone;
}

}  // namespace vn::vio
