#include "vio/frontend.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <random>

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
      for (std::size_t i = 0; i < n; ++i) {
        const Vec2& xy_prev = tracks_[i].xy_norm;
        const Vec3 d_cur = *R_cur_prev_cam * Vec3(xy_prev.x(), xy_prev.y(), 1.0);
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

    std::vector<cv::Point2f> a;
    std::vector<cv::Point2f> b;
    std::vector<Vec2> xa;
    a.reserve(kept.size());
    b.reserve(kept.size());
    xa.reserve(kept.size());
    for (const std::size_t i : kept) {
      if (options_.affine_refine) refine(image, tracks_[i], cur_px[i], out);
      a.push_back(prev_px[i]);
      b.push_back(cur_px[i]);
      xa.push_back(tracks_[i].xy_norm);
    }
    // Undistorted once here; a kept track carries it on (next frame's prediction and output).
    const std::vector<Vec2> xb = model_.undistort(b);
    const auto inlier =
        kept.empty() ? std::vector<uchar>{} : epipolar_inliers(a, b, xa, xb, R_cur_prev_cam, out);

    std::vector<Track> next;
    next.reserve(kept.size());
    double parallax_sum = 0.0;
    for (std::size_t j = 0; j < kept.size(); ++j) {
      if (inlier[j] == 0) continue;
      const std::size_t i = kept[j];
      parallax_sum += distance(prev_px[i], cur_px[i]);
      next.push_back(Track{tracks_[i].id, cur_px[i], tracks_[i].length + 1, xb[j],
                           std::move(tracks_[i].look), tracks_[i].A_look});
    }
    out.mean_parallax_px = next.empty() ? 0.0 : parallax_sum / static_cast<double>(next.size());
    out.lost_features += static_cast<int>(n - next.size());
    tracks_ = std::move(next);
  }

  detect(image, out);
  if (options_.affine_refine) {
    for (Track& t : tracks_) {
      if (t.length == 1) anchor(image, t, t.px);
    }
  }

  out.features.reserve(tracks_.size());
  for (const Track& t : tracks_) {
    FeatureObservation obs;
    obs.id = t.id;
    obs.px = Vec2(static_cast<double>(t.px.x), static_cast<double>(t.px.y));
    obs.xy_norm = t.xy_norm;
    obs.track_length = t.length;
    out.features.push_back(obs);
  }
  prev_pyramid_ = std::move(pyramid);
  return out;
}

