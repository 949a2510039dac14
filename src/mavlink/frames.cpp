#include "mavlink/frames.hpp"

#include <cmath>

namespace vn::mavlink {

FrdPose to_frd(const Vec3& p_world_m, const Quat& q_world_body, const Vec3& v_world_m_s,
               const Mat6& pose_cov, const Mat3& vel_cov) {
  const Mat3 d = flu_to_frd();
  const Mat3 r_world_body = q_world_body.normalized().toRotationMatrix();
  const Mat3 r_frd_body = d * r_world_body * d;
  FrdPose out;
  out.position_frd_m = d * p_world_m;
  out.q_frd_body = Quat(r_frd_body).normalized();
  if (out.q_frd_body.w() < 0) out.q_frd_body.coeffs() *= -1.0;  // canonical hemisphere
  out.velocity_frd_m_s = d * v_world_m_s;
  const Mat3 r_body_frd = r_frd_body.transpose();
  out.velocity_body_m_s = r_body_frd * out.velocity_frd_m_s;
  Mat6 j = Mat6::Zero();
  j.topLeftCorner<3, 3>() = d;
  j.bottomRightCorner<3, 3>() = d;  // rotation-vector errors flip the same two axes
  out.pose_covariance = j * pose_cov * j.transpose();
  out.velocity_cov_frd = d * vel_cov * d.transpose();
  out.velocity_cov_body = r_body_frd * out.velocity_cov_frd * r_body_frd.transpose();
  return out;
}

Vec3 euler_zyx(const Quat& q_frd_body) {
  const Mat3 r = q_frd_body.normalized().toRotationMatrix();
  const double roll = std::atan2(r(2, 1), r(2, 2));
  const double pitch = -std::asin(std::clamp(r(2, 0), -1.0, 1.0));
  const double yaw = std::atan2(r(1, 0), r(0, 0));
  return {roll, pitch, yaw};
}

std::array<float, 21> upper_triangle(const Mat6& m) {
  std::array<float, 21> out{};
  size_t k = 0;
  for (int i = 0; i < 6; ++i) {
    for (int j = i; j < 6; ++j) out[k++] = static_cast<float>(m(i, j));
  }
  return out;
}

}  // namespace vn::mavlink
