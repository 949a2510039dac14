#include "calibration/timeshift.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

namespace vn::calibration {
namespace {

Vec3 gyro_at(const std::vector<ImuSample>& imu, size_t i, double t_ns) {
  const auto& a = imu[i];
  const auto& b = imu[i + 1];
  const double span = static_cast<double>(b.t_sample_ns - a.t_sample_ns);
  const double w = span > 0 ? (t_ns - static_cast<double>(a.t_sample_ns)) / span : 0.0;
  return (1.0 - w) * a.gyro_rad_s + w * b.gyro_rad_s;
}

struct Pair {
  double t0_ns;
  double t1_ns;
  Vec3 omega_cam;  // mean camera rate over the pair [rad/s], camera frame
};

struct Problem {
  std::vector<Pair> pairs;
  const std::vector<ImuSample>* imu{nullptr};
  TimeshiftOptions opt;
};

struct Fit {
  double cost{std::numeric_limits<double>::infinity()};
  Mat3 R{Mat3::Identity()};
  Vec3 bias{Vec3::Zero()};
};

Fit fit_at(const Problem& p, double shift_s, int* evaluations) {
  if (evaluations != nullptr) ++*evaluations;
  const double shift_ns = shift_s * 1e9;
  std::vector<Vec3> w_imu;
  w_imu.reserve(p.pairs.size());
  for (const auto& pr : p.pairs) {
    auto r = integrate_gyro(*p.imu, pr.t0_ns + shift_ns, pr.t1_ns + shift_ns);
    if (!r) return {};
    w_imu.push_back(log_so3(*r) / ((pr.t1_ns - pr.t0_ns) * 1e-9));
  }
  const size_t n = w_imu.size();
  Vec3 mc = Vec3::Zero();
  Vec3 mi = Vec3::Zero();
  if (p.opt.remove_gyro_bias) {
    for (size_t i = 0; i < n; ++i) {
      mc += p.pairs[i].omega_cam;
      mi += w_imu[i];
    }
    mc /= static_cast<double>(n);
    mi /= static_cast<double>(n);
  }
  Mat3 h = Mat3::Zero();
  for (size_t i = 0; i < n; ++i) h += (w_imu[i] - mi) * (p.pairs[i].omega_cam - mc).transpose();
  Eigen::JacobiSVD<Mat3> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  Fit f;
  f.R = svd.matrixV() * d * svd.matrixU().transpose();  // ω_cam ≈ R (ω_imu − b)
  double sum = 0.0;
  for (size_t i = 0; i < n; ++i) {
    sum += ((p.pairs[i].omega_cam - mc) - f.R * (w_imu[i] - mi)).squaredNorm();
  }
  f.cost = std::sqrt(sum / static_cast<double>(n));
  // ω_cam = R ω_imu + (mc − R mi) = R (ω_imu − b) ⇒ b = mi − Rᵀ mc.
  f.bias = mi - f.R.transpose() * mc;
  return f;
}

Result<Problem> build(const std::vector<CameraRotationSample>& frames,
                      const std::vector<ImuSample>& imu, const TimeshiftOptions& o) {
  if (!(o.search_range_s > 0.0 && o.search_range_s <= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "timeshift.search_range_s: must be in (0, 1], got {}",
                o.search_range_s);
  }
  if (!(o.coarse_step_s > 0.0 && o.coarse_step_s <= o.search_range_s)) {
    return fail(ErrorCode::kOutOfRange, "timeshift.coarse_step_s: must be in (0, range], got {}",
                o.coarse_step_s);
  }
  if (!(o.refine_tol_s > 0.0)) {
    return fail(ErrorCode::kOutOfRange, "timeshift.refine_tol_s: must be > 0, got {}",
                o.refine_tol_s);
  }
  if (imu.size() < 2) {
    return fail(ErrorCode::kInvalidArgument, "imu: no IMU samples in the calibration window");
  }
  for (size_t i = 1; i < imu.size(); ++i) {
    if (imu[i].t_sample_ns <= imu[i - 1].t_sample_ns) {
      return fail(ErrorCode::kInvalidArgument, "imu[{}]: timestamps must increase ({} after {})", i,
                  imu[i].t_sample_ns, imu[i - 1].t_sample_ns);
    }
  }
  for (size_t i = 1; i < frames.size(); ++i) {
    if (frames[i].t_ns <= frames[i - 1].t_ns) {
      return fail(ErrorCode::kInvalidArgument, "frames[{}]: timestamps must increase", i);
    }
  }
  Problem p;
  p.imu = &imu;
  p.opt = o;
  const double range_ns = o.search_range_s * 1e9;
  const auto t_first = static_cast<double>(imu.front().t_sample_ns);
  const auto t_last = static_cast<double>(imu.back().t_sample_ns);
  double sum_sq = 0.0;
  for (size_t i = 0; i + 1 < frames.size(); ++i) {
    const auto t0 = static_cast<double>(frames[i].t_ns);
    const auto t1 = static_cast<double>(frames[i + 1].t_ns);
    if ((t1 - t0) * 1e-9 > o.max_pair_dt_s) continue;
    // Only pairs the IMU covers at every candidate shift, so every shift scores the same set.
    if (t0 - range_ns < t_first || t1 + range_ns > t_last) continue;
    const Mat3 r_c0_c1 = frames[i].R_cam_board * frames[i + 1].R_cam_board.transpose();
    Pair pr{t0, t1, log_so3(r_c0_c1) / ((t1 - t0) * 1e-9)};
    sum_sq += pr.omega_cam.squaredNorm();
    p.pairs.push_back(pr);
  }
  if (static_cast<int>(p.pairs.size()) < o.min_pairs) {
    return fail(ErrorCode::kInvalidArgument,
                "imu: only {} frame pairs lie inside the IMU window [{}, {}] ns widened by ±{} s; "
                "need {} (record IMU from before the first to after the last frame)",
                p.pairs.size(), imu.front().t_sample_ns, imu.back().t_sample_ns, o.search_range_s,
                o.min_pairs);
  }
  const double rate_rms = std::sqrt(sum_sq / static_cast<double>(p.pairs.size()));
  if (rate_rms < o.min_motion_rad_s) {
    return fail(ErrorCode::kInvalidArgument,
                "frames: camera barely rotates (RMS {:.3f} rad/s < {:.3f}); rotate the camera "
                "while recording so the time offset is observable",
                rate_rms, o.min_motion_rad_s);
  }
  return p;
}

}  // namespace

Result<Mat3> integrate_gyro(const std::vector<ImuSample>& imu, double t0_ns, double t1_ns) {
  if (imu.size() < 2 || t0_ns < static_cast<double>(imu.front().t_sample_ns) ||
      t1_ns > static_cast<double>(imu.back().t_sample_ns) || t1_ns < t0_ns) {
    return fail(ErrorCode::kOutOfRange, "gyro does not cover [{}, {}] ns", t0_ns, t1_ns);
  }
  // First sample at or before t0.
  auto it = std::upper_bound(imu.begin(), imu.end(), t0_ns, [](double t, const ImuSample& s) {
    return t < static_cast<double>(s.t_sample_ns);
  });
  size_t i = static_cast<size_t>(std::max<std::ptrdiff_t>(0, (it - imu.begin()) - 1));
  Mat3 r = Mat3::Identity();
  double t = t0_ns;
  while (t < t1_ns && i + 1 < imu.size()) {
    const double seg_end = std::min(t1_ns, static_cast<double>(imu[i + 1].t_sample_ns));
    if (seg_end > t) {
      // Midpoint rule on the linear interpolant is exact for the mean rate of the segment.
      const Vec3 w = gyro_at(imu, i, 0.5 * (t + seg_end));
      r = r * exp_so3(w * ((seg_end - t) * 1e-9));
      t = seg_end;
    }
    ++i;
  }
  return r;
}

Result<double> timeshift_cost(const std::vector<CameraRotationSample>& frames,
                              const std::vector<ImuSample>& imu, double shift_s,
                              const TimeshiftOptions& options) {
  auto p = build(frames, imu, options);
  if (!p) return tl::unexpected(p.error());
  return fit_at(*p, shift_s, nullptr).cost;
}

Result<TimeshiftResult> estimate_timeshift(const std::vector<CameraRotationSample>& frames,
                                           const std::vector<ImuSample>& imu,
                                           const TimeshiftOptions& o) {
  auto built = build(frames, imu, o);
  if (!built) return tl::unexpected(built.error());
  const Problem& p = *built;
  TimeshiftResult out;
  int evals = 0;
  const auto cost = [&](double s) { return fit_at(p, s, &evals).cost; };

  double lo = -o.search_range_s;
  double hi = o.search_range_s;
  if (o.coarse_grid) {
    const int steps = static_cast<int>(std::ceil(2.0 * o.search_range_s / o.coarse_step_s));
    double best = std::numeric_limits<double>::infinity();
    int best_i = 0;
    for (int i = 0; i <= steps; ++i) {
      const double s = -o.search_range_s + i * (2.0 * o.search_range_s / steps);
      const double c = cost(s);
      if (c < best) {
        best = c;
        best_i = i;
      }
    }
    const double step = 2.0 * o.search_range_s / steps;
    const double centre = -o.search_range_s + best_i * step;
    lo = std::max(-o.search_range_s, centre - step);
    hi = std::min(o.search_range_s, centre + step);
  }
  // Golden-section on [lo, hi].
  const double g = (std::sqrt(5.0) - 1.0) / 2.0;
  double a = lo;
  double b = hi;
  double x1 = b - g * (b - a);
  double x2 = a + g * (b - a);
  double f1 = cost(x1);
  double f2 = cost(x2);
  while (b - a > o.refine_tol_s) {
    if (f1 < f2) {
      b = x2;
      x2 = x1;
      f2 = f1;
      x1 = b - g * (b - a);
      f1 = cost(x1);
    } else {
      a = x1;
      x1 = x2;
      f1 = f2;
      x2 = a + g * (b - a);
      f2 = cost(x2);
    }
  }
  const double shift = 0.5 * (a + b);
  const Fit f = fit_at(p, shift, &evals);
  if (!std::isfinite(f.cost)) return fail(ErrorCode::kInternal, "timeshift: cost not finite");
  out.timeshift_cam_imu_s = shift;
  out.R_cam_imu = f.R;
  out.gyro_bias_rad_s = f.bias;
  out.residual_rad_s = f.cost;
  out.pairs = static_cast<int>(p.pairs.size());
  double sq = 0.0;
  for (const auto& pr : p.pairs) sq += pr.omega_cam.squaredNorm();
  out.camera_rate_rms_rad_s = std::sqrt(sq / static_cast<double>(p.pairs.size()));
  out.cost_evaluations = evals;
  return out;
}

}  // namespace vn::calibration
