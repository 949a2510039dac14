#pragma once
// EuRoC/ASL dataset layout (DESIGN §9) shared by the dataset source and the recorder:
//   mav0/cam0/data.csv            #timestamp [ns],filename      + mav0/cam0/data/<t_ns>.png|.pgm
//   mav0/cam0/sensor.yaml         intrinsics [fu fv cu cv], distortion, T_BS, resolution
//   mav0/imu0/data.csv            #timestamp [ns],w_RS_S_x [rad s^-1],…,a_RS_S_z [m s^-2]
//   mav0/range0/data.csv          #timestamp [ns],range [m],valid          (optional)
//   mav0/telemetry0/data.csv      #timestamp [ns],field,value              (optional, FC data)
//   mav0/state_groundtruth_estimate0/data.csv  #timestamp, p_RS_R_x [m], …, q_RS_w [], … (optional)

#include <cstdint>
#include <filesystem>
#include <functional>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "core/camera.hpp"
#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::capture {

/// One flight-controller telemetry value (attitude, altitude, battery, ...), long format.
struct TelemetrySample {
  int64_t t_ns{0};    ///< time the FC measured it, mapped to local monotonic ns
  std::string field;  ///< e.g. "relative_alt_m", "roll_rad"
  double value{0.0};  ///< in the unit the field name says
};

/// Anything a dataset plays back, in time order.
using DatasetEvent = std::variant<Frame, ImuSample, RangeReading, TelemetrySample>;

/// One ground-truth state (EuRoC state_groundtruth_estimate0).
struct GroundTruthSample {
  int64_t t_ns{0};                      ///< truth time [ns]
  Iso3 T_world_body{Iso3::Identity()};  ///< pose of the body (IMU) in the world
  std::optional<Vec3> v_world_m_s;      ///< velocity in world [m/s] when the file has it
};

/// Paths inside a dataset folder.
struct DatasetLayout {
  std::filesystem::path root;  ///< the folder holding mav0/
  [[nodiscard]] std::filesystem::path mav0() const { return root / "mav0"; }
  [[nodiscard]] std::filesystem::path cam_dir(int camera = 0) const;
  [[nodiscard]] std::filesystem::path imu_csv() const { return mav0() / "imu0" / "data.csv"; }
  [[nodiscard]] std::filesystem::path range_csv() const { return mav0() / "range0" / "data.csv"; }
  [[nodiscard]] std::filesystem::path telemetry_csv() const {
    return mav0() / "telemetry0" / "data.csv";
  }
  [[nodiscard]] std::filesystem::path groundtruth_csv() const {
    return mav0() / "state_groundtruth_estimate0" / "data.csv";
  }
};

/// The exact CSV header lines the layout uses (the reader accepts any '#' line).
inline constexpr const char* kCamCsvHeader = "#timestamp [ns],filename";
inline constexpr const char* kImuCsvHeader =
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]";
inline constexpr const char* kRangeCsvHeader = "#timestamp [ns],range [m],valid";
inline constexpr const char* kTelemetryCsvHeader = "#timestamp [ns],field,value";
/// Ground truth as the recorder writes it: EuRoC's first 11 columns (no bias columns).
inline constexpr const char* kGroundTruthCsvHeader =
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
    "q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1]";

/// Parses a EuRoC camera sensor.yaml (tolerates the "%YAML:1.0" first line): resolution,
/// intrinsics [fu, fv, cu, cv], distortion_model + distortion_coefficients, T_BS (body ← camera)
/// and the optional timeshift_cam_imu. The result is not a placeholder.
Result<CameraCalibration> load_euroc_camera_yaml(const std::filesystem::path& path);

/// Writes a EuRoC camera sensor.yaml that load_euroc_camera_yaml reads back.
std::string euroc_camera_yaml(const CameraCalibration& camera, double rate_hz);

/// Reads a ground-truth CSV (at least t, p xyz, q wxyz; velocity when 11+ columns).
Result<std::vector<GroundTruthSample>> load_groundtruth_csv(const std::filesystem::path& path);

/// Writes an 8-bit gray image as binary PGM (P5). Done by hand, not through OpenCV's imgcodecs,
/// whose first use initialises GDAL (a lock-order inversion under ThreadSanitizer).
Status write_pgm(const std::filesystem::path& path, const cv::Mat& gray);

/// Reads a binary 8-bit PGM (P5, maxval 255, '#' comments allowed in the header).
Result<cv::Mat> read_pgm(const std::filesystem::path& path);

/// Splits one CSV line on commas, trimming blanks and a trailing '\r'.
std::vector<std::string> split_csv_line(const std::string& line);

/// Calls row(cells, line_no) for each data line of a CSV ('#' lines and blanks skipped); a line
/// with fewer than min_cols cells, or a row callback error, stops with that error.
Status for_each_csv_row(
    const std::filesystem::path& path, size_t min_cols,
    const std::function<Status(const std::vector<std::string>& cells, int line_no)>& row);

/// Parses a whole CSV cell as an integer (no trailing characters); false if it is not one.
bool parse_csv_i64(const std::string& cell, int64_t& out);
/// Parses a whole CSV cell as a double (no trailing characters); false if it is not one.
bool parse_csv_f64(const std::string& cell, double& out);

}  // namespace vn::capture
