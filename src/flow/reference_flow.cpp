#include "flow/reference_flow.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace vn::flow {
namespace {

double median(std::vector<double>& v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

ReferenceFlowMeasurement ReferenceFlow::process(const cv::Mat& gray) {
  ReferenceFlowMeasurement m;
  if (gray.empty() || gray.type() != CV_8UC1) return m;
  if (prev_.empty() || prev_.size() != gray.size()) {
    gray.copyTo(prev_);
    return m;
  }
  cv::goodFeaturesToTrack(prev_, p0_, options_.max_corners, options_.quality_level,
                          options_.min_distance_px, cv::noArray(), options_.block_size);
  if (!p0_.empty()) {
    const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.03);
    cv::calcOpticalFlowPyrLK(prev_, gray, p0_, p1_, status_, err_,
                             cv::Size(options_.lk_window_px, options_.lk_window_px),
                             options_.lk_max_level, criteria);
    std::vector<double> dx;
    std::vector<double> dy;
    for (size_t i = 0; i < p0_.size(); ++i) {
      if (status_[i] == 0) continue;
      dx.push_back(static_cast<double>(p1_[i].x - p0_[i].x));
      dy.push_back(static_cast<double>(p1_[i].y - p0_[i].y));
    }
    m.tracked = static_cast<int>(dx.size());
    if (m.tracked > 0) {
      m.valid = true;
      m.median_px = Vec2(median(dx), median(dy));
      m.flow_rad = m.median_px / options_.focal_length_px;
    }
  }
  m.quality = std::min(255, 5 * m.tracked);
  gray.copyTo(prev_);
  return m;
}

Vec2 ReferenceFlow::compensate(const Vec2& flow_rate_rad_s, const Vec2& gyro_rate_rad_s,
                               int image_width) const {
  const double fov_rad =
      2.0 * std::atan(static_cast<double>(image_width) / (2.0 * options_.focal_length_px));
  return flow_rate_rad_s - gyro_rate_rad_s * (fov_rad / 2.0);
}

}  // namespace vn::flow
