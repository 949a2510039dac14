#pragma once
// The simulator's camera as the calibration every consumer takes (one place for the mapping).

#include "core/camera.hpp"
#include "sim/simulator.hpp"

namespace vn::sim {

/// Intrinsics, radtan distortion, mount and time offset of a simulation run, as a real
/// (non-placeholder) calibration: the simulator knows its own truth.
inline CameraCalibration calibration_of(const SimOptions& options) {
  const CameraIntrinsics& k = options.camera;
  CameraCalibration c;
  c.width = k.width;
  c.height = k.height;
  c.fx = k.fx;
  c.fy = k.fy;
  c.cx = k.cx;
  c.cy = k.cy;
  c.model = DistortionModel::kRadtan;
  c.distortion = k.radtan;
  c.T_body_cam = options.T_body_cam;
  c.timeshift_cam_imu_s = options.timeshift_cam_imu_s;
  c.placeholder = false;
  return c;
}

}  // namespace vn::sim
