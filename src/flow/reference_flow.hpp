#pragma once
// The seed design's optical-flow pipeline, re-implemented faithfully as the baseline that the
// benchmarks compare against (issue 4): goodFeaturesToTrack + calcOpticalFlowPyrLK on the full
// frame every frame, a fixed focal length (no calibration, no undistortion), the median
// displacement, quality = min(255, 5 × tracked), and gyro compensation by subtracting
// gyro × FOV/2. Not for flight: it exists to be beaten. Pure, no I/O.

#include <opencv2/core.hpp>
#include <vector>

#include "core/geometry.hpp"

namespace vn::flow {

/// Parameters of the reference pipeline (the OpenCV LK-tutorial values the seed used).
struct ReferenceFlowOptions {
  int max_corners{100};           ///< goodFeaturesToTrack maxCorners
  double quality_level{0.3};      ///< goodFeaturesToTrack qualityLevel
  double min_distance_px{7.0};    ///< goodFeaturesToTrack minDistance
  int block_size{7};              ///< goodFeaturesToTrack blockSize
  int lk_window_px{15};           ///< calcOpticalFlowPyrLK winSize
  int lk_max_level{2};            ///< calcOpticalFlowPyrLK maxLevel
  double focal_length_px{400.0};  ///< the fixed focal length (not the calibration's)
};

/// One reference measurement between consecutive frames.
struct ReferenceFlowMeasurement {
  bool valid{false};             ///< false on the first frame or when nothing was tracked
  int quality{0};                ///< min(255, 5 × tracked)
  int tracked{0};                ///< features with LK status 1
  Vec2 median_px{Vec2::Zero()};  ///< median displacement (u, v) [px]
  Vec2 flow_rad{Vec2::Zero()};   ///< median_px / focal_length_px [rad]
};

/// The reference pipeline's state: only the previous frame.
class ReferenceFlow {
 public:
  explicit ReferenceFlow(ReferenceFlowOptions options = {}) : options_(options) {}
  /// Measures the motion from the previous frame to `gray` (CV_8UC1).
  ReferenceFlowMeasurement process(const cv::Mat& gray);
  /// Its gyro compensation: flow rate minus gyro rate × FOV/2, FOV = 2·atan(w / 2f) [rad].
  [[nodiscard]] Vec2 compensate(const Vec2& flow_rate_rad_s, const Vec2& gyro_rate_rad_s,
                                int image_width) const;
  [[nodiscard]] const ReferenceFlowOptions& options() const { return options_; }

 private:
  ReferenceFlowOptions options_;
  cv::Mat prev_;
  std::vector<cv::Point2f> p0_, p1_;
  std::vector<uchar> status_;
  std::vector<float> err_;
};

}  // namespace vn::flow
