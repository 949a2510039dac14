#include "calibration/intrinsics.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace vn::calibration {
namespace {

Iso3 to_iso(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat r;
  cv::Rodrigues(rvec, r);
  Mat3 rot;
  cv::cv2eigen(r, rot);
  Iso3 t = Iso3::Identity();
  t.linear() = rot;
  t.translation() = Vec3(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  return t;
}

double frame_rms(const std::vector<cv::Point2f>& measured,
                 const std::vector<cv::Point2f>& projected) {
  double sum = 0.0;
  for (size_t i = 0; i < measured.size(); ++i) {
    const double dx = static_cast<double>(measured[i].x - projected[i].x);
    const double dy = static_cast<double>(measured[i].y - projected[i].y);
    sum += dx * dx + dy * dy;
  }
  return measured.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(measured.size()));
}

struct Solve {
  cv::Mat k;
  cv::Mat d;
  std::vector<cv::Mat> rvecs;
  std::vector<cv::Mat> tvecs;
  std::vector<double> frame_rms;
  double rms{0.0};
};

Result<Solve> solve_once(const std::vector<const FrameDetection*>& frames, cv::Size size,
                         DistortionModel model) {
  Solve s;
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  for (const auto* f : frames) {
    obj.push_back(f->object_points);
    img.push_back(f->image_points);
  }
  try {
    if (model == DistortionModel::kEquidistant) {
      s.k = cv::Mat::eye(3, 3, CV_64F);
      s.d = cv::Mat::zeros(4, 1, CV_64F);
      const int flags = cv::fisheye::CALIB_RECOMPUTE_EXTRINSIC | cv::fisheye::CALIB_FIX_SKEW;
      cv::fisheye::calibrate(
          obj, img, size, s.k, s.d, s.rvecs, s.tvecs, flags,
          cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-10));
    } else {
      s.k = cv::Mat::eye(3, 3, CV_64F);
      s.d = cv::Mat::zeros(5, 1, CV_64F);
      cv::calibrateCamera(
          obj, img, size, s.k, s.d, s.rvecs, s.tvecs, cv::CALIB_FIX_K3,
          cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
    }
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kInvalidArgument, "calibration solve failed: {}", e.what());
  }
  double sum = 0.0;
  size_t n = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    std::vector<cv::Point2f> proj;
    if (model == DistortionModel::kEquidistant) {
      cv::fisheye::projectPoints(frames[i]->object_points, proj, s.rvecs[i], s.tvecs[i], s.k, s.d);
    } else {
      cv::projectPoints(frames[i]->object_points, s.rvecs[i], s.tvecs[i], s.k, s.d, proj);
    }
    const double r = frame_rms(frames[i]->image_points, proj);
    s.frame_rms.push_back(r);
    sum += r * r * static_cast<double>(proj.size());
    n += proj.size();
  }
  s.rms = n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
  if (!std::isfinite(s.rms)) return fail(ErrorCode::kInvalidArgument, "calibration solve diverged");
  return s;
}

CoverageReport coverage(const std::vector<const FrameDetection*>& used,
                        const std::vector<FramePose>& poses, cv::Size size,
                        const IntrinsicsOptions& o) {
  CoverageReport c;
  c.cols = o.coverage_cols;
  c.rows = o.coverage_rows;
  c.corners_per_region.assign(static_cast<size_t>(c.cols * c.rows), 0);
  for (const auto* f : used) {
    for (const auto& p : f->image_points) {
      const int cx = std::clamp(
          static_cast<int>(p.x / static_cast<float>(size.width) * static_cast<float>(c.cols)), 0,
          c.cols - 1);
      const int cy = std::clamp(
          static_cast<int>(p.y / static_cast<float>(size.height) * static_cast<float>(c.rows)), 0,
          c.rows - 1);
      ++c.corners_per_region[static_cast<size_t>(cy * c.cols + cx)];
    }
  }
  int covered = 0;
  for (int n : c.corners_per_region) covered += n > 0 ? 1 : 0;
  c.covered_fraction =
      static_cast<double>(covered) / static_cast<double>(c.corners_per_region.size());
  std::vector<std::string> missing;
  const auto at = [&](int x, int y) {
    return c.corners_per_region[static_cast<size_t>(y * c.cols + x)];
  };
  if (at(0, 0) == 0) missing.emplace_back("top-left");
  if (at(c.cols - 1, 0) == 0) missing.emplace_back("top-right");
  if (at(0, c.rows - 1) == 0) missing.emplace_back("bottom-left");
  if (at(c.cols - 1, c.rows - 1) == 0) missing.emplace_back("bottom-right");
  if (!missing.empty()) {
    std::string which;
    for (const auto& m : missing) which += (which.empty() ? "" : ", ") + m;
    c.messages.push_back(fmt::format(
        "corners of the image not covered ({}): move the board into them, distortion is "
        "weakly constrained there",
        which));
  }
  if (c.covered_fraction < 0.75) {
    c.messages.push_back(
        fmt::format("only {:.0f}% of the image regions saw board corners: sweep "
                    "the board over the whole image",
                    100.0 * c.covered_fraction));
  }
  for (const auto& p : poses) {
    if (p.used && p.tilt_deg >= o.tilt_min_deg) ++c.tilted_frames;
  }
  if (c.tilted_frames < o.min_tilted_frames) {
    c.messages.push_back(fmt::format(
        "too few frames with tilt ({} above {:.0f} deg, want {}): tilt the board toward and away "
        "from the camera so focal length is observable",
        c.tilted_frames, o.tilt_min_deg, o.min_tilted_frames));
  }
  c.good = c.messages.empty();
  return c;
}

}  // namespace

