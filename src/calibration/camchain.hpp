#pragma once
// Kalibr camchain YAML: read, write, validate (DESIGN §7).
//
// Written as `%YAML 1.1` + `---`, block lists indented under their key and floats always with a
// decimal point: the form both Kalibr's parser (PyYAML) and OpenCV's FileStorage (OpenVINS)
// read. Kalibr's T_cam_imu maps IMU-frame points into the camera: T_cam_imu = T_body_cam⁻¹.

#include <string>
#include <string_view>
#include <vector>

#include "core/camera.hpp"
#include "core/result.hpp"

namespace vn::calibration {

/// One camera of a camchain.
struct CamchainCamera {
  CameraCalibration calibration;            ///< intrinsics, distortion, T_body_cam, timeshift
  std::string rostopic{"/cam0/image_raw"};  ///< Kalibr's topic name (informational here)
  std::vector<int> cam_overlaps;            ///< indices of cameras sharing the view
};

/// All cameras, cam0 first.
struct Camchain {
  std::vector<CamchainCamera> cameras;  ///< cam0, cam1, ...
};

/// Validation outcome that is not an error (e.g. a large but plausible time offset).
struct CamchainWarnings {
  std::vector<std::string> messages;  ///< each names the field
};

/// Checks every camera: positive focal lengths, principal point in the image, coefficient
/// count per model, finite values, T_cam_imu a rigid transform (orthonormal, det +1, bottom row
/// 0 0 0 1, |t| < 10 m), |timeshift| ≤ 0.5 s (warning above 0.2 s).
Status validate_camchain(const Camchain& chain, CamchainWarnings* warnings);

/// Serialises (validating first); the text is what write_file_atomic should store.
Result<std::string> write_camchain(const Camchain& chain);

/// Parses and validates camchain text (Kalibr's or ours); warnings optional.
Result<Camchain> parse_camchain(std::string_view yaml, CamchainWarnings* warnings);

/// T_cam_imu (Kalibr) of a calibration: the inverse of T_body_cam.
Mat4 T_cam_imu_of(const CameraCalibration& calibration);

/// Formats a double so YAML 1.1 resolvers (PyYAML) read it as a float: "1.0", "-0.03",
/// "1.0e-07" (never "1" or "1e-07").
std::string yaml_float(double v);

}  // namespace vn::calibration
