#include "sim/camera_model.hpp"

#include <cmath>

namespace vn::sim {

Status validate(const CameraIntrinsics& k, std::string_view prefix) {
  if (k.width < 16 || k.width > 4096) {
    return fail(ErrorCode::kOutOfRange, "{}.width: must be in [16, 4096], got {}", prefix, k.width);
  }
  if (k.height < 16 || k.height > 4096) {
    return fail(ErrorCode::kOutOfRange, "{}.height: must be in [16, 4096], got {}", prefix,
                k.height);
  }
  if (!(k.fx > 1.0 && k.fx < 1e5)) {
    return fail(ErrorCode::kOutOfRange, "{}.fx: must be in (1, 1e5) px, got {}", prefix, k.fx);
  }
  if (!(k.fy > 1.0 && k.fy < 1e5)) {
    return fail(ErrorCode::kOutOfRange, "{}.fy: must be in (1, 1e5) px, got {}", prefix, k.fy);
  }
  if (!(k.cx >= 0.0 && k.cx <= k.width - 1)) {
    return fail(ErrorCode::kOutOfRange, "{}.cx: must be inside the image [0, {}], got {}", prefix,
                k.width - 1, k.cx);
  }
  if (!(k.cy >= 0.0 && k.cy <= k.height - 1)) {
    return fail(ErrorCode::kOutOfRange, "{}.cy: must be inside the image [0, {}], got {}", prefix,
                k.height - 1, k.cy);
  }
  for (size_t i = 0; i < k.radtan.size(); ++i) {
    if (!std::isfinite(k.radtan[i]) || std::abs(k.radtan[i]) > 2.0) {
      return fail(ErrorCode::kOutOfRange, "{}.radtan[{}]: must be finite and |.| <= 2, got {}",
                  prefix, i, k.radtan[i]);
    }
  }
  // Every pixel must undistort, or the renderer would have holes.
  const CameraModel model(k);
  for (const Vec2& corner :
       {Vec2(0, 0), Vec2(k.width - 1, 0), Vec2(0, k.height - 1), Vec2(k.width - 1, k.height - 1)}) {
    if (!model.unproject(corner)) {
      return fail(ErrorCode::kInvalidArgument,
                  "{}.radtan: distortion is not invertible at pixel ({}, {})", prefix, corner.x(),
                  corner.y());
    }
  }
  return ok();
}

Iso3 default_T_body_cam() {
  Mat3 r_body_cam;
  // Columns: camera x, y, z axes expressed in the body (FLU) frame.
  r_body_cam.col(0) = Vec3(0, -1, 0);
  r_body_cam.col(1) = Vec3(-1, 0, 0);
  r_body_cam.col(2) = Vec3(0, 0, -1);
  Iso3 t = Iso3::Identity();
  t.linear() = r_body_cam;
  return t;
}

Iso3 forward_T_body_cam() {
  Mat3 r_body_cam;
  // Columns: camera x, y, z axes expressed in the body (FLU) frame.
  r_body_cam.col(0) = Vec3(0, -1, 0);
  r_body_cam.col(1) = Vec3(0, 0, -1);
  r_body_cam.col(2) = Vec3(1, 0, 0);
  Iso3 t = Iso3::Identity();
  t.linear() = r_body_cam;
  return t;
}

Vec2 CameraModel::distort(const Vec2& xn) const {
  const double k1 = k_.radtan[0];
  const double k2 = k_.radtan[1];
  const double p1 = k_.radtan[2];
  const double p2 = k_.radtan[3];
  const double x = xn.x();
  const double y = xn.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + k1 * r2 + k2 * r2 * r2;
  return {x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
          y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y};
}

std::optional<Vec2> CameraModel::undistort(const Vec2& xd) const {
  const double k1 = k_.radtan[0];
  const double k2 = k_.radtan[1];
  const double p1 = k_.radtan[2];
  const double p2 = k_.radtan[3];
  Vec2 xn = xd;
  for (int it = 0; it < 30; ++it) {
    const double x = xn.x();
    const double y = xn.y();
    const double r2 = x * x + y * y;
    const double radial = 1.0 + k1 * r2 + k2 * r2 * r2;
    const double dradial = k1 + 2.0 * k2 * r2;  // d radial / d r2
    Eigen::Matrix2d j;
    j(0, 0) = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
    j(0, 1) = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    j(1, 0) = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    j(1, 1) = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
    const Vec2 err = distort(xn) - xd;
    if (err.squaredNorm() < 1e-26) return xn;
    if (std::abs(j.determinant()) < 1e-9) return std::nullopt;
    xn -= j.inverse() * err;
    if (!xn.allFinite() || xn.squaredNorm() > 1e4) return std::nullopt;
  }
  if ((distort(xn) - xd).norm() < 1e-10) return xn;
  return std::nullopt;
}

std::optional<Vec2> CameraModel::project(const Vec3& p_cam) const {
  if (!(p_cam.z() > 1e-9)) return std::nullopt;
  const Vec2 xd = distort(Vec2(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z()));
  return Vec2(k_.fx * xd.x() + k_.cx, k_.fy * xd.y() + k_.cy);
}

std::optional<Vec3> CameraModel::unproject(const Vec2& px) const {
  const Vec2 xd((px.x() - k_.cx) / k_.fx, (px.y() - k_.cy) / k_.fy);
  const auto xn = undistort(xd);
  if (!xn) return std::nullopt;
  return Vec3(xn->x(), xn->y(), 1.0);
}

bool CameraModel::in_image(const Vec2& px) const {
  return px.x() >= -0.5 && px.y() >= -0.5 && px.x() <= k_.width - 0.5 && px.y() <= k_.height - 0.5;
}

}  // namespace vn::sim
