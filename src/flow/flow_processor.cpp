#include "flow/flow_processor.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace vn::flow {
namespace {

float median_of(std::vector<float>& v) {
  if (v.empty()) return 0.f;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

Status check_options(const FlowOptions& o) {
  if (o.pyramid_levels < 0 || o.pyramid_levels > 6) {
    return fail(ErrorCode::kOutOfRange, "flow.pyramid_levels: must be in [0, 6], got {}",
                o.pyramid_levels);
  }
  if (o.lk_window_px < 5 || o.lk_window_px > 51) {
    return fail(ErrorCode::kOutOfRange, "flow.lk_window_px: must be in [5, 51], got {}",
                o.lk_window_px);
  }
  if (o.grid_cols < 1 || o.grid_rows < 1 || o.features_per_cell < 1 || o.max_features < 4) {
    return fail(ErrorCode::kOutOfRange,
                "flow.grid_cols/grid_rows/features_per_cell must be ≥ 1 and max_features ≥ 4");
  }
  if (o.min_inliers < 4) {
    return fail(ErrorCode::kOutOfRange, "flow.min_inliers: must be ≥ 4 (a homography), got {}",
                o.min_inliers);
  }
  if (!(o.fb_max_error_px > 0) || !(o.ransac_threshold_px > 0) || !(o.inlier_count_scale > 0) ||
      !(o.residual_scale_px > 0) || !(o.texture_ref > 0) || !(o.normalise_target_std > 0) ||
      !(o.normalise_max_gain >= 1.0)) {
    return fail(ErrorCode::kOutOfRange,
                "flow: thresholds and scales must be positive (normalise_max_gain ≥ 1)");
  }
  return ok();
}

}  // namespace

Result<FlowProcessor> FlowProcessor::create(const CameraCalibration& camera, FlowOptions options) {
  if (camera.width < 32 || camera.height < 32) {
    return fail(ErrorCode::kInvalidArgument, "camera: image size {}x{} is too small for flow",
                camera.width, camera.height);
  }
  if (!(camera.fx > 0) || !(camera.fy > 0)) {
    return fail(ErrorCode::kInvalidArgument, "camera: focal lengths must be positive, got {} {}",
                camera.fx, camera.fy);
  }
  if (auto st = check_options(options); !st) return tl::unexpected(st.error());
  return FlowProcessor(camera, options);
}

FlowProcessor::FlowProcessor(const CameraCalibration& camera, const FlowOptions& options)
    : camera_(camera), options_(options), win_(options.lk_window_px, options.lk_window_px) {
  K_ = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  dist_ = (cv::Mat_<double>(1, 4) << camera.distortion[0], camera.distortion[1],
           camera.distortion[2], camera.distortion[3]);
  if (camera.model == DistortionModel::kNone) dist_ = cv::Mat::zeros(1, 4, CV_64F);
  cell_count_.assign(static_cast<size_t>(options_.grid_cols * options_.grid_rows), 0);
}

void FlowProcessor::reset() {
  have_prev_ = false;
  pts_.clear();
  norm_pts_.clear();
  motion_.clear();
  ages_.clear();
  median_motion_ = {0.f, 0.f};
  next_levels_ = -1;
}

int FlowProcessor::cell_of(const cv::Point2f& p) const {
  const int cx = std::clamp(static_cast<int>(p.x * static_cast<float>(options_.grid_cols) /
                                             static_cast<float>(camera_.width)),
                            0, options_.grid_cols - 1);
  const int cy = std::clamp(static_cast<int>(p.y * static_cast<float>(options_.grid_rows) /
                                             static_cast<float>(camera_.height)),
                            0, options_.grid_rows - 1);
  return cy * options_.grid_cols + cx;
}

void FlowProcessor::undistort(const std::vector<cv::Point2f>& px,
                              std::vector<cv::Point2f>& norm) const {
  norm.resize(px.size());
  if (px.empty()) return;
  if (camera_.model == DistortionModel::kEquidistant) {
    cv::Mat d = (cv::Mat_<double>(1, 4) << camera_.distortion[0], camera_.distortion[1],
                 camera_.distortion[2], camera_.distortion[3]);
    cv::fisheye::undistortPoints(px, norm, K_, d);
  } else {
    cv::undistortPoints(px, norm, K_, dist_);
  }
}

void FlowProcessor::normalise(const cv::Mat& gray) {
  // Mean and spread from every 4th row: a quarter of the pixels is plenty for two moments.
  const cv::Mat rows(std::max(1, (gray.rows - 1) / 4 + 1), gray.cols, CV_8UC1,
                     const_cast<uchar*>(gray.ptr<uchar>(0)), gray.step[0] * 4);
  cv::Scalar mean;
  cv::Scalar stddev;
  cv::meanStdDev(rows, mean, stddev);
  const double sd = std::max(stddev[0], 1e-3);
  gain_ = std::min(options_.normalise_target_std / sd, options_.normalise_max_gain);
  gray.convertTo(norm_, CV_8U, gain_, 128.0 - gain_ * mean[0]);
}

Result<FlowMeasurement> FlowProcessor::process(const cv::Mat& gray) {
  if (gray.empty() || gray.type() != CV_8UC1) {
    return fail(ErrorCode::kInvalidArgument,
                "flow: frame must be 8-bit single channel, got type {}", gray.type());
  }
  if (gray.cols != camera_.width || gray.rows != camera_.height) {
    return fail(ErrorCode::kInvalidArgument, "flow: frame is {}x{} but the calibration is {}x{}",
                gray.cols, gray.rows, camera_.width, camera_.height);
  }
  normalise(gray);
  // With the Scharr derivatives stored, each frame's are computed once (KLT would redo them for
  // every call otherwise: forward uses the previous frame's, backward the current one's).
  cv::buildOpticalFlowPyramid(norm_, pyr_cur_, win_, options_.pyramid_levels, true);

  FlowMeasurement m;
  std::vector<cv::Point2f> keep_pts;
  std::vector<cv::Point2f> keep_norm;
  std::vector<cv::Point2f> keep_motion;
  std::vector<int> keep_ages;

  if (have_prev_ && !pts_.empty()) {
    Attempt& a = attempt_;
    // Most frames follow their motion prior to within a pixel or two, so the first try searches
    // only the pyramid levels last frame's deviations needed; the full pyramid is the retry.
    const int first_levels = next_levels_ < 0 ? options_.pyramid_levels : next_levels_;
    const auto poor = [&](const Attempt& t, double ratio) {
      return t.inliers < static_cast<int>(ratio * static_cast<double>(pts_.size()));
    };
    track(first_levels, a);
    if (poor(a, options_.retry_inlier_ratio) && first_levels < options_.pyramid_levels) {
      track(options_.pyramid_levels, retry_);
      if (retry_.inliers > a.inliers) std::swap(attempt_, retry_);
    }
    // Fine periodic texture aliases on the coarse levels and scatters the tracks; the fine
    // levels alone (from the motion prior) then lock on. Only paid for when the tries are poor.
    if (poor(a, options_.fallback_inlier_ratio) && options_.fallback_levels < first_levels) {
      track(options_.fallback_levels, retry_);
      if (retry_.inliers > a.inliers) std::swap(attempt_, retry_);
    }
    m.tracked = static_cast<int>(a.tracked.size());
    m.inliers = a.inliers;
    const bool fitted = !a.h.empty() && std::abs(a.h.at<double>(2, 2)) > 1e-9;
    if (fitted) {
      const cv::Mat& h = a.h;
      const double h00 = h.at<double>(0, 0), h01 = h.at<double>(0, 1), h02 = h.at<double>(0, 2);
      const double h10 = h.at<double>(1, 0), h11 = h.at<double>(1, 1), h12 = h.at<double>(1, 2);
      const double h20 = h.at<double>(2, 0), h21 = h.at<double>(2, 1), h22 = h.at<double>(2, 2);
      // Where the principal point goes, and the local rotation/scale there (Jacobian at 0).
      m.delta_norm = Vec2(h02 / h22, h12 / h22);
      const double inv = 1.0 / (h22 * h22);
      const double j00 = (h00 * h22 - h02 * h20) * inv, j01 = (h01 * h22 - h02 * h21) * inv;
      const double j10 = (h10 * h22 - h12 * h20) * inv, j11 = (h11 * h22 - h12 * h21) * inv;
      m.rotation_rad = std::atan2(j10 - j01, j00 + j11);
      m.scale = std::sqrt(std::abs(j00 * j11 - j01 * j10));
      // Inlier residuals [px] and cell coverage.
      std::fill(cell_count_.begin(), cell_count_.end(), 0);
      double sq = 0.0;
      std::vector<float> inlier_eig;
      for (size_t k = 0; k < a.tracked.size(); ++k) {
        if (a.mask[k] == 0) continue;
        const double px = a.prev_norm[k].x;
        const double py = a.prev_norm[k].y;
        const double w = h20 * px + h21 * py + h22;
        const double ex = (h00 * px + h01 * py + h02) / w - static_cast<double>(a.cur_norm[k].x);
        const double ey = (h10 * px + h11 * py + h12) / w - static_cast<double>(a.cur_norm[k].y);
        sq += ex * ex * camera_.fx * camera_.fx + ey * ey * camera_.fy * camera_.fy;
        cell_count_[static_cast<size_t>(cell_of(a.cur_px[k]))] = 1;
        inlier_eig.push_back(a.min_eig[k]);
        const auto i = static_cast<size_t>(a.tracked[k]);
        keep_pts.push_back(a.cur_px[k]);
        keep_norm.push_back(a.cur_norm[k]);
        keep_motion.push_back(a.cur_px[k] - pts_[i]);
        keep_ages.push_back(ages_[i] + 1);
      }
      if (m.inliers > 0) m.residual_px = std::sqrt(sq / m.inliers);
      m.spread = static_cast<double>(std::count(cell_count_.begin(), cell_count_.end(), 1)) /
                 static_cast<double>(cell_count_.size());
      // OpenCV's min eigenvalue is of the window-averaged gradient matrix of the normalised
      // image; dividing by gain² refers it to the camera's raw intensities
      // (×1e6 only to make the numbers readable).
      m.min_eig_raw = static_cast<double>(median_of(inlier_eig)) * 1e6 / (gain_ * gain_);
      m.texture = std::sqrt(std::min(1.0, m.min_eig_raw / options_.texture_ref));
    }
    m.valid = fitted && m.inliers >= options_.min_inliers &&
              std::abs(m.scale - 1.0) <= options_.max_scale_change &&
              std::abs(m.rotation_rad) <= options_.max_rotation_rad && m.delta_norm.allFinite();
    if (m.valid) {
      const double n = static_cast<double>(m.inliers);
      const double q_count = 1.0 - std::exp(-n / options_.inlier_count_scale);
      const double q_spread = std::sqrt(m.spread);
      const double r = m.residual_px / options_.residual_scale_px;
      const double q_residual = 1.0 / (1.0 + r * r);
      const double q_ratio = n / std::max(1.0, static_cast<double>(pts_.size()));
      const double q = 255.0 * q_count * q_spread * q_residual * m.texture * std::sqrt(q_ratio);
      m.quality = std::clamp(static_cast<int>(std::lround(q)), 0, 255);
      // Autopilots accept any quality above 0 (PX4's EKF2_OF_QMIN defaults to 1), so a
      // barely-there measurement must be 0, not 1.
      m.valid = m.quality >= options_.min_quality && m.texture >= options_.min_texture;
    }
    if (m.valid) {
      m.delta_px = Vec2(m.delta_norm.x() * camera_.fx, m.delta_norm.y() * camera_.fy);
      std::vector<float> mx;
      std::vector<float> my;
      for (const auto& d : keep_motion) {
        mx.push_back(d.x);
        my.push_back(d.y);
      }
      median_motion_ = {median_of(mx), median_of(my)};
      next_levels_ = levels_for_reach(2.0 * a.p90_deviation_px + 3.0);
    } else {
      // No trustworthy motion: report nothing, keep only tracks that passed the round trip, and
      // forget the prior (a stale prior could lock tracks onto the wrong period of a pattern).
      m = FlowMeasurement{.tracked = m.tracked,
                          .inliers = m.inliers,
                          .spread = m.spread,
                          .residual_px = m.residual_px,
                          .texture = m.texture,
                          .min_eig_raw = m.min_eig_raw};
      keep_pts.clear();
      keep_norm.clear();
      keep_motion.clear();
      keep_ages.clear();
      for (size_t k = 0; k < a.tracked.size(); ++k) {
        const auto i = static_cast<size_t>(a.tracked[k]);
        keep_pts.push_back(a.cur_px[k]);
        keep_norm.push_back(a.cur_norm[k]);
        keep_motion.push_back({0.f, 0.f});
        keep_ages.push_back(ages_[i] + 1);
      }
      median_motion_ = {0.f, 0.f};
      next_levels_ = -1;
    }
  }
  pts_.swap(keep_pts);
  norm_pts_.swap(keep_norm);
  motion_.swap(keep_motion);
  ages_.swap(keep_ages);
  replenish(m);
  std::swap(pyr_prev_, pyr_cur_);
  have_prev_ = true;
  return m;
}

int FlowProcessor::levels_for_reach(double reach_px) const {
  int levels = 0;
  while (levels < options_.pyramid_levels &&
         static_cast<double>(options_.lk_window_px / 2) * std::pow(2.0, levels) < reach_px) {
    ++levels;
  }
  return std::max(levels, 1);
}

void FlowProcessor::track(int levels, Attempt& a) {
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS,
                                  options_.lk_max_iterations, options_.lk_epsilon_px);
  fwd_.resize(pts_.size());
  for (size_t i = 0; i < pts_.size(); ++i) {
    fwd_[i] = options_.use_motion_prior ? pts_[i] + motion_[i] : pts_[i];
  }
  cv::calcOpticalFlowPyrLK(pyr_prev_, pyr_cur_, pts_, fwd_, status_, err_, win_, levels, criteria,
                           cv::OPTFLOW_USE_INITIAL_FLOW | cv::OPTFLOW_LK_GET_MIN_EIGENVALS,
                           options_.lk_min_eig);
  // Backward pass only for the forward survivors inside the image.
  const auto border = static_cast<float>(options_.border_px);
  const auto max_x = static_cast<float>(camera_.width) - 1.f - border;
  const auto max_y = static_cast<float>(camera_.height) - 1.f - border;
  index_.clear();
  in_cur_.clear();
  back_.clear();
  for (size_t i = 0; i < pts_.size(); ++i) {
    const cv::Point2f& p = fwd_[i];
    if (status_[i] == 0 || !(p.x >= border && p.y >= border && p.x <= max_x && p.y <= max_y)) {
      continue;
    }
    index_.push_back(static_cast<int>(i));
    in_cur_.push_back(p);
    // The return trip starts from the same prior as the outbound one, not from the answer,
    // so a track that slipped onto the wrong structure does not pass by construction.
    back_.push_back(options_.use_motion_prior ? p - motion_[i] : p);
  }
  if (!index_.empty()) {
    // The return trip only has to undo how far the tracks strayed from their prior, usually a
    // pixel or two: search just the pyramid levels that reach the 90th percentile of it.
    deviation_.clear();
    for (size_t k = 0; k < index_.size(); ++k) {
      const auto i = static_cast<size_t>(index_[k]);
      const cv::Point2f d = back_[k] - pts_[i];  // = forward result − (start + prior)
      deviation_.push_back(std::sqrt(d.dot(d)));
    }
    const auto p90 = deviation_.begin() + static_cast<std::ptrdiff_t>(deviation_.size() * 9 / 10);
    std::nth_element(deviation_.begin(), p90, deviation_.end());
    a.p90_deviation_px = static_cast<double>(*p90);
    const int back_levels = std::min(levels, levels_for_reach(2.0 * a.p90_deviation_px + 4.0));
    cv::calcOpticalFlowPyrLK(pyr_cur_, pyr_prev_, in_cur_, back_, status_back_, err_back_, win_,
                             back_levels, criteria, cv::OPTFLOW_USE_INITIAL_FLOW,
                             options_.lk_min_eig);
  }
  const float fb2 = static_cast<float>(options_.fb_max_error_px * options_.fb_max_error_px);
  a.tracked.clear();
  a.prev_norm.clear();
  a.cur_px.clear();
  a.min_eig.clear();
  for (size_t k = 0; k < index_.size(); ++k) {
    const auto i = static_cast<size_t>(index_[k]);
    const cv::Point2f d = back_[k] - pts_[i];
    if (status_back_[k] == 0 || d.dot(d) > fb2) continue;
    a.tracked.push_back(index_[k]);
    a.prev_norm.push_back(norm_pts_[i]);
    a.cur_px.push_back(in_cur_[k]);
    a.min_eig.push_back(err_[i]);
  }
  undistort(a.cur_px, a.cur_norm);
  if (index_.empty()) a.p90_deviation_px = 0.0;
  a.h.release();
  a.inliers = 0;
  if (static_cast<int>(a.tracked.size()) >= options_.min_inliers) {
    a.h = cv::findHomography(a.prev_norm, a.cur_norm, cv::RANSAC,
                             options_.ransac_threshold_px / camera_.fx, a.mask,
                             options_.ransac_max_iterations, 0.995);
    if (!a.h.empty()) a.inliers = static_cast<int>(std::count(a.mask.begin(), a.mask.end(), 1));
  }
}

