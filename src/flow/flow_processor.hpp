#pragma once
// Optical-flow processor (DESIGN §3 step 3): image motion between consecutive frames of one
// camera. Pure image math, no I/O. KLT features are kept across frames and replenished per grid
// cell, checked forward-backward, undistorted with the calibration, and fitted with a RANSAC
// homography (exact for a ground plane under any camera motion), so the reported motion is the
// motion at the principal point — unbiased by where the features happen to lie.

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.hpp"
#include "core/geometry.hpp"
#include "core/result.hpp"

namespace vn::flow {

/// Tuning of the flow processor; the defaults suit 320×240 … 640×480 at 20–60 fps.
struct FlowOptions {
  int pyramid_levels{3};  ///< highest pyramid level (0-based); 3: ±32 px around the motion prior
  int lk_window_px{8};  ///< KLT window side [px]; 8 = one SIMD row in OpenCV (2.2× cheaper than 11)
  int lk_max_iterations{12};       ///< KLT iterations per level
  double lk_epsilon_px{0.02};      ///< KLT stops when the update is below this [px]
  double lk_min_eig{1e-4};         ///< KLT drops weaker gradient matrices (OpenCV units)
  int grid_cols{8};                ///< detection grid columns; each cell keeps its own features
  int grid_rows{6};                ///< detection grid rows
  int features_per_cell{4};        ///< a cell with fewer tracked features gets new detections
  int max_features{160};           ///< cap on tracked features (cost is linear in it)
  int fast_threshold{14};          ///< FAST threshold on the normalised image (intensity units)
  int min_feature_distance_px{8};  ///< new features keep this far from existing ones [px]
  int border_px{8};                ///< features closer to the image edge are dropped [px]
  double fb_max_error_px{0.6};     ///< forward-backward round-trip error above this rejects a track
  double ransac_threshold_px{1.0};  ///< homography inlier threshold (converted to normalised)
  int ransac_max_iterations{300};   ///< RANSAC iterations cap (it stops earlier when confident)
  int min_inliers{10};              ///< fewer inliers than this → invalid (quality 0)
  double inlier_count_scale{80.0};  ///< count term 1 − exp(−n/scale): 0.71 at 100, 0.86 at 160
  double residual_scale_px{0.35};   ///< residual term 1/(1 + (rms/scale)²)
  double texture_ref{5000.0};  ///< median raw min-eigenvalue for a full texture score (√ ramp)
  double normalise_target_std{40.0};  ///< frames are gain-normalised to this std (brightness)
  double normalise_max_gain{3.0};     ///< cap on that gain so noise on blank scenes stays small
  /// A first try on a reduced pyramid (from the motion prior) with fewer inliers than this
  /// fraction of the tracks is redone on the full pyramid.
  double retry_inlier_ratio{0.8};
  int fallback_levels{1};  ///< levels of the last retry (periodic texture aliases coarse)
  double fallback_inlier_ratio{0.5};  ///< that retry runs below this inlier fraction
  bool use_motion_prior{true};        ///< start each track at its last displacement (smooth motion)
  int min_quality{8};                 ///< a computed quality below this is reported as 0 (invalid)
  double min_texture{0.25};  ///< texture score below this (min-eig < texture_ref/16) → invalid
  double max_scale_change{0.25};  ///< |scale − 1| between frames above this → invalid
  double max_rotation_rad{0.6};   ///< |rotation| between frames above this → invalid
};

/// Image motion between the previous and the current frame.
struct FlowMeasurement {
  bool valid{false};  ///< false: no usable motion (first frame, low texture, fit failed)
  /// 0 invalid … 255 excellent (count × spread × residual × texture × inlier ratio).
  int quality{0};
  /// Motion of the image content at the principal point in undistorted normalised coordinates
  /// (x right, y down); for small angles the camera's angular flow [rad]. Zero when invalid.
  Vec2 delta_norm{Vec2::Zero()};
  Vec2 delta_px{Vec2::Zero()};  ///< delta_norm × (fx, fy): the same motion in ideal pixels
  /// Rotation of the image content about the principal point [rad], positive from +u toward +v
  /// (clockwise on screen). A camera turning by +ψ about its optical axis gives −ψ here.
  double rotation_rad{0.0};
  double scale{1.0};        ///< image scale change (> 1: content grows, the camera descends)
  int tracked{0};           ///< tracks that survived KLT, bounds and the forward-backward check
  int inliers{0};           ///< tracks consistent with the fitted model
  int new_features{0};      ///< features detected this frame (replenishment)
  double spread{0.0};       ///< fraction of grid cells holding an inlier, 0–1
  double residual_px{0.0};  ///< RMS inlier residual [px]
  double texture{0.0};      ///< texture score 0–1 from the features' gradient strength
  /// Median min-eigenvalue of the inliers' gradient matrix, in raw-intensity units.
  double min_eig_raw{0.0};
};

/// Tracks features from frame to frame and measures the image motion. Not thread-safe; one
/// instance per camera. The first frame (and the first after reset) returns an invalid result.
class FlowProcessor {
 public:
  /// Builds a processor for a calibrated camera; rejects bad intrinsics or options.
  static Result<FlowProcessor> create(const CameraCalibration& camera, FlowOptions options = {});