std::vector<uchar> FeatureTracker::epipolar_inliers(const std::vector<cv::Point2f>& prev_px,
                                                    const std::vector<cv::Point2f>& cur_px,
                                                    const std::vector<Vec2>& xa,
                                                    const std::vector<Vec2>& xb,
                                                    const std::optional<Mat3>& R_cur_prev_cam,
                                                    TrackedFrame& out) const {
  const std::size_t n = prev_px.size();
  std::vector<uchar> inlier(n, 1);
  if (static_cast<int>(n) < options_.ransac_min_points) return inlier;
  const double f = 0.5 * (model_.calibration().fx + model_.calibration().fy);

  // Motion that geometry can explain: with the gyro rotation, what is left after derotation
  // (translation parallax); without it, the raw displacement.
  std::vector<double> residual(n);
  for (std::size_t i = 0; i < n; ++i) {
    Vec2 predicted = xa[i];
    if (R_cur_prev_cam) {
      const Vec3 d = *R_cur_prev_cam * Vec3(xa[i].x(), xa[i].y(), 1.0);
      predicted = d.z() > 1e-6 ? Vec2(d.x() / d.z(), d.y() / d.z()) : xb[i];
    }
    residual[i] = f * (xb[i] - predicted).norm();
  }
  std::vector<double> sorted = residual;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(n / 2),
                   sorted.end());
  const double median = sorted[n / 2];

  if (median < options_.ransac_min_parallax_px) {
    // Too little parallax for the essential matrix (it is undetermined under pure rotation).
    // With the gyro the inliers all sit near their derotated position; anything far from it
    // moved on its own.
    if (R_cur_prev_cam) {
      const double gate = std::max(options_.rotation_gate_px, 5.0 * median);
      for (std::size_t i = 0; i < n; ++i) {
        if (residual[i] > gate) {
          inlier[i] = 0;
          ++out.ransac_outliers;
        }
      }
    } else {
      // Without the gyro: small motion is close to a homography (rotation, or any motion over
      // a plane) whatever the depths, so points far from the best one moved on their own.
      std::vector<uchar> mask;
      const cv::Mat H = cv::findHomography(prev_px, cur_px, cv::RANSAC, options_.rotation_gate_px,
                                           mask, 500, options_.ransac_confidence);
      if (!H.empty() && mask.size() == n) {
        for (std::size_t i = 0; i < n; ++i) {
          if (mask[i] == 0) {
            inlier[i] = 0;
            ++out.ransac_outliers;
          }
        }
      }
    }
    return inlier;
  }

  if (R_cur_prev_cam) {
    std::vector<Vec3> derotated(n);
    std::vector<Vec3> cur(n);
    for (std::size_t i = 0; i < n; ++i) {
      derotated[i] = *R_cur_prev_cam * Vec3(xa[i].x(), xa[i].y(), 1.0);
      cur[i] = Vec3(xb[i].x(), xb[i].y(), 1.0);
    }
    const auto mask = translation_ransac(derotated, cur, options_.ransac_threshold_px / f);
    for (std::size_t i = 0; i < n; ++i) {
      if (mask[i] == 0) {
        inlier[i] = 0;
        ++out.ransac_outliers;
      }
    }
    return inlier;
  }

  // No gyro: five-point essential-matrix RANSAC on undistorted normalized points. On a planar
  // scene it has a two-fold ambiguity (the second solution can absorb a coherent outlier
  // cluster), which the gyro path above does not have.
  std::vector<cv::Point2d> ua;
  std::vector<cv::Point2d> ub;
  ua.reserve(n);
  ub.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    ua.emplace_back(xa[i].x(), xa[i].y());
    ub.emplace_back(xb[i].x(), xb[i].y());
  }
  std::vector<uchar> mask;
  const cv::Mat E =
      cv::findEssentialMat(ua, ub, cv::Mat::eye(3, 3, CV_64F), cv::RANSAC,
                           options_.ransac_confidence, options_.ransac_threshold_px / f, mask);
  if (E.empty() || mask.size() != n) return inlier;
  for (std::size_t i = 0; i < n; ++i) {
    if (mask[i] == 0) {
      inlier[i] = 0;
      ++out.ransac_outliers;
    }
  }
  return inlier;
}

