#pragma once
// AprilTag 36h11 grid target (Kalibr "aprilgrid"): geometry, target YAML, rasterised board.
//
// Board frame (Kalibr's): origin at the outer corner of tag 0's black square, x along a row of
// tags, y toward the next row, z = 0 on the board, so on the printed page tag 0 is at the bottom
// left and y points up. Ids run row-major from 0. Each tag's corners are ordered as Kalibr's grid
// points: bottom-left, bottom-right, top-right, top-left (board frame, y up).

#include <array>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <string_view>

#include "core/geometry.hpp"
#include "core/result.hpp"

namespace vn::calibration {

/// Grid of AprilTag 36h11 tags.
struct AprilGrid {
  int rows{6};               ///< tags per column (Kalibr tagRows)
  int cols{6};               ///< tags per row (Kalibr tagCols)
  double tag_size_m{0.088};  ///< black square edge to edge [m] (Kalibr tagSize)
  double tag_spacing{0.3};   ///< gap between tags as a ratio of tag_size (Kalibr tagSpacing)
  /// Black border width in bits: 1 = standard libapriltag tags, 2 = Kalibr-printed boards (with
  /// black squares in the gaps); it picks the detector.
  int border_bits{1};

  /// Number of tags (rows × cols).
  [[nodiscard]] int tag_count() const { return rows * cols; }
  /// Distance between the same corner of neighbouring tags [m].
  [[nodiscard]] double pitch_m() const { return tag_size_m * (1.0 + tag_spacing); }
  /// Width of the tag area [m] (outer edge of the first to the last column).
  [[nodiscard]] double width_m() const { return cols * pitch_m() - tag_spacing * tag_size_m; }
  /// Height of the tag area [m].
  [[nodiscard]] double height_m() const { return rows * pitch_m() - tag_spacing * tag_size_m; }
  /// Edge of one code bit [m] (the tag is 6 data bits plus the border on each side).
  [[nodiscard]] double bit_size_m() const { return tag_size_m / (6.0 + 2.0 * border_bits); }
  /// The four corners of tag `id` in the board frame (BL, BR, TR, TL); id must be valid.
  [[nodiscard]] std::array<Vec3, 4> tag_corners(int id) const;
};

/// Checks every field; the message names it under `where` ("target.tagSize: ...").
Status validate(const AprilGrid& grid, std::string_view where = "target");

/// Reads an API target object ({tagCols, tagRows, tagSize, tagSpacing[, tagBorderBits = 1]},
/// Kalibr's names) and validates it; errors name the field under `where` ("bundle.target").
/// Counts must be JSON integers in range: 3.5 or 1e300 is refused, never cast.
Result<AprilGrid> aprilgrid_from_json(const nlohmann::json& target, std::string_view where);

/// Parses a Kalibr target YAML (target_type: aprilgrid, tagCols, tagRows, tagSize, tagSpacing;
/// optional tagBorderBits, absent = 2 as Kalibr prints).
Result<AprilGrid> parse_target_yaml(std::string_view yaml);

/// Kalibr target YAML for the grid (with tagBorderBits so our detector picks the right reader).
std::string to_target_yaml(const AprilGrid& grid);

/// A rendered board image and its metric mapping (pixel centres at integer coordinates).
struct BoardRaster {
  cv::Mat image;            ///< CV_8UC1, white background, black tags
  double px_per_m{0.0};     ///< scale of the image
  double origin_u_px{0.0};  ///< pixel coordinate u of the board origin (tag 0 bottom-left)
  double origin_v_px{0.0};  ///< pixel coordinate v of the board origin

  /// Pixel (u, v) of a board point (x, y) [m].
  [[nodiscard]] Vec2 to_pixel(const Vec2& xy) const {
    return {origin_u_px + xy.x() * px_per_m, origin_v_px - xy.y() * px_per_m};
  }
};

/// Renders the grid with `px_per_bit` pixels per code bit (integer, so edges are exact) and a
/// white margin of `margin_bits` bits around the tag area.
Result<BoardRaster> rasterize_board(const AprilGrid& grid, int px_per_bit, int margin_bits);

/// What make_board prints.
struct BoardOptions {
  AprilGrid grid;                     ///< the target
  double dpi{300.0};                  ///< raster resolution of the PNG [dots per inch]
  std::string paper{"a4"};            ///< a4 | a3 | letter | fit (page just around the board)
  std::string basename{"aprilgrid"};  ///< output file stem (<stem>.png, .pdf, .yaml)
};

/// Paper size [mm] of a named paper ("a4" 210×297, "a3", "letter"); error names the field.
Result<std::array<double, 2>> paper_size_mm(std::string_view paper);

/// Writes <stem>.png (board at the DPI, on the page), <stem>.pdf (one page, vector squares at
/// exact size) and <stem>.yaml (target) into out_dir; errors if the board does not fit the page.
Status make_board(const BoardOptions& options, const std::filesystem::path& out_dir);

}  // namespace vn::calibration
