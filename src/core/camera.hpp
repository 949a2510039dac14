#pragma once
// Camera calibration as every consumer sees it (intrinsics, distortion, mount, time offset).

#include <array>

#include "core/geometry.hpp"

namespace vn {

/// Lens distortion model (Kalibr names: radtan = OpenCV's k1 k2 p1 p2; equidistant = fisheye).
enum class DistortionModel { kNone, kRadtan, kEquidistant };

/// Intrinsics, distortion, camera-to-body transform and camera-IMU time offset of one camera.
struct CameraCalibration {
  int width{640};        ///< image width [px]
  int height{480};       ///< image height [px]
  double fx{400.0};      ///< focal length x [px]
  double fy{400.0};      ///< focal length y [px]
  double cx{319.5};      ///< principal point x [px] (OpenCV pixel-centre convention)
  double cy{239.5};      ///< principal point y [px]
  DistortionModel model{DistortionModel::kRadtan};  ///< distortion model of `distortion`
  std::array<double, 4> distortion{0.0, 0.0, 0.0, 0.0};  ///< radtan k1 k2 p1 p2 / equidistant k1..k4
  Iso3 T_body_cam{Iso3::Identity()};  ///< maps camera-frame points into the body (IMU) frame
  double timeshift_cam_imu_s{0.0};    ///< Kalibr: t_imu = t_cam + shift [s]
  bool placeholder{true};  ///< true until a real calibration is loaded (VIO refuses placeholders)
};

/// Rotation from the downward camera's optical frame (x right, y down, z along the axis) to the
/// body FLU frame for a camera looking straight down with the image top toward the nose.
/// Image right is body right (−y FLU), image down is toward the tail (−x), the axis is −z.
inline Mat3 R_body_cam_downward() {
  Mat3 r;
  r << 0, -1, 0,   // body x (forward) = −(image y)
      -1, 0, 0,    // body y (left)    = −(image x)
      0, 0, -1;    // body z (up)      = −(optical axis)
  return r;
}

}  // namespace vn
