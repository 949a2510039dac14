#pragma once
// The MAVLink edge's frame conversions: the estimator's world (gravity-aligned, z up, x = initial
// forward) and body FLU become MAVLink's LOCAL_FRD / BODY_FRD (and NED-style local for VPE/VSE).

#include <array>

#include "core/geometry.hpp"

namespace vn::mavlink {

/// The 180° rotation about x that maps FLU/z-up axes to FRD/z-down axes (its own inverse).
inline Mat3 flu_to_frd() {
  return Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
}

/// A VIO pose and velocity expressed in MAVLink's frames.
struct FrdPose {
  Vec3 position_frd_m;     ///< in LOCAL_FRD [m], z down
  Quat q_frd_body;         ///< attitude of body FRD in LOCAL_FRD
  Vec3 velocity_frd_m_s;   ///< in LOCAL_FRD [m/s]
  Vec3 velocity_body_m_s;  ///< in BODY_FRD [m/s]
  Mat6 pose_covariance;    ///< [x y z roll pitch yaw] in FRD axes
  Mat3 velocity_cov_frd;   ///< [m^2/s^2] in LOCAL_FRD
  Mat3 velocity_cov_body;  ///< [m^2/s^2] in BODY_FRD
};

/// Converts a world-z-up / body-FLU pose, velocity and covariances to FRD.
FrdPose to_frd(const Vec3& p_world_m, const Quat& q_world_body, const Vec3& v_world_m_s,
               const Mat6& pose_cov, const Mat3& vel_cov);

/// Roll, pitch, yaw [rad] (aerospace Z-Y-X) of an FRD attitude.
Vec3 euler_zyx(const Quat& q_frd_body);

/// Row-major upper triangle (21 values) of a symmetric 6x6 matrix, as MAVLink covariances are sent.
std::array<float, 21> upper_triangle(const Mat6& m);

}  // namespace vn::mavlink
