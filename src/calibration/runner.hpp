#pragma once
// Calibration runner: a bundle (frames with capture stamps + the IMU window) in, a validated
// Kalibr camchain written atomically into the data dir out, with progress events per stage.
// The previous camchain stays in place if any stage fails.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "calibration/aprilgrid.hpp"
#include "calibration/detector.hpp"
#include "calibration/intrinsics.hpp"
#include "calibration/timeshift.hpp"
#include "core/camera.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::calibration {

/// One frame of a bundle: encoded PNG bytes (or an already decoded gray image).
struct CalibrationFrame {
  int64_t t_capture_ns{0};  ///< the camera's capture stamp (real, never spread evenly) [ns]
  std::string png;          ///< PNG file bytes; ignored when `gray` is set
  cv::Mat gray;             ///< decoded 8-bit image, if the caller has one
};

/// A calibration bundle.
struct CalibrationInput {
  std::vector<CalibrationFrame> frames;  ///< 20–30 frames in capture order
  std::vector<ImuSample> imu;            ///< IMU samples covering the frames (IMU clock)
  std::optional<AprilGrid> target;       ///< board from the bundle; else RunnerOptions::grid
};

/// Runner settings.
struct RunnerOptions {
  AprilGrid grid;                  ///< board when the bundle names none
  DetectorOptions detector;        ///< tag detection
  IntrinsicsOptions intrinsics;    ///< solve and verdict
  TimeshiftOptions timeshift;      ///< time-offset search
  bool estimate_timeshift{true};   ///< false: intrinsics only (shift 0, identity rotation)
  Vec3 p_cam_imu_m{Vec3::Zero()};  ///< T_cam_imu translation (not observable here) [m]
  std::filesystem::path data_dir;  ///< where the camchain goes; empty = do not write
  std::string camchain_filename{"camchain.yaml"};  ///< file name inside data_dir
  std::string rostopic{"/cam0/image_raw"};         ///< written into the camchain
};

/// Outcome of one frame.
struct FrameReport {
  int64_t t_capture_ns{0};  ///< its stamp
  int tags{0};              ///< board tags detected
  bool used{false};         ///< part of the final intrinsics solve
  double rms_px{0.0};       ///< its reprojection RMS [px]
  std::string reason;       ///< why it was not used
};

/// What the operator and the API see (the reference's fields, plus verdict and per-frame).
struct CalibrationResult {
  std::string camera_model{"pinhole"};   ///< Kalibr camera_model
  std::string distortion_model;          ///< radtan | equidistant
  double fx{0}, fy{0}, cx{0}, cy{0};     ///< intrinsics [px]
  int width{0}, height{0};               ///< image size [px]
  std::array<double, 4> distortion{};    ///< 4 coefficients
  Mat4 T_cam_imu{Mat4::Identity()};      ///< Kalibr T_cam_imu
  double timeshift_cam_imu_s{0.0};       ///< t_imu = t_cam + shift [s]
  double reprojection_rms_px{0.0};       ///< total RMS [px]
  double timeshift_residual_rad_s{0.0};  ///< RMS angular-rate residual at the shift [rad/s]
  int frames_used{0};                    ///< in the final solve
  int frames_rejected{0};                ///< all others
  std::vector<FrameReport> frames;       ///< per input frame
  CoverageReport coverage;               ///< verdict for the operator
  std::vector<std::string> warnings;     ///< camchain validation warnings and notes
  CameraCalibration calibration;         ///< the same as the project's record
  std::string camchain_yaml;             ///< the text written
  std::filesystem::path camchain_path;   ///< where (empty if not written)
};

/// Progress event: stage ("decode", "detect", "intrinsics", "timeshift", "write", "done"),
/// overall percent 0–100 and a human detail.
using ProgressFn =
    std::function<void(std::string_view stage, double percent, std::string_view detail)>;

/// Runs the whole calibration; on error nothing is written.
Result<CalibrationResult> run_calibration(const CalibrationInput& input,
                                          const RunnerOptions& options, const ProgressFn& progress);

/// Parses the API's JSON bundle:
/// {"target": {tagCols, tagRows, tagSize, tagSpacing, tagBorderBits}?,
///  "frames": [{"t_ns": int, "png": base64}], "imu": [{"t_ns": int, "gyro": [3], "accel": [3]}]}.
Result<CalibrationInput> parse_bundle_json(std::string_view json);

/// Loads an EuRoC/ASL folder: mav0/cam0/data.csv + data/*.png, mav0/imu0/data.csv; keeps at
/// most `max_frames` frames evenly picked by index (stamps stay the real ones); 0 = all.
Result<CalibrationInput> load_euroc_bundle(const std::filesystem::path& dir, size_t max_frames);

/// The result as the API's JSON (camelCase, as the health snapshot): cameraModel, fx, fy, cx,
/// cy, width, height, distortionModel, distortion[4], T_cam_imu (4 rows), timeshiftCamImuS,
/// reprojectionRmsPx, timeshiftResidualRadS, framesUsed, framesRejected, frames[], coverage{},
/// warnings[], camchainPath.
std::string result_to_json(const CalibrationResult& result);

/// Strict base64 (RFC 4648, '=' padding, no whitespace, zero pad bits); errors give the offset.
Result<std::string> base64_decode(std::string_view text);

/// Standard base64 encoding (for tests and tools).
std::string base64_encode(std::string_view bytes);

}  // namespace vn::calibration
