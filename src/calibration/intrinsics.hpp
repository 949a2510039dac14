#pragma once
// Intrinsics solve (cv::calibrateCamera, pinhole + radtan k1 k2 p1 p2 with K3 fixed, or
// cv::fisheye for equidistant), outlier frames dropped and re-solved, plus a coverage verdict.

#include <opencv2/core/types.hpp>
#include <string>
#include <vector>

#include "calibration/detector.hpp"
#include "core/camera.hpp"
#include "core/geometry.hpp"
#include "core/result.hpp"

namespace vn::calibration {

/// Solver settings.
struct IntrinsicsOptions {
  DistortionModel model{DistortionModel::kRadtan};  ///< radtan (pinhole lens) or equidistant
  int min_frames{5};             ///< fewer accepted frames is an error (DESIGN §7)
  double outlier_factor{3.0};    ///< frame RMS above factor × median RMS is an outlier
  double outlier_floor_px{0.3};  ///< ...but never drop a frame under this RMS [px]
  int max_outlier_rounds{3};     ///< re-solves after dropping outliers
  int coverage_cols{4};          ///< image split into cols × rows regions for coverage
  int coverage_rows{3};          ///< (the four corner regions must see corners)
  double tilt_min_deg{15.0};     ///< a frame counts as tilted above this board angle
  int min_tilted_frames{3};      ///< fewer tilted frames leaves focal length weak
};

/// One input frame after the solve.
struct FramePose {
  size_t index{0};                     ///< position in the input list
  bool used{false};                    ///< part of the final solve
  std::string reason;                  ///< why not used ("only 5 tags", "outlier: RMS 2.1 px")
  double rms_px{0.0};                  ///< reprojection RMS of this frame [px] (0 if not solved)
  Iso3 T_cam_board{Iso3::Identity()};  ///< board pose in the camera frame (valid if rms > 0)
  double tilt_deg{0.0};                ///< angle between board normal and optical axis [deg]
};

/// Coverage/quality verdict for the operator.
struct CoverageReport {
  int cols{0};                          ///< regions across
  int rows{0};                          ///< regions down
  std::vector<int> corners_per_region;  ///< row-major counts of used corners
  double covered_fraction{0.0};         ///< regions with at least one corner / all regions
  int tilted_frames{0};                 ///< used frames with tilt above tilt_min_deg
  bool good{false};                     ///< no messages
  std::vector<std::string> messages;    ///< plain advice, e.g. "corners of the image not covered"
};

/// The solve's result.
struct IntrinsicsResult {
  CameraCalibration camera;       ///< size, fx fy cx cy, model, 4 coefficients (no extrinsics)
  double rms_px{0.0};             ///< total reprojection RMS over used frames [px]
  std::vector<FramePose> frames;  ///< one per input frame
  int frames_used{0};             ///< in the final solve
  int frames_rejected{0};         ///< not accepted by detection or dropped as outliers
  CoverageReport coverage;        ///< what the operator should improve
};

/// Calibrates from per-frame detections of one camera with image size `size`.
Result<IntrinsicsResult> calibrate_intrinsics(const std::vector<FrameDetection>& frames,
                                              cv::Size size, const IntrinsicsOptions& options);

/// Board pose in the camera frame for one detection with known intrinsics (solvePnP, the
/// model's undistortion), for frames the solve did not use; error if it cannot be solved.
Result<Iso3> solve_board_pose(const FrameDetection& frame, const CameraCalibration& camera);

}  // namespace vn::calibration
