// Affine patch alignment (inverse compositional Lucas-Kanade) against a track's first look.
//
// Frame-to-frame KLT follows a patch's translation only; when the patch zooms (flying towards a
// wall) or shears (a slanted floor) each step's best translation slides a little, and the slide
// adds up linearly with the track's age. Aligning every frame to the patch as it looked when the
// track began, with a 2-D affine warp, keeps the point on the same surface spot.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "core/geometry.hpp"

namespace vn::vio {

/// A square patch of a gray image with its inverse-compositional Jacobian and Hessian.
struct AffineTemplate {
  int half{7};                ///< patch spans [-half, half]² pixels around its centre
  std::vector<float> values;  ///< mean-subtracted intensities, row-major
  /// ∇T · ∂W/∂p per pixel, parameter-major (parameter j of pixel k at [j·n + k]) so the
  /// per-iteration sums run over contiguous floats.
  std::vector<float> steepest;
  Eigen::Matrix<double, 6, 6> hessian_inv;  ///< (Σ steepestᵀ steepest)⁻¹
  double stddev{0.0};                       ///< intensity std-dev of the patch
};

/// Where the template lies in a later image: y = A·x + p for template offsets x.
struct AffineFit {
  Mat2 A{Mat2::Identity()};  ///< linear part (zoom, rotation, shear)
  Vec2 p{Vec2::Zero()};      ///< image position of the template's centre [px]
  double residual_rms{0.0};  ///< RMS intensity difference after alignment (bias removed)
  int iterations{0};         ///< Gauss-Newton steps taken
};

/// Samples the patch of `gray` (CV_8UC1) centred on `center_px`. Empty when the patch (plus a
/// one-pixel gradient border) leaves the image or lacks texture in some direction (the smallest
/// eigenvalue of the translation block of the Hessian per pixel below `min_eigen`).
std::optional<AffineTemplate> make_affine_template(const cv::Mat& gray, const Vec2& center_px,
                                                   int half, double min_eigen);

/// Aligns `tmpl` to `gray` starting from (A0, p0). Empty when a sample leaves the image, the warp
/// degenerates, or the steps do not converge below `epsilon_px` (largest motion of a patch corner
/// in one step) within `max_iterations`.
std::optional<AffineFit> align_affine(const AffineTemplate& tmpl, const cv::Mat& gray,
                                      const Mat2& A0, const Vec2& p0, int max_iterations,
                                      double epsilon_px);

}  // namespace vn::vio
