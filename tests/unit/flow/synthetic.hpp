#pragma once
// Synthetic image pairs for the flow tests: a textured "ground" warped by known motions.

#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace vn::flow::testing {

/// Blob-and-block texture with corners at many scales, mean ≈ 128; deterministic per seed.
inline cv::Mat make_texture(int width, int height, uint64_t seed, double contrast = 1.0) {
  cv::RNG rng(seed);
  cv::Mat noise(height / 4, width / 4, CV_32F);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  cv::Mat big;
  cv::resize(noise, big, cv::Size(width, height), 0, 0, cv::INTER_CUBIC);
  cv::Mat img;
  big.convertTo(img, CV_8U, 30.0 * contrast, 128.0);
  for (int i = 0; i < width * height / 900; ++i) {
    const cv::Point c(rng.uniform(0, width), rng.uniform(0, height));
    const int s = rng.uniform(3, 14);
    const int v = static_cast<int>(128 + contrast * rng.uniform(-90, 90));
    if (rng.uniform(0, 2) == 0) {
      cv::rectangle(img, cv::Rect(c.x, c.y, s, s + rng.uniform(0, 8)), cv::Scalar(v), cv::FILLED);
    } else {
      cv::circle(img, c, s / 2 + 1, cv::Scalar(v), cv::FILLED, cv::LINE_AA);
    }
  }
  cv::GaussianBlur(img, img, cv::Size(0, 0), 0.8);
  return img;
}

/// A width×height view of `world` moved by (tx, ty) px and rotated by `angle_rad` about
/// (cx, cy) (positive from +u toward +v), sampled around the world's centre.
inline cv::Mat view(const cv::Mat& world, int width, int height, double tx, double ty,
                    double angle_rad = 0.0, double scale = 1.0) {
  const double cx = (width - 1) / 2.0;
  const double cy = (height - 1) / 2.0;
  const double ox = (world.cols - width) / 2.0;
  const double oy = (world.rows - height) / 2.0;
  // dst = R·s·(src − o − c) + c + t, with R rotating +u toward +v.
  const double c = std::cos(angle_rad) * scale;
  const double s = std::sin(angle_rad) * scale;
  cv::Mat m = (cv::Mat_<double>(2, 3) << c, -s, 0, s, c, 0);
  const double px = -ox - cx;
  const double py = -oy - cy;
  m.at<double>(0, 2) = c * px - s * py + cx + tx;
  m.at<double>(1, 2) = s * px + c * py + cy + ty;
  cv::Mat out;
  cv::warpAffine(world, out, m, cv::Size(width, height), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

}  // namespace vn::flow::testing