void FlowProcessor::replenish(FlowMeasurement& m) {
  const int cols = options_.grid_cols;
  const int rows = options_.grid_rows;
  std::fill(cell_count_.begin(), cell_count_.end(), 0);
  for (const auto& p : pts_) ++cell_count_[static_cast<size_t>(cell_of(p))];
  const int md = std::max(1, options_.min_feature_distance_px);
  const int occ_w = camera_.width / md + 1;
  const int occ_h = camera_.height / md + 1;
  std::vector<uchar> occ(static_cast<size_t>(occ_w * occ_h), 0);
  const auto mark = [&](const cv::Point2f& p) {
    occ[static_cast<size_t>(static_cast<int>(p.y) / md * occ_w + static_cast<int>(p.x) / md)] = 1;
  };
  const auto free_at = [&](const cv::Point2f& p) {
    const int ox = static_cast<int>(p.x) / md;
    const int oy = static_cast<int>(p.y) / md;
    for (int y = std::max(0, oy - 1); y <= std::min(occ_h - 1, oy + 1); ++y) {
      for (int x = std::max(0, ox - 1); x <= std::min(occ_w - 1, ox + 1); ++x) {
        if (occ[static_cast<size_t>(y * occ_w + x)] != 0) return false;
      }
    }
    return true;
  };
  for (const auto& p : pts_) mark(p);

  const size_t first_new = pts_.size();
  const auto border = static_cast<float>(options_.border_px);
  for (int cy = 0; cy < rows; ++cy) {
    for (int cx = 0; cx < cols; ++cx) {
      const auto cell = static_cast<size_t>(cy * cols + cx);
      int need = options_.features_per_cell - cell_count_[cell];
      // Empty cells always get a search (spread); partly filled ones only while the budget has
      // room, so a cell that simply has little texture is not searched again every frame.
      if (need <= 0 || (cell_count_[cell] > 0 &&
                        static_cast<double>(pts_.size()) >= 0.9 * options_.max_features)) {
        continue;
      }
      if (static_cast<int>(pts_.size()) >= options_.max_features) break;
      const int x0 = cx * camera_.width / cols;
      const int x1 = (cx + 1) * camera_.width / cols;
      const int y0 = cy * camera_.height / rows;
      const int y1 = (cy + 1) * camera_.height / rows;
      // FAST skips 3 px at the image edge: widen the ROI so the whole cell is searched.
      const cv::Rect roi = cv::Rect(x0 - 3, y0 - 3, x1 - x0 + 6, y1 - y0 + 6) &
                           cv::Rect(0, 0, camera_.width, camera_.height);
      keypoints_.clear();
      cv::FAST(norm_(roi), keypoints_, options_.fast_threshold, true);
      if (keypoints_.empty() && cell_count_[cell] == 0) {
        cv::FAST(norm_(roi), keypoints_, std::max(6, options_.fast_threshold / 2), true);
      }
      // The strongest few are enough: a partial sort, not a full one.
      const auto take = std::min(keypoints_.size(), static_cast<size_t>(4 * need));
      std::partial_sort(keypoints_.begin(), keypoints_.begin() + static_cast<std::ptrdiff_t>(take),
                        keypoints_.end(), [](const cv::KeyPoint& a, const cv::KeyPoint& b) {
                          return a.response > b.response;
                        });
      keypoints_.resize(take);
      for (const auto& kp : keypoints_) {
        if (need <= 0 || static_cast<int>(pts_.size()) >= options_.max_features) break;
        const cv::Point2f p(kp.pt.x + static_cast<float>(roi.x),
                            kp.pt.y + static_cast<float>(roi.y));
        if (p.x < static_cast<float>(x0) || p.x >= static_cast<float>(x1) ||
            p.y < static_cast<float>(y0) || p.y >= static_cast<float>(y1)) {
          continue;
        }
        if (p.x < border || p.y < border ||
            p.x > static_cast<float>(camera_.width) - 1.f - border ||
            p.y > static_cast<float>(camera_.height) - 1.f - border || !free_at(p)) {
          continue;
        }
        mark(p);
        pts_.push_back(p);
        motion_.push_back(median_motion_);
        ages_.push_back(0);
        --need;
      }
    }
  }
  m.new_features = static_cast<int>(pts_.size() - first_new);
  if (m.new_features > 0) {
    std::vector<cv::Point2f> fresh(pts_.begin() + static_cast<std::ptrdiff_t>(first_new),
                                   pts_.end());
    std::vector<cv::Point2f> fresh_norm;
    undistort(fresh, fresh_norm);
    norm_pts_.insert(norm_pts_.end(), fresh_norm.begin(), fresh_norm.end());
  }
}

}  // namespace vn::flow
