#pragma once
// VIO front end: sparse KLT feature tracking with gyro prediction, outlier rejection and
// grid-based top-up, producing undistorted normalized observations with stable ids.

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "core/camera.hpp"
#include "core/geometry.hpp"
#include "vio/affine_patch.hpp"

namespace vn::vio {

/// Tuning of the feature tracker.
struct TrackerOptions {
  int max_features{150};  ///< cap on tracked features; more costs filter time, fewer hurts geometry
  int min_distance_px{20};  ///< radius kept free around a feature so new corners spread out
  int klt_window_px{21};    ///< KLT window side; larger tolerates blur, smaller is faster
  int pyramid_levels{3};    ///< extra pyramid levels above the base (handles motions > window)
  double ransac_threshold_px{1.0};  ///< epipolar distance to keep a track (expressed in pixels)
  int fast_threshold{20};           ///< FAST intensity threshold for new corners
  int grid_cols{8};                 ///< detection grid columns: even coverage across the image
  int grid_rows{6};                 ///< detection grid rows
  int klt_max_iterations{30};       ///< KLT iteration cap per level
  double klt_epsilon{0.01};         ///< KLT convergence step [px]
  double fb_threshold_px{0.5};      ///< forward-backward round-trip error to keep a track [px]
  int border_px{8};                 ///< tracks and corners closer than this to the edge are dropped
  int ransac_min_points{12};        ///< below this many tracks RANSAC is skipped (unreliable)
  double ransac_min_parallax_px{3.0};  ///< below this median parallax E is undetermined: gyro gate
  double ransac_confidence{0.99};      ///< RANSAC success probability
  int ransac_max_iterations{200};      ///< cap on the gyro-aided two-point RANSAC samples
  double rotation_gate_px{3.0};   ///< no-parallax frames: max distance from the gyro prediction
  bool use_clahe{true};           ///< equalize low-contrast images before tracking
  double clahe_min_stddev{20.0};  ///< image intensity std-dev below which CLAHE is applied
  double clahe_clip_limit{3.0};   ///< CLAHE contrast clip limit
  bool affine_refine{true};  ///< align each track to its first look (affine): stops KLT's slide
  int affine_half_px{7};     ///< affine template half-side: (2h+1)² pixels
  int affine_max_iterations{10};          ///< Gauss-Newton steps per alignment
  double affine_epsilon_px{0.02};         ///< converged when no patch corner moves more [px]
  double affine_max_correction_px{1.5};   ///< farther from KLT's answer: not trusted, re-anchor
  double affine_max_residual_ratio{0.5};  ///< residual RMS / patch std-dev above this: re-anchor
  double affine_min_eigen{20.0};  ///< per-pixel gradient energy [gray²/px²] a template needs
  double affine_max_zoom{1.4};    ///< patch scaled beyond [1/z, z]: re-take it (blur, aliasing)
};

/// One feature seen in one frame.
struct FeatureObservation {
  uint64_t id{0};              ///< stable across frames while the feature is tracked; never reused
  Vec2 px{Vec2::Zero()};       ///< distorted pixel position in the image
  Vec2 xy_norm{Vec2::Zero()};  ///< undistorted normalized coords (z = 1) in the camera frame
  int track_length{1};         ///< number of frames this id has been seen in (1 = new)
};

/// The tracker's output for one image.
struct TrackedFrame {
  int64_t t_cam_ns{0};                       ///< the frame's camera-clock stamp
  std::vector<FeatureObservation> features;  ///< all features in this frame (tracked + new)
  int new_features{0};                       ///< detected in this frame
  int lost_features{0};                      ///< previous frame's features not carried over
  double mean_parallax_px{0};                ///< mean pixel displacement of carried-over features
  int klt_outliers{0};       ///< tracks dropped by KLT status or the forward-backward check
  int ransac_outliers{0};    ///< tracks dropped by the epipolar RANSAC
  double mean_klt_error{0};  ///< mean KLT patch residual of the forward tracks (diagnostic)
  int affine_refined{0};     ///< tracks moved onto their anchored patch
  int affine_reanchored{0};  ///< tracks whose patch was re-taken (looked too different, zoomed)
};

/// Pixel ↔ normalized-coordinate conversions for one calibrated camera.
class CameraModel {
 public:
  /// Model of `camera` (radtan, equidistant or no distortion).
  explicit CameraModel(const CameraCalibration& camera);
  /// Undistorted normalized coordinates (z = 1) of distorted pixels.
  [[nodiscard]] std::vector<Vec2> undistort(const std::vector<cv::Point2f>& px) const;
  /// Distorted pixel of a camera-frame direction (z > 0 required by the caller).
  [[nodiscard]] cv::Point2f project(const Vec3& p_cam) const;
  /// The calibration this model was built from.
  [[nodiscard]] const CameraCalibration& calibration() const { return camera_; }

