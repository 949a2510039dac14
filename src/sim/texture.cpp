// Ground texture from an image file (the only file access of the texture code).
#include "sim/texture.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace vn::sim {
namespace {
int next_pow2(int v) {
  int p = 1;
  while (p < v) p *= 2;
  return p;
}
}  // namespace

Result<std::shared_ptr<const GroundTexture>> load_ground_texture(const TextureOptions& options) {
  if (options.path.empty()) {
    if (!(options.detail_weight >= 0.0 && options.detail_weight <= 1.0)) {
      return fail(ErrorCode::kOutOfRange, "texture.detail_weight: must be in [0, 1], got {}",
                  options.detail_weight);
    }
    return procedural_ground_texture(options.texture_seed, options.detail_weight);
  }
  if (!(options.file_m_per_texel > 0.0 && options.file_m_per_texel < 10.0)) {
    return fail(ErrorCode::kOutOfRange, "texture.file_m_per_texel: must be in (0, 10) m, got {}",
                options.file_m_per_texel);
  }
  const cv::Mat img = cv::imread(options.path, cv::IMREAD_GRAYSCALE);
  if (img.empty()) {
    return fail(ErrorCode::kNotFound, "texture.path: cannot read image '{}'", options.path);
  }
  if (img.cols < 8 || img.rows < 8) {
    return fail(ErrorCode::kInvalidArgument, "texture.path: image '{}' is smaller than 8x8",
                options.path);
  }
  const int w = next_pow2(img.cols);
  const int h = next_pow2(img.rows);
  cv::Mat resized;
  if (w != img.cols || h != img.rows) {
    cv::resize(img, resized, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  } else {
    resized = img;
  }
  // Keep the physical size of the image: texels shrink by the resize factor.
  const double mx = options.file_m_per_texel * img.cols / w;
  const double my = options.file_m_per_texel * img.rows / h;
  auto mip = MipTexture::create(resized, mx, my);
  if (!mip) return tl::unexpected(mip.error());
  auto ground = std::make_shared<GroundTexture>();
  ground->coarse = std::move(*mip);
  ground->detail_weight = 0.0f;  // the user's image is the whole ground
  return std::shared_ptr<const GroundTexture>(ground);
}

}  // namespace vn::sim