std::vector<uchar> FeatureTracker::translation_ransac(const std::vector<Vec3>& derotated_prev,
                                                      const std::vector<Vec3>& cur,
                                                      double threshold_norm) const {
  // With the rotation known, x_cur · (t × R x_prev) = 0 is linear in the translation direction
  // t: each track gives t · c_i = 0 with c_i = R x_prev × x_cur, two tracks fix t.
  const std::size_t n = cur.size();
  std::vector<Vec3> c(n);
  for (std::size_t i = 0; i < n; ++i) c[i] = derotated_prev[i].cross(cur[i]);
  // Distance of x_cur from the epipolar line t × (R x_prev) in normalized image units.
  const auto error = [&](const Vec3& t, std::size_t i) {
    const Vec3 line = t.cross(derotated_prev[i]);
    const double norm = std::hypot(line.x(), line.y());
    return norm > 1e-12 ? std::abs(line.dot(cur[i])) / norm : 0.0;
  };
  const auto count_inliers = [&](const Vec3& t, std::vector<uchar>* mask) {
    std::size_t count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const bool in = error(t, i) <= threshold_norm;
      count += in ? 1 : 0;
      if (mask != nullptr) (*mask)[i] = in ? 1 : 0;
    }
    return count;
  };

  // Deterministic sampling: the same input gives the same tracks (reproducible runs and tests).
  std::mt19937 rng(static_cast<std::mt19937::result_type>(n * 7919U + 17U));
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  Vec3 best_t = Vec3::Zero();
  std::size_t best = 0;
  std::size_t iterations = static_cast<std::size_t>(std::max(1, options_.ransac_max_iterations));
  for (std::size_t it = 0; it < iterations; ++it) {
    const std::size_t i = pick(rng);
    const std::size_t j = pick(rng);
    if (i == j) continue;
    Vec3 t = c[i].cross(c[j]);
    if (t.norm() < 1e-12) continue;
    t.normalize();
    const std::size_t count = count_inliers(t, nullptr);
    if (count > best) {
      best = count;
      best_t = t;
      // Adaptive stop: enough samples to have drawn two inliers with the wanted confidence.
      const double w = static_cast<double>(best) / static_cast<double>(n);
      const double p_good = w * w;
      if (p_good >= 1.0) break;
      const double needed =
          std::log(1.0 - options_.ransac_confidence) / std::log(1.0 - std::max(p_good, 1e-9));
      iterations = std::min(iterations, static_cast<std::size_t>(std::ceil(needed)) + 1);
    }
  }
  std::vector<uchar> mask(n, 1);
  if (best == 0) return mask;
  count_inliers(best_t, &mask);
  // Refit t to all inliers (smallest singular vector of the stacked constraints) and re-gate.
  Mat3 A = Mat3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    if (mask[i] != 0) A += c[i] * c[i].transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(A);
  const Vec3 refined = eig.eigenvectors().col(0).normalized();
  std::vector<uchar> refined_mask(n, 1);
  if (count_inliers(refined, &refined_mask) >= best) return refined_mask;
  return mask;
}

void FeatureTracker::anchor(const cv::Mat& image, Track& track, const cv::Point2f& px) const {
  auto look = make_affine_template(image, Vec2(px.x, px.y), options_.affine_half_px,
                                   options_.affine_min_eigen);
  track.look = look ? std::make_shared<const AffineTemplate>(std::move(*look)) : nullptr;
  track.A_look = Mat2::Identity();
}

void FeatureTracker::refine(const cv::Mat& image, Track& track, cv::Point2f& px,
                            TrackedFrame& out) const {
  if (!track.look) {
    anchor(image, track, px);  // a patch without texture then may have it now
    return;
  }
  const auto fit = align_affine(*track.look, image, track.A_look, Vec2(px.x, px.y),
                                options_.affine_max_iterations, options_.affine_epsilon_px);
  const bool trusted = fit &&
                       (fit->p - Vec2(px.x, px.y)).norm() <= options_.affine_max_correction_px &&
                       fit->residual_rms <= options_.affine_max_residual_ratio * track.look->stddev;
  if (!trusted) {
    // The patch no longer looks like its first look (occlusion, lighting, a wrong basin):
    // KLT's answer stands and the patch is re-taken there.
    anchor(image, track, px);
    ++out.affine_reanchored;
    return;
  }
  px = cv::Point2f(static_cast<float>(fit->p.x()), static_cast<float>(fit->p.y()));
  ++out.affine_refined;
  const double zoom = std::sqrt(fit->A.determinant());
  if (zoom > options_.affine_max_zoom || zoom < 1.0 / options_.affine_max_zoom) {
    anchor(image, track, px);  // a patch scaled far from its sampling blurs or aliases
    ++out.affine_reanchored;
  } else {
    track.A_look = fit->A;
  }
}

