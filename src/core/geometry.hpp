#pragma once
// Geometry types (Eigen) and frame conventions shared by every module.
//
// Naming: T_a_b maps points from frame b into frame a (p_a = T_a_b * p_b). Frames:
//   world  gravity-aligned, z up (ENU-like, as EuRoC and the simulator use)
//   body   the IMU/body frame, FLU (x forward, y left, z up) unless a name says FRD
//   cam    optical frame: x right, y down, z along the optical axis
// Conversions to NED/FRD happen only at the MAVLink edge (DESIGN §6).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vn {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Quat = Eigen::Quaterniond;
using Iso3 = Eigen::Isometry3d;

/// Skew-symmetric matrix so that skew(a) * b == a.cross(b).
inline Mat3 skew(const Vec3& v) {
  Mat3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/// Rotation matrix for a rotation vector (axis * angle, radians).
inline Mat3 exp_so3(const Vec3& rotvec) {
  const double angle = rotvec.norm();
  if (angle < 1e-12) return Mat3::Identity() + skew(rotvec);
  return Eigen::AngleAxisd(angle, rotvec / angle).toRotationMatrix();
}

/// Rotation vector (axis * angle, radians) of a rotation matrix.
inline Vec3 log_so3(const Mat3& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.axis() * aa.angle();
}

}  // namespace vn
