#pragma once
// Pinhole camera with radial-tangential distortion (Kalibr "pinhole-radtan", OpenCV k1 k2 p1 p2).

#include <array>
#include <optional>
#include <string_view>

#include "core/geometry.hpp"
#include "core/result.hpp"

namespace vn::sim {

/// Intrinsics of the simulated camera; pixel centres are at integer coordinates (OpenCV).
struct CameraIntrinsics {
  int width{640};    ///< image width [px]
  int height{480};   ///< image height [px]
  double fx{400.0};  ///< focal length x [px]; 400 px on 640 gives ~77° HFOV, a typical flow cam
  double fy{400.0};  ///< focal length y [px]
  double cx{319.5};  ///< principal point x [px]
  double cy{239.5};  ///< principal point y [px]
  /// k1 k2 p1 p2; mild barrel distortion by default so consumers exercise undistortion.
  std::array<double, 4> radtan{-0.06, 0.008, 0.0004, -0.0003};
};

/// Checks ranges of every field; the message names the field under `prefix` ("camera.fx").
Status validate(const CameraIntrinsics& intrinsics, std::string_view prefix);

/// Default mount of the downward camera, image top toward the nose (DESIGN §6): camera x (u,
/// right) = body −y (FLU), camera y (v, down) = body −x (toward the tail), camera z = body −z.
Iso3 default_T_body_cam();

/// Forward-looking mount (VIO in a room or corridor): camera z (optical axis) = body +x, camera x
/// (u, right) = body −y, camera y (v, down) = body −z; at the body origin.
Iso3 forward_T_body_cam();

/// Projection and its inverse for one camera.
class CameraModel {
 public:
  explicit CameraModel(const CameraIntrinsics& intrinsics) : k_(intrinsics) {}

  /// Distorted normalised coordinates of undistorted normalised coordinates (x/z, y/z).
  [[nodiscard]] Vec2 distort(const Vec2& xn) const;
  /// Inverse of distort by Gauss–Newton; nullopt if it does not converge (outside the lens).
  [[nodiscard]] std::optional<Vec2> undistort(const Vec2& xd) const;
  /// Pixel of a point in the camera frame; nullopt when it is not in front of the camera.
  [[nodiscard]] std::optional<Vec2> project(const Vec3& p_cam) const;
  /// Ray (x, y, 1) in the camera frame through a pixel; nullopt if undistortion fails.
  [[nodiscard]] std::optional<Vec3> unproject(const Vec2& px) const;
  /// True when the pixel lies inside the image (centres 0..w-1, 0..h-1, half-pixel border).
  [[nodiscard]] bool in_image(const Vec2& px) const;
  /// The intrinsics this model was built from.
  [[nodiscard]] const CameraIntrinsics& intrinsics() const { return k_; }

 private:
  CameraIntrinsics k_;
};

}  // namespace vn::sim