Result<IntrinsicsResult> calibrate_intrinsics(const std::vector<FrameDetection>& frames,
                                              cv::Size size, const IntrinsicsOptions& o) {
  if (size.width < 16 || size.height < 16) {
    return fail(ErrorCode::kInvalidArgument, "image size: {}x{} is too small", size.width,
                size.height);
  }
  if (o.model == DistortionModel::kNone) {
    return fail(ErrorCode::kInvalidArgument, "intrinsics.model: must be radtan or equidistant");
  }
  if (o.min_frames < 3) {
    return fail(ErrorCode::kOutOfRange, "intrinsics.min_frames: must be >= 3, got {}",
                o.min_frames);
  }
  if (o.coverage_cols < 2 || o.coverage_rows < 2) {
    return fail(ErrorCode::kOutOfRange, "intrinsics.coverage_cols/rows: must be >= 2");
  }
  IntrinsicsResult out;
  out.frames.resize(frames.size());
  std::vector<size_t> active;
  for (size_t i = 0; i < frames.size(); ++i) {
    out.frames[i].index = i;
    if (!frames[i].accepted) {
      out.frames[i].reason =
          frames[i].reject_reason.empty() ? "not accepted by detection" : frames[i].reject_reason;
      continue;
    }
    if (frames[i].image_points.size() != frames[i].object_points.size() ||
        frames[i].image_points.size() < 4) {
      return fail(ErrorCode::kInvalidArgument, "frame {}: {} image points but {} board points", i,
                  frames[i].image_points.size(), frames[i].object_points.size());
    }
    active.push_back(i);
  }
  const auto need = static_cast<size_t>(o.min_frames);
  if (active.size() < need) {
    return fail(ErrorCode::kInvalidArgument,
                "too few frames with the board: {} of {} usable, need {} (each with >= 8 tags)",
                active.size(), frames.size(), o.min_frames);
  }
  Solve s;
  for (int round = 0;; ++round) {
    std::vector<const FrameDetection*> used;
    for (size_t i : active) used.push_back(&frames[i]);
    auto solved = solve_once(used, size, o.model);
    if (!solved) return tl::unexpected(solved.error());
    s = std::move(*solved);
    if (round >= o.max_outlier_rounds) break;
    std::vector<double> sorted = s.frame_rms;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted[sorted.size() / 2];
    const double limit = std::max(o.outlier_factor * median, o.outlier_floor_px);
    std::vector<size_t> keep;
    for (size_t j = 0; j < active.size(); ++j) {
      if (s.frame_rms[j] <= limit) {
        keep.push_back(active[j]);
      } else {
        out.frames[active[j]].reason =
            fmt::format("outlier: RMS {:.2f} px > {:.2f} px", s.frame_rms[j], limit);
        out.frames[active[j]].rms_px = s.frame_rms[j];
      }
    }
    if (keep.size() == active.size()) break;
    if (keep.size() < need) {
      return fail(ErrorCode::kInvalidArgument,
                  "too few consistent frames: {} left after dropping outliers, need {}",
                  keep.size(), o.min_frames);
    }
    active = std::move(keep);
  }
  for (size_t j = 0; j < active.size(); ++j) {
    FramePose& p = out.frames[active[j]];
    p.used = true;
    p.reason.clear();
    p.rms_px = s.frame_rms[j];
    p.T_cam_board = to_iso(s.rvecs[j], s.tvecs[j]);
    const Vec3 normal = p.T_cam_board.linear().col(2);
    p.tilt_deg = std::acos(std::min(1.0, std::abs(normal.z()))) * 180.0 / std::numbers::pi;
  }
  CameraCalibration& cam = out.camera;
  cam.width = size.width;
  cam.height = size.height;
  cam.fx = s.k.at<double>(0, 0);
  cam.fy = s.k.at<double>(1, 1);
  cam.cx = s.k.at<double>(0, 2);
  cam.cy = s.k.at<double>(1, 2);
  cam.model = o.model;
  for (size_t i = 0; i < 4; ++i) cam.distortion[i] = s.d.at<double>(static_cast<int>(i));
  cam.placeholder = false;
  out.rms_px = s.rms;
  out.frames_used = static_cast<int>(active.size());
  out.frames_rejected = static_cast<int>(frames.size()) - out.frames_used;
  std::vector<const FrameDetection*> used;
  for (size_t i : active) used.push_back(&frames[i]);
  out.coverage = coverage(used, out.frames, size, o);
  return out;
}

Result<Iso3> solve_board_pose(const FrameDetection& frame, const CameraCalibration& cam) {
  if (frame.image_points.size() < 4 || frame.image_points.size() != frame.object_points.size()) {
    return fail(ErrorCode::kInvalidArgument, "board pose: need >= 4 matched corners, got {}",
                frame.image_points.size());
  }
  cv::Mat k = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  cv::Mat d = (cv::Mat_<double>(4, 1) << cam.distortion[0], cam.distortion[1], cam.distortion[2],
               cam.distortion[3]);
  std::vector<cv::Point2f> undist;
  if (cam.model == DistortionModel::kEquidistant) {
    cv::fisheye::undistortPoints(frame.image_points, undist, k, d);
  } else {
    cv::undistortPoints(frame.image_points, undist, k, d);
  }
  cv::Mat rvec;
  cv::Mat tvec;
  const bool ok_pnp = cv::solvePnP(frame.object_points, undist, cv::Mat::eye(3, 3, CV_64F),
                                   cv::Mat(), rvec, tvec, false, cv::SOLVEPNP_IPPE);
  if (!ok_pnp) return fail(ErrorCode::kInvalidArgument, "board pose: solvePnP failed");
  cv::solvePnPRefineLM(frame.object_points, undist, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rvec,
                       tvec);
  return to_iso(rvec, tvec);
}

}  // namespace vn::calibration
