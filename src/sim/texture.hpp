#pragma once
// Ground-plane texture: mip-mapped, wrapping (the plane is infinite), procedural or from a file.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/result.hpp"

namespace vn::sim {

/// Where the ground texture comes from and how big it is.
struct TextureOptions {
  std::string path;               ///< image file (any cv::imread format); empty = procedural
  double file_m_per_texel{0.01};  ///< ground size of one file pixel [m]
  uint64_t texture_seed{7};       ///< procedural texture seed; separate so runs share a texture
  double detail_weight{0.6};      ///< weight of the fine (1.5 mm) layer that keeps 0.3 m trackable
};

/// One texture with its mip pyramid; sizes are powers of two so coordinates wrap by masking.
class MipTexture {
 public:
  MipTexture() = default;
  /// Builds the pyramid (2x2 box filter) of an 8-bit image with power-of-two sides.
  static Result<MipTexture> create(const cv::Mat& gray8, double m_per_texel_x,
                                   double m_per_texel_y);

  /// Trilinear sample; s, t in level-0 texels (texel i spans [i, i+1)), lod = log2 of the pixel
  /// footprint in level-0 texels.
  [[nodiscard]] float sample(float s, float t, float lod) const {
    if (!(lod > 0.0f)) return bilinear(0, s, t);
    if (lod >= static_cast<float>(max_level_)) return bilinear(max_level_, s, t);
    const int l0 = static_cast<int>(lod);
    const float frac = lod - static_cast<float>(l0);
    const float v0 = bilinear(l0, s, t);
    const float v1 = bilinear(l0 + 1, s, t);
    return v0 + frac * (v1 - v0);
  }

  /// Raw view of one level for the hot loop (no cv::Mat indirection).
  struct Level {
    const uint8_t* data;
    ptrdiff_t step;
    int mask_x;
    int mask_y;
    float scale;  // 2^-level
  };
  /// The levels as raw views (valid while this texture lives).
  [[nodiscard]] const std::vector<Level>& levels() const { return fast_; }

  /// sample() over a copy of levels(): lets a render loop keep the views in local memory that
  /// its output writes cannot alias.
  static float sample_levels(const Level* levels, int max_level, float s, float t, float lod) {
    if (!(lod > 0.0f)) return bilinear_level(levels[0], s, t);
    if (lod >= static_cast<float>(max_level)) return bilinear_level(levels[max_level], s, t);
    const int l0 = static_cast<int>(lod);
    const float frac = lod - static_cast<float>(l0);
    const float v0 = bilinear_level(levels[l0], s, t);
    const float v1 = bilinear_level(levels[l0 + 1], s, t);
    return v0 + frac * (v1 - v0);
  }
  /// Highest mip level index.
  [[nodiscard]] int max_level() const { return max_level_; }

  /// Ground size of a level-0 texel along world x / y [m].
  [[nodiscard]] double m_per_texel_x() const { return m_per_texel_x_; }
  [[nodiscard]] double m_per_texel_y() const { return m_per_texel_y_; }
  /// Level-0 width / height [texels].
  [[nodiscard]] int width() const { return levels_.empty() ? 0 : levels_[0].cols; }
  [[nodiscard]] int height() const { return levels_.empty() ? 0 : levels_[0].rows; }
  /// Number of mip levels.
  [[nodiscard]] int level_count() const { return static_cast<int>(levels_.size()); }
  /// Level-0 image (for inspection and tests).
  [[nodiscard]] const cv::Mat& base() const { return levels_.at(0); }

 private:
  [[nodiscard]] float bilinear(int level, float s0, float t0) const {
    return bilinear_level(fast_[static_cast<size_t>(level)], s0, t0);
  }

  static float bilinear_level(const Level& lv, float s0, float t0) {
    const float s = s0 * lv.scale - 0.5f;
    const float t = t0 * lv.scale - 0.5f;
    const float fs = floor_fast(s);
    const float ft = floor_fast(t);
    const float a = s - fs;
    const float b = t - ft;
    const int i0 = static_cast<int>(fs) & lv.mask_x;
    const int i1 = (i0 + 1) & lv.mask_x;
    const int j0 = static_cast<int>(ft) & lv.mask_y;
    const int j1 = (j0 + 1) & lv.mask_y;
    const uint8_t* r0 = lv.data + static_cast<ptrdiff_t>(j0) * lv.step;
    const uint8_t* r1 = lv.data + static_cast<ptrdiff_t>(j1) * lv.step;
    const float top = static_cast<float>(r0[i0]) + a * static_cast<float>(r0[i1] - r0[i0]);
    const float bot = static_cast<float>(r1[i0]) + a * static_cast<float>(r1[i1] - r1[i0]);
    return top + b * (bot - top);
  }

  // std::floor is a libm call on baseline x86-64 (no SSE4.1); this is the hot loop.
  static float floor_fast(float x) {
    const auto i = static_cast<float>(static_cast<int>(x));
    return i > x ? i - 1.0f : i;
  }

  std::vector<cv::Mat> levels_;
  std::vector<Level> fast_;
  int max_level_{0};
  double m_per_texel_x_{0.01};
  double m_per_texel_y_{0.01};
};

/// The ground: a coarse layer that spans tens of metres and an optional fine layer that tiles.
struct GroundTexture {
  MipTexture coarse;  ///< the large layer (procedural 40.96 m tile, or the file image)
  MipTexture detail;  ///< fine layer (3 m tile at 1.5 mm); unused when detail_weight 0
  /// intensity = (1-w')·coarse + w'·detail, w' = detail_weight faded to 0 as the fine layer's
  /// mip level goes from 2 to 3.5 (so its 3 m period never shows from high up).
  float detail_weight{0.0f};
};

/// Procedural ground for a seed: multi-octave value noise plus rectangles, discs, rotated boxes
/// and checker patches from 1 cm to 2 m. Cached per (seed, weight) process-wide, so many
/// simulators share one copy.
std::shared_ptr<const GroundTexture> procedural_ground_texture(uint64_t texture_seed,
                                                               double detail_weight);

/// Ground texture for the options: the image file when a path is given (read with cv::imread,
/// resized to power-of-two sides), else the procedural one.
Result<std::shared_ptr<const GroundTexture>> load_ground_texture(const TextureOptions& options);

/// Mip levels of a GroundTexture's fine layer over which its weight fades out.
inline constexpr float kDetailFadeStart = 2.0f;
inline constexpr float kDetailFadeEnd = 3.5f;

/// log2 approximation (|error| < 0.005) good enough to pick a mip level in the render loop.
inline float fast_log2(float x) {
  uint32_t bits = 0;
  std::memcpy(&bits, &x, sizeof bits);
  const auto exponent = static_cast<float>(static_cast<int>((bits >> 23U) & 255U) - 128);
  bits = (bits & 0x7FFFFFU) | 0x3F800000U;
  float m = 0.0f;
  std::memcpy(&m, &bits, sizeof m);
  return exponent + (-0.34484843f * m + 2.02466578f) * m - 0.67487759f;
}

}  // namespace vn::sim
