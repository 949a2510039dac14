#include "vio/affine_patch.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>

namespace vn::vio {
namespace {

// Bilinear sample of an 8-bit image; false when (x, y) has no 2×2 neighbourhood inside.
bool sample(const cv::Mat& gray, double x, double y, double& value) {
  if (!(x >= 0.0 && y >= 0.0 && x < gray.cols - 1.0 && y < gray.rows - 1.0)) return false;
  const int ix = static_cast<int>(x);
  const int iy = static_cast<int>(y);
  const double fx = x - ix;
  const double fy = y - iy;
  const uchar* r0 = gray.ptr<uchar>(iy) + ix;
  const uchar* r1 = gray.ptr<uchar>(iy + 1) + ix;
  value = (1.0 - fy) * ((1.0 - fx) * r0[0] + fx * r0[1]) + fy * ((1.0 - fx) * r1[0] + fx * r1[1]);
  return true;
}

}  // namespace

std::optional<AffineTemplate> make_affine_template(const cv::Mat& gray, const Vec2& center_px,
                                                   int half, double min_eigen) {
  if (gray.empty() || gray.type() != CV_8UC1 || half < 1) return std::nullopt;
  AffineTemplate t;
  t.half = half;
  const int side = 2 * half + 1;
  const auto n = static_cast<std::size_t>(side * side);
  t.values.resize(n);
  t.steepest.resize(6 * n);
  double sum = 0.0;
  double sum_sq = 0.0;
  Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix2d translation = Eigen::Matrix2d::Zero();
  std::size_t k = 0;
  for (int v = -half; v <= half; ++v) {
    for (int u = -half; u <= half; ++u, ++k) {
      const double x = center_px.x() + u;
      const double y = center_px.y() + v;
      double c = 0, l = 0, r = 0, up = 0, dn = 0;
      if (!sample(gray, x, y, c) || !sample(gray, x - 1.0, y, l) || !sample(gray, x + 1.0, y, r) ||
          !sample(gray, x, y - 1.0, up) || !sample(gray, x, y + 1.0, dn)) {
        return std::nullopt;
      }
      const double gx = 0.5 * (r - l);
      const double gy = 0.5 * (dn - up);
      t.values[k] = static_cast<float>(c);
      sum += c;
      sum_sq += c * c;
      Eigen::Matrix<double, 6, 1> s;
      s << gx * u, gy * u, gx * v, gy * v, gx, gy;
      for (Eigen::Index j = 0; j < 6; ++j) {
        t.steepest[static_cast<std::size_t>(j) * n + k] = static_cast<float>(s(j));
      }
      h += s * s.transpose();
      translation += s.tail<2>() * s.tail<2>().transpose();
    }
  }
  const double mean = sum / static_cast<double>(n);
  for (auto& value : t.values) value = static_cast<float>(static_cast<double>(value) - mean);
  t.stddev = std::sqrt(std::max(0.0, sum_sq / static_cast<double>(n) - mean * mean));
  // An edge or a flat patch slides along itself: no template (the track stays KLT-only).
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> te(translation);
  if (te.eigenvalues()(0) / static_cast<double>(n) < min_eigen) return std::nullopt;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> he(h);
  if (!(he.eigenvalues()(0) > 1e-9 * he.eigenvalues()(5))) return std::nullopt;
  t.hessian_inv = h.inverse();
  return t;
}

std::optional<AffineFit> align_affine(const AffineTemplate& tmpl, const cv::Mat& gray,
                                      const Mat2& A0, const Vec2& p0, int max_iterations,
                                      double epsilon_px) {
  if (gray.empty() || gray.type() != CV_8UC1 || tmpl.values.empty()) return std::nullopt;
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  m.topLeftCorner<2, 2>() = A0;
  m.topRightCorner<2, 1>() = p0;
  const int half = tmpl.half;
  const std::size_t n = tmpl.values.size();
  std::vector<float> residual(n);
  AffineFit fit;
  for (int it = 0; it < max_iterations; ++it) {
    const double det = m.topLeftCorner<2, 2>().determinant();
    if (!(det > 0.25 && det < 4.0)) return std::nullopt;  // folded or absurd zoom
    // The warped patch must stay inside: its four corners bound it (the warp is affine).
    for (const int cu : {-half, half}) {
      for (const int cv : {-half, half}) {
        const double x = m(0, 0) * cu + m(0, 1) * cv + m(0, 2);
        const double y = m(1, 0) * cu + m(1, 1) * cv + m(1, 2);
        if (!(x >= 0.0 && y >= 0.0 && x < gray.cols - 1.0 && y < gray.rows - 1.0)) {
          return std::nullopt;
        }
      }
    }
    double sum = 0.0;
    std::size_t k = 0;
    for (int v = -half; v <= half; ++v) {
      double x = m(0, 0) * -half + m(0, 1) * v + m(0, 2);
      double y = m(1, 0) * -half + m(1, 1) * v + m(1, 2);
      for (int u = -half; u <= half; ++u, ++k, x += m(0, 0), y += m(1, 0)) {
        // Inside by the corner test; the clamp only guards rounding at the far edge.
        const int ix = std::min(static_cast<int>(x), gray.cols - 2);
        const int iy = std::min(static_cast<int>(y), gray.rows - 2);
        const auto fx = static_cast<float>(x - ix);
        const auto fy = static_cast<float>(y - iy);
        const uchar* r0 = gray.ptr<uchar>(iy) + ix;
        const uchar* r1 = r0 + gray.step[0];
        const float top = static_cast<float>(r0[0]) + fx * static_cast<float>(r0[1] - r0[0]);
        const float bottom = static_cast<float>(r1[0]) + fx * static_cast<float>(r1[1] - r1[0]);
        residual[k] = top + fy * (bottom - top);
        sum += static_cast<double>(residual[k]);
      }
    }
    const auto mean = static_cast<float>(sum / static_cast<double>(n));
    double sq = 0.0;
    for (k = 0; k < n; ++k) {
      residual[k] = (residual[k] - mean) - tmpl.values[k];
      sq += static_cast<double>(residual[k] * residual[k]);
    }
    const auto rows = static_cast<Eigen::Index>(n);
    const Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 6>> sd(tmpl.steepest.data(), rows,
                                                                       6);
    const Eigen::Map<const Eigen::VectorXf> r(residual.data(), rows);
    const Eigen::Matrix<double, 6, 1> b = (sd.transpose() * r).cast<double>();
    fit.residual_rms = std::sqrt(sq / static_cast<double>(n));
    const Eigen::Matrix<double, 6, 1> d = tmpl.hessian_inv * b;
    Eigen::Matrix3d step = Eigen::Matrix3d::Identity();
    step(0, 0) += d(0);
    step(1, 0) = d(1);
    step(0, 1) = d(2);
    step(1, 1) += d(3);
    step(0, 2) = d(4);
    step(1, 2) = d(5);
    // Inverse compositional: W ← W ∘ W(Δp)⁻¹. Converged when no patch corner moves more: the
    // warp's linear part must settle too, or the next frame starts from a wrong zoom.
    m = m * step.inverse();
    fit.iterations = it + 1;
    double motion = 0.0;
    for (const int cu : {-half, half}) {
      for (const int cv : {-half, half}) {
        const Vec2 moved(d(0) * cu + d(2) * cv + d(4), d(1) * cu + d(3) * cv + d(5));
        motion = std::max(motion, moved.norm());
      }
    }
    if (!std::isfinite(motion)) return std::nullopt;
    if (motion < epsilon_px) {
      fit.A = m.topLeftCorner<2, 2>();
      fit.p = m.topRightCorner<2, 1>();
      return fit;
    }
  }
  return std::nullopt;
}

}  // namespace vn::vio
