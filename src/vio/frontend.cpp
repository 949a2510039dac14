#include "vio/frontend.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace vn::vio {

namespace {

// Tighter than OpenCV's default 5 iterations: strong radtan lenses leave ~0.1 px there.
const cv::TermCriteria kUndistortCriteria(cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, 20,
                                          1e-10);

bool inside(const cv::Point2f& p, int width, int height, int border) {
  const auto b = static_cast<float>(border);
  return p.x >= b && p.y >= b && p.x <= static_cast<float>(width - 1) - b &&
         p.y <= static_cast<float>(height - 1) - b;
}

double distance(const cv::Point2f& a, const cv::Point2f& b) {
  const double dx = static_cast<double>(a.x) - static_cast<double>(b.x);
  const double dy = static_cast<double>(a.y) - static_cast<double>(b.y);
  return std::sqrt(dx * dx + dy * dy);
}

}  // namespace

CameraModel::CameraModel(const CameraCalibration& camera) : camera_(camera) {
  K_ = (cv::Mat_<double>(3, 3) << camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0,
        1.0);
  D_ = (cv::Mat_<double>(1, 4) << camera.distortion[0], camera.distortion[1], camera.distortion[2],
        camera.distortion[3]);
}

std::vector<Vec2> CameraModel::undistort(const std::vector<cv::Point2f>& px) const {
  std::vector<Vec2> out;
  out.reserve(px.size());
  if (px.empty()) return out;
  const bool no_distortion = camera_.model == DistortionModel::kNone ||
                             std::all_of(camera_.distortion.begin(), camera_.distortion.end(),
                                         [](double k) { return k == 0.0; });
  if (no_distortion) {
    for (const auto& p : px) {
      out.emplace_back((static_cast<double>(p.x) - camera_.cx) / camera_.fx,
                       (static_cast<double>(p.y) - camera_.cy) / camera_.fy);
    }
    return out;
  }
  std::vector<cv::Point2d> src;
  src.reserve(px.size());
  for (const auto& p : px) src.emplace_back(static_cast<double>(p.x), static_cast<double>(p.y));
  std::vector<cv::Point2d> dst;
  if (camera_.model == DistortionModel::kEquidistant) {
    cv::fisheye::undistortPoints(src, dst, K_, D_, cv::noArray(), cv::noArray(),
                                 kUndistortCriteria);
  } else {
    cv::undistortPoints(src, dst, K_, D_, cv::noArray(), cv::noArray(), kUndistortCriteria);
  }
  for (const auto& p : dst) out.emplace_back(p.x, p.y);
  return out;
}

cv::Point2f CameraModel::project(const Vec3& p_cam) const {
  const double x = p_cam.x() / p_cam.z();
  const double y = p_cam.y() / p_cam.z();
  double xd = x;
  double yd = y;
  const auto& k = camera_.distortion;
  if (camera_.model == DistortionModel::kRadtan) {
    const double r2 = x * x + y * y;
    const double radial = 1.0 + k[0] * r2 + k[1] * r2 * r2;
    xd = x * radial + 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x);
    yd = y * radial + k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y;
  } else if (camera_.model == DistortionModel::kEquidistant) {
    const double r = std::sqrt(x * x + y * y);
    if (r > 1e-12) {
      const double theta = std::atan(r);
      const double t2 = theta * theta;
      const double theta_d = theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
      xd = x * theta_d / r;
      yd = y * theta_d / r;
    }
  }
  return {static_cast<float>(camera_.fx * xd + camera_.cx),
          static_cast<float>(camera_.fy * yd + camera_.cy)};
}

FeatureTracker::FeatureTracker(const TrackerOptions& options, const CameraCalibration& camera)
    : options_(options), model_(camera) {}

void FeatureTracker::reset() {
  prev_pyramid_.clear();
  tracks_.clear();
}

