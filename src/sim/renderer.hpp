#pragma once
// Renders what the camera sees of the scene: the textured ground plane z = 0 (world z up) or the
// inside of a room / corridor box (sim/scene.hpp).

#include <memory>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/geometry.hpp"
#include "sim/camera_model.hpp"
#include "sim/scene.hpp"
#include "sim/texture.hpp"

namespace vn::sim {

/// How frames are rendered beyond the geometry.
struct RenderOptions {
  double image_noise_std{1.0};  ///< additive Gaussian pixel noise [gray levels], 0 = clean
  int motion_blur_samples{1};   ///< sub-frame renders averaged over the exposure; 1 = no blur
  double exposure_s{0.004};     ///< exposure time used by motion blur [s]
  int sky_gray{200};            ///< intensity of rays that miss the ground (above the horizon)
};

/// Per-pixel rays are undistorted once at construction; each render intersects them with the
/// plane (or the box faces) and samples the mip-mapped texture trilinearly at the pixel's
/// footprint on the surface it hits.
class Renderer {
 public:
  /// Ground plane only.
  Renderer(const CameraModel& camera, std::shared_ptr<const GroundTexture> texture, int sky_gray);
  /// Any scene; a kGround scene renders exactly as the ground-only constructor.
  Renderer(const CameraModel& camera, std::shared_ptr<const Scene> scene, int sky_gray);

  /// Intensities (CV_32F, 0..255) seen from T_world_cam; `out` is (re)allocated.
  void render(const Iso3& T_world_cam, cv::Mat& out) const;
  /// Same as render, added into an existing CV_32F accumulator with a weight (motion blur).
  void render_add(const Iso3& T_world_cam, float weight, cv::Mat& accumulator) const;

  /// Unit ray of each pixel in the camera frame, row-major (x, y, z interleaved).
  [[nodiscard]] const std::vector<float>& rays() const { return rays_; }

 private:
  // The box scenes: nearest of the six faces per pixel (the camera is inside the box).
  void render_box(const Iso3& T_world_cam, float weight, cv::Mat& accumulator) const;

  CameraIntrinsics k_;
  std::shared_ptr<const GroundTexture> texture_;
  std::shared_ptr<const Scene> scene_;  // null or kGround: the ground-plane path
  std::vector<float> rays_;             // 3 per pixel, unit length
  std::vector<float> angular_;          // per pixel angular size [rad] (sqrt of solid angle)
  float sky_gray_{200.0f};
};

}  // namespace vn::sim
