#pragma once
// Finds the aprilgrid in a gray image: libapriltag for standard 1-bit-border tags, OpenCV aruco
// (DICT_APRILTAG_36h11, 2-bit border) for Kalibr-printed boards; corners in OpenCV's
// pixel-centre convention, matched to the board's 3D corners.

#include <array>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>
#include <string>
#include <vector>

#include "calibration/aprilgrid.hpp"
#include "core/result.hpp"

namespace vn::calibration {

/// Detection tuning.
struct DetectorOptions {
  float quad_decimate{2.0f};  ///< libapriltag decimation; 1 is retried when too few tags are found
  bool retry_full_resolution{true};  ///< small tags vanish at decimate 2: retry at 1 if needed
  int min_tags{8};                   ///< frames with fewer tags are rejected (DESIGN §7)
  int max_hamming{1};  ///< accepted bit errors; 36h11 corrects 5 but >1 risks false ids
  double min_decision_margin{20.0};  ///< libapriltag confidence floor; below it a tag is noise
  int threads{1};                    ///< libapriltag worker threads
};

/// One detected tag: its id and its corners in Kalibr order (BL, BR, TR, TL in the board frame).
struct TagObservation {
  int id{0};                           ///< tag id (row-major from 0)
  std::array<cv::Point2f, 4> corners;  ///< pixel-centre coordinates [px]
};

/// What one image shows of the board.
struct FrameDetection {
  std::vector<TagObservation> tags;        ///< valid tags, sorted by id
  std::vector<cv::Point2f> image_points;   ///< 4 per tag, same order as object_points [px]
  std::vector<cv::Point3f> object_points;  ///< board-frame corners [m]
  bool accepted{false};                    ///< enough tags to use the frame
  std::string reject_reason;               ///< why not, for the operator
};

/// Board detector; holds the libapriltag state, so one per thread.
class BoardDetector {
 public:
  /// Fails if the grid is invalid.
  static Result<std::unique_ptr<BoardDetector>> create(const AprilGrid& grid,
                                                       const DetectorOptions& options);
  ~BoardDetector();
  BoardDetector(const BoardDetector&) = delete;
  BoardDetector& operator=(const BoardDetector&) = delete;

  /// Detects the board in an 8-bit gray image; errors only for an unusable image.
  Result<FrameDetection> detect(const cv::Mat& gray);

 private:
  struct Impl;
  explicit BoardDetector(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace vn::calibration