TrackedFrame FeatureTracker::track(const cv::Mat& gray, int64_t t_cam_ns,
                                   const std::optional<Mat3>& R_cur_prev_cam) {
  TrackedFrame out;
  out.t_cam_ns = t_cam_ns;
  if (gray.empty() || gray.type() != CV_8UC1) {
    out.lost_features = static_cast<int>(tracks_.size());
    reset();
    return out;
  }
  // An image of a different size than the last one cannot be tracked into: start over.
  if (!prev_pyramid_.empty() && prev_pyramid_.front().size() != gray.size()) {
    out.lost_features = static_cast<int>(tracks_.size());
    reset();
  }

  cv::Mat image = gray;
  if (options_.use_clahe) {
    cv::Scalar mean;
    cv::Scalar stddev;
    cv::meanStdDev(gray, mean, stddev);
    if (stddev[0] < options_.clahe_min_stddev) {
      auto clahe = cv::createCLAHE(options_.clahe_clip_limit, cv::Size(8, 8));
      clahe->apply(gray, image);
    }
  }

  const cv::Size window(options_.klt_window_px, options_.klt_window_px);
  std::vector<cv::Mat> pyramid;
  cv::buildOpticalFlowPyramid(image, pyramid, window, options_.pyramid_levels, true,
                              cv::BORDER_REFLECT_101, cv::BORDER_CONSTANT, false);

  if (!tracks_.empty() && !prev_pyramid_.empty()) {
    const std::size_t n = tracks_.size();
    std::vector<cv::Point2f> prev_px(n);
    for (std::size_t i = 0; i < n; ++i) prev_px[i] = tracks_[i].px;

    std::vector<cv::Point2f> predicted = prev_px;
    if (R_cur_prev_cam) {
      const auto xy_prev = model_.undistort(prev_px);
      for (std::size_t i = 0; i < n; ++i) {
        const Vec3 d_cur = *R_cur_prev_cam * Vec3(xy_prev[i].x(), xy_prev[i].y(), 1.0);
        // Directions that rotate behind the camera (or nearly so) keep the old position.
        if (d_cur.z() > 0.2) predicted[i] = model_.project(d_cur);
      }
    }

    const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS,
                                    options_.klt_max_iterations, options_.klt_epsilon);
    std::vector<cv::Point2f> cur_px = predicted;
    std::vector<uchar> status;
    std::vector<float> error;
    cv::calcOpticalFlowPyrLK(prev_pyramid_, pyramid, prev_px, cur_px, status, error, window,
                             options_.pyramid_levels, criteria, cv::OPTFLOW_USE_INITIAL_FLOW);
    std::vector<cv::Point2f> back_px = prev_px;
    std::vector<uchar> back_status;
    std::vector<float> back_error;
    cv::calcOpticalFlowPyrLK(pyramid, prev_pyramid_, cur_px, back_px, back_status, back_error,
                             window, options_.pyramid_levels, criteria,
                             cv::OPTFLOW_USE_INITIAL_FLOW);

    std::vector<std::size_t> kept;
    kept.reserve(n);
    double error_sum = 0.0;
    int error_count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (status[i] != 0) {
        error_sum += static_cast<double>(error[i]);
        ++error_count;
      }
      const bool ok = status[i] != 0 && back_status[i] != 0 &&
                      distance(back_px[i], prev_px[i]) <= options_.fb_threshold_px &&
                      inside(cur_px[i], gray.cols, gray.rows, options_.border_px);
      if (ok) {
        kept.push_back(i);
      } else {
        ++out.klt_outliers;
      }
    }
    out.mean_klt_error = error_count > 0 ? error_sum / error_count : 0.0;

    // Epipolar RANSAC on undistorted points, scaled by the focal length so the threshold is in
    // pixels. Skipped when too few points or too little motion make the fit meaningless.
    if (static_cast<int>(kept.size()) >= options_.ransac_min_points) {
      std::vector<cv::Point2f> a;
      std::vector<cv::Point2f> b;
      a.reserve(kept.size());
      b.reserve(kept.size());
      std::vector<double> motion;
      motion.reserve(kept.size());
      for (const std::size_t i : kept) {
        a.push_back(prev_px[i]);
        b.push_back(cur_px[i]);
        motion.push_back(distance(prev_px[i], cur_px[i]));
      }
      std::nth_element(motion.begin(),
                       motion.begin() + static_cast<std::ptrdiff_t>(motion.size() / 2),
                       motion.end());
      const double median_motion = motion[motion.size() / 2];
      if (median_motion >= options_.ransac_min_motion_px) {
        const auto xa = model_.undistort(a);
        const auto xb = model_.undistort(b);
        const double f = 0.5 * (model_.calibration().fx + model_.calibration().fy);
        std::vector<cv::Point2d> ua;
        std::vector<cv::Point2d> ub;
        ua.reserve(xa.size());
        ub.reserve(xb.size());
        for (std::size_t j = 0; j < xa.size(); ++j) {
          ua.emplace_back(f * xa[j].x(), f * xa[j].y());
          ub.emplace_back(f * xb[j].x(), f * xb[j].y());
        }
        std::vector<uchar> inlier;
        const cv::Mat F =
            cv::findFundamentalMat(ua, ub, cv::FM_RANSAC, options_.ransac_threshold_px,
                                   options_.ransac_confidence, inlier);
        if (!F.empty() && inlier.size() == kept.size()) {
          std::vector<std::size_t> filtered;
          filtered.reserve(kept.size());
          for (std::size_t j = 0; j < kept.size(); ++j) {
            if (inlier[j] != 0) {
              filtered.push_back(kept[j]);
            } else {
              ++out.ransac_outliers;
            }
          }
          kept = std::move(filtered);
        }
      }
    }

    std::vector<Track> next;
    next.reserve(kept.size());
    double parallax_sum = 0.0;
    for (const std::size_t i : kept) {
      parallax_sum += distance(prev_px[i], cur_px[i]);
      next.push_back(Track{tracks_[i].id, cur_px[i], tracks_[i].length + 1});
    }
    out.mean_parallax_px = next.empty() ? 0.0 : parallax_sum / static_cast<double>(next.size());
    out.lost_features += static_cast<int>(n - next.size());
    tracks_ = std::move(next);
  }

  detect(image, out);

  std::vector<cv::Point2f> px(tracks_.size());
  for (std::size_t i = 0; i < tracks_.size(); ++i) px[i] = tracks_[i].px;
  const auto xy = model_.undistort(px);
  out.features.reserve(tracks_.size());
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    FeatureObservation obs;
    obs.id = tracks_[i].id;
    obs.px = Vec2(static_cast<double>(px[i].x), static_cast<double>(px[i].y));
    obs.xy_norm = xy[i];
    obs.track_length = tracks_[i].length;
    out.features.push_back(obs);
  }
  prev_pyramid_ = std::move(pyramid);
  return out;
}