 private:
  CameraCalibration camera_;
  cv::Mat K_;
  cv::Mat D_;
};

/// Sparse KLT tracker over a sequence of images from one camera.
class FeatureTracker {
 public:
  /// A tracker for images of `camera` (core/camera.hpp; its size, intrinsics and distortion).
  FeatureTracker(const TrackerOptions& options, const CameraCalibration& camera);

  /// Tracks the previous frame's features into `gray` (CV_8UC1), rejects outliers
  /// (forward-backward KLT check, then on the undistorted points: with the gyro a two-point
  /// translation RANSAC, or a gate around the prediction when there is too little parallax;
  /// without it five-point essential RANSAC, or a homography RANSAC on small motion),
  /// tops up new corners in empty grid cells. R_cur_prev_cam (optional, from the gyro) rotates
  /// camera-frame directions at the previous frame into the current one (d_cur = R · d_prev);
  /// it predicts positions before KLT. An empty or non-8-bit image returns an empty frame and
  /// resets the tracker.
  TrackedFrame track(const cv::Mat& gray, int64_t t_cam_ns,
                     const std::optional<Mat3>& R_cur_prev_cam);

  /// Forgets all tracks (ids keep increasing so they are never reused).
  void reset();

  /// The camera model used for undistortion.
  [[nodiscard]] const CameraModel& camera_model() const { return model_; }

 private:
  struct Track {
    uint64_t id;
    cv::Point2f px;
    int length;
    Vec2 xy_norm;  // undistorted px, computed once when the track gets this position
    std::shared_ptr<const AffineTemplate> look;  // the patch as it was when (re-)anchored
    Mat2 A_look{Mat2::Identity()};               // where that patch lies now: y = A·x + px
  };

  // Moves `px` onto the track's anchored patch (or re-anchors it there); counts in `out`.
  void refine(const cv::Mat& image, Track& track, cv::Point2f& px, TrackedFrame& out) const;
  void anchor(const cv::Mat& image, Track& track, const cv::Point2f& px) const;

  void detect(const cv::Mat& image, TrackedFrame& out);
  [[nodiscard]] std::vector<uchar> epipolar_inliers(const std::vector<cv::Point2f>& prev_px,
                                                    const std::vector<cv::Point2f>& cur_px,
                                                    const std::vector<Vec2>& xa,
                                                    const std::vector<Vec2>& xb,
                                                    const std::optional<Mat3>& R_cur_prev_cam,
                                                    TrackedFrame& out) const;
  [[nodiscard]] std::vector<uchar> translation_ransac(const std::vector<Vec3>& derotated_prev,
                                                      const std::vector<Vec3>& cur,
                                                      double threshold_norm) const;

  TrackerOptions options_;
  CameraModel model_;
  std::vector<cv::Mat> prev_pyramid_;
  std::vector<Track> tracks_;
  uint64_t next_id_{1};
};

}  // namespace vn::vio