  /// Processes one 8-bit grey frame of the calibrated size; errors name a wrong type or size.
  Result<FlowMeasurement> process(const cv::Mat& gray);

  /// Forgets the previous frame and every feature.
  void reset();

  /// Current feature positions [px] in the last processed frame.
  [[nodiscard]] const std::vector<cv::Point2f>& features() const { return pts_; }
  /// Frames each current feature has been tracked through (0 = detected in the last frame).
  [[nodiscard]] const std::vector<int>& feature_ages() const { return ages_; }
  /// The options in use.
  [[nodiscard]] const FlowOptions& options() const { return options_; }

 private:
  FlowProcessor(const CameraCalibration& camera, const FlowOptions& options);
  // One tracking try: KLT both ways, round-trip check, undistortion, RANSAC homography.
  struct Attempt {
    std::vector<int> tracked;            // indices into pts_ that survived
    std::vector<cv::Point2f> prev_norm;  // their previous undistorted normalised positions
    std::vector<cv::Point2f> cur_px;     // their current positions [px]
    std::vector<cv::Point2f> cur_norm;   // undistorted normalised
    std::vector<float> min_eig;          // KLT min eigenvalue per track
    std::vector<uchar> mask;             // RANSAC inlier flags
    cv::Mat h;                           // homography prev → cur (normalised), empty on failure
    int inliers{0};
    double p90_deviation_px{0.0};  // 90th percentile of |forward result − prior| [px]
  };
  // Fewest pyramid levels (≥ 1) whose KLT search reaches reach_px.
  [[nodiscard]] int levels_for_reach(double reach_px) const;
  void track(int levels, Attempt& a);
  void normalise(const cv::Mat& gray);
  void replenish(FlowMeasurement& m);
  void undistort(const std::vector<cv::Point2f>& px, std::vector<cv::Point2f>& norm) const;
  [[nodiscard]] int cell_of(const cv::Point2f& p) const;

  CameraCalibration camera_;
  FlowOptions options_;
  cv::Mat K_;
  cv::Mat dist_;
  cv::Size win_;
  double gain_{1.0};  // gain of the current frame's normalisation (raw → normalised)

  cv::Mat norm_;                   // normalised current frame
  std::vector<cv::Mat> pyr_prev_;  // pyramid of the previous frame
  std::vector<cv::Mat> pyr_cur_;   // pyramid of the current frame
  bool have_prev_{false};

  // Features of the previous (after process: current) frame.
  std::vector<cv::Point2f> pts_;       // [px]
  std::vector<cv::Point2f> norm_pts_;  // undistorted normalised
  std::vector<cv::Point2f> motion_;    // last displacement [px], the prior for the next frame
  std::vector<int> ages_;
  cv::Point2f median_motion_{0.f, 0.f};
  int next_levels_{-1};  // levels of the next first try; −1 = the full pyramid

  // Scratch buffers reused every frame.
  Attempt attempt_, retry_;
  std::vector<cv::Point2f> fwd_, back_, in_cur_;
  std::vector<uchar> status_, status_back_;
  std::vector<float> err_, err_back_, deviation_;
  std::vector<int> index_;
  std::vector<int> cell_count_;
  std::vector<cv::KeyPoint> keypoints_;
};

}  // namespace vn::flow