void FeatureTracker::detect(const cv::Mat& image, TrackedFrame& out) {
  const int free_slots = options_.max_features - static_cast<int>(tracks_.size());
  if (free_slots <= 0) return;
  const int cols = std::max(1, options_.grid_cols);
  const int rows = std::max(1, options_.grid_rows);
  const int cells = cols * rows;
  // Each cell may hold its share of the budget; empty cells are filled first.
  const int per_cell = std::max(1, (options_.max_features + cells - 1) / cells);

  cv::Mat mask(image.size(), CV_8UC1, cv::Scalar(255));
  const int border = std::max(0, options_.border_px);
  if (border > 0) {
    mask.rowRange(0, std::min(border, mask.rows)).setTo(0);
    mask.rowRange(std::max(0, mask.rows - border), mask.rows).setTo(0);
    mask.colRange(0, std::min(border, mask.cols)).setTo(0);
    mask.colRange(std::max(0, mask.cols - border), mask.cols).setTo(0);
  }
  std::vector<int> count(static_cast<std::size_t>(cells), 0);
  const auto cell_of = [&](const cv::Point2f& p) {
    const int cx = std::clamp(
        static_cast<int>(p.x * static_cast<float>(cols) / static_cast<float>(image.cols)), 0,
        cols - 1);
    const int cy = std::clamp(
        static_cast<int>(p.y * static_cast<float>(rows) / static_cast<float>(image.rows)), 0,
        rows - 1);
    return static_cast<std::size_t>(cy * cols + cx);
  };
  for (const auto& t : tracks_) {
    cv::circle(mask, cv::Point(cvRound(t.px.x), cvRound(t.px.y)), options_.min_distance_px,
               cv::Scalar(0), -1);
    ++count[cell_of(t.px)];
  }

  // Candidate corners per cell, strongest first, visiting the emptiest cells first.
  std::vector<std::size_t> order(static_cast<std::size_t>(cells));
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return count[a] < count[b]; });

  int added = 0;
  for (const std::size_t c : order) {
    if (added >= free_slots) break;
    const int want = std::min(per_cell - count[c], free_slots - added);
    if (want <= 0) continue;
    const int gx = static_cast<int>(c) % cols;
    const int gy = static_cast<int>(c) / cols;
    const cv::Rect cell(gx * image.cols / cols, gy * image.rows / rows,
                        (gx + 1) * image.cols / cols - gx * image.cols / cols,
                        (gy + 1) * image.rows / rows - gy * image.rows / rows);
    std::vector<cv::KeyPoint> keypoints;
    cv::FAST(image(cell), keypoints, options_.fast_threshold, true);
    if (keypoints.empty()) {
      // Low-texture cell: Shi-Tomasi finds weaker but trackable corners FAST misses.
      std::vector<cv::Point2f> corners;
      cv::goodFeaturesToTrack(image(cell), corners, want * 2, 0.01,
                              static_cast<double>(options_.min_distance_px), mask(cell));
      for (const auto& p : corners) keypoints.emplace_back(p, 1.0f, -1.0f, 0.0f);
    } else {
      std::sort(
          keypoints.begin(), keypoints.end(),
          [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
    }
    int taken = 0;
    for (const auto& kp : keypoints) {
      if (taken >= want) break;
      const cv::Point2f p(kp.pt.x + static_cast<float>(cell.x),
                          kp.pt.y + static_cast<float>(cell.y));
      const int ix = cvRound(p.x);
      const int iy = cvRound(p.y);
      if (ix < 0 || iy < 0 || ix >= mask.cols || iy >= mask.rows) continue;
      if (mask.at<uchar>(iy, ix) == 0) continue;
      tracks_.push_back(Track{next_id_++, p, 1});
      cv::circle(mask, cv::Point(ix, iy), options_.min_distance_px, cv::Scalar(0), -1);
      ++taken;
    }
    added += taken;
  }
  out.new_features = added;
}

}  // namespace vn::vio