void FeatureTracker::detect(const cv::Mat& image, TrackedFrame& out) {
  const int free_slots = options_.max_features - static_cast<int>(tracks_.size());
  if (free_slots <= 0) return;
  const int cols = std::max(1, options_.grid_cols);
  const int rows = std::max(1, options_.grid_rows);
  const int cells = cols * rows;
  // Each cell may hold its share of the budget.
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
    return static_cast<std::size_t>(cy) * static_cast<std::size_t>(cols) +
           static_cast<std::size_t>(cx);
  };
  for (const auto& t : tracks_) {
    cv::circle(mask, cv::Point(cvRound(t.px.x), cvRound(t.px.y)), options_.min_distance_px,
               cv::Scalar(0), -1);
    ++count[cell_of(t.px)];
  }

  // Candidate corners of every cell that is below its share, strongest first.
  std::vector<std::vector<cv::Point2f>> candidates(static_cast<std::size_t>(cells));
  for (int c = 0; c < cells; ++c) {
    const auto ci = static_cast<std::size_t>(c);
    const int want = per_cell - count[ci];
    if (want <= 0) continue;
    const int gx = c % cols;
    const int gy = c / cols;
    const int x0 = gx * image.cols / cols;
    const int y0 = gy * image.rows / rows;
    const cv::Rect cell(x0, y0, (gx + 1) * image.cols / cols - x0,
                        (gy + 1) * image.rows / rows - y0);
    if (cv::countNonZero(mask(cell)) == 0) continue;
    std::vector<cv::KeyPoint> keypoints;
    cv::FAST(image(cell), keypoints, options_.fast_threshold, true);
    auto& list = candidates[ci];
    if (keypoints.empty()) {
      // Low-texture cell: Shi-Tomasi finds weaker but trackable corners FAST misses.
      std::vector<cv::Point2f> corners;
      cv::goodFeaturesToTrack(image(cell), corners, want * 2, 0.01,
                              static_cast<double>(options_.min_distance_px), mask(cell));
      for (const auto& p : corners) {
        list.emplace_back(p.x + static_cast<float>(x0), p.y + static_cast<float>(y0));
      }
    } else {
      std::sort(
          keypoints.begin(), keypoints.end(),
          [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
      for (const auto& kp : keypoints) {
        list.emplace_back(kp.pt.x + static_cast<float>(x0), kp.pt.y + static_cast<float>(y0));
      }
    }
  }

  // Fill level by level (every cell up to one feature, then two, ...) so a small budget still
  // spreads over the whole image instead of filling the first cells.
  std::vector<std::size_t> next(static_cast<std::size_t>(cells), 0);
  int added = 0;
  const std::size_t first_new = tracks_.size();
  for (int level = 1; level <= per_cell && added < free_slots; ++level) {
    for (std::size_t c = 0; c < candidates.size() && added < free_slots; ++c) {
      if (count[c] >= level) continue;
      auto& list = candidates[c];
      while (next[c] < list.size()) {
        const cv::Point2f p = list[next[c]++];
        const int ix = cvRound(p.x);
        const int iy = cvRound(p.y);
        if (ix < 0 || iy < 0 || ix >= mask.cols || iy >= mask.rows) continue;
        if (mask.at<uchar>(iy, ix) == 0) continue;
        tracks_.push_back(Track{next_id_++, p, 1, Vec2::Zero(), nullptr, Mat2::Identity()});
        cv::circle(mask, cv::Point(ix, iy), options_.min_distance_px, cv::Scalar(0), -1);
        ++count[c];
        ++added;
        break;
      }
    }
  }
  out.new_features = added;
  std::vector<cv::Point2f> new_px;
  new_px.reserve(tracks_.size() - first_new);
  for (std::size_t i = first_new; i < tracks_.size(); ++i) new_px.push_back(tracks_[i].px);
  const std::vector<Vec2> new_xy = model_.undistort(new_px);
  for (std::size_t i = first_new; i < tracks_.size(); ++i) {
    tracks_[i].xy_norm = new_xy[i - first_new];
  }
}

}  // namespace vn::vio
