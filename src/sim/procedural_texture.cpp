// Procedural ground texture and the mip pyramid (pure: no files).
#include <array>
#include <cmath>
#include <map>
#include <mutex>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "sim/rng.hpp"
#include "sim/texture.hpp"

namespace vn::sim {
namespace {

bool is_pow2(int v) {
  return v > 0 && (v & (v - 1)) == 0;
}

// Adds periodic value noise with grid cells of `cell` texels (the tile wraps seamlessly: the
// random grid is wrap-padded before the bicubic upsampling and cropped after).
void add_value_noise(cv::Mat& acc, Rng& rng, int cell, float amplitude) {
  const int n = acc.cols / cell;
  cv::Mat grid(n, n, CV_32F);
  for (int r = 0; r < n; ++r) {
    auto* row = grid.ptr<float>(r);
    for (int c = 0; c < n; ++c) row[c] = static_cast<float>(rng.uniform(-1.0, 1.0));
  }
  constexpr int kPad = 2;
  cv::Mat padded;
  cv::copyMakeBorder(grid, padded, kPad, kPad, kPad, kPad, cv::BORDER_WRAP);
  cv::Mat up;
  cv::resize(padded, up, cv::Size((n + 2 * kPad) * cell, (n + 2 * kPad) * cell), 0, 0,
             cv::INTER_CUBIC);
  acc += amplitude * up(cv::Rect(kPad * cell, kPad * cell, acc.cols, acc.rows));
}

float shape_gray(Rng& rng) {
  // High contrast: either clearly dark or clearly bright.
  return rng.uniform() < 0.5 ? static_cast<float>(rng.uniform(10.0, 80.0))
                             : static_cast<float>(rng.uniform(175.0, 245.0));
}

// Draws one shape at (cx, cy) and again at the tile's periodic copies, so shapes crossing the
// border continue on the other side and the tile wraps without seams or empty bands.
template <class DrawFn>
void draw_wrapped(cv::Mat& img, double cx, double cy, const DrawFn& draw) {
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) draw(cx + dx * img.cols, cy + dy * img.rows);
  }
}

// Draws `count` shapes with log-uniform sizes in [min_size, max_size] texels.
void draw_shapes(cv::Mat& img, Rng& rng, int count, double min_size, double max_size) {
  for (int i = 0; i < count; ++i) {
    const double size = min_size * std::exp(rng.uniform() * std::log(max_size / min_size));
    const double x = rng.uniform(0.0, img.cols);
    const double y = rng.uniform(0.0, img.rows);
    const double aspect = rng.uniform(0.5, 2.0);
    const double angle = rng.uniform(0.0, std::numbers::pi);
    const float gray = shape_gray(rng);
    const double kind = rng.uniform();
    const int squares = 3 + static_cast<int>(rng.uniform() * 3.0);
    const float other = gray > 128.0f ? static_cast<float>(rng.uniform(10.0, 70.0))
                                      : static_cast<float>(rng.uniform(185.0, 245.0));
    const cv::Scalar color(static_cast<double>(gray));
    draw_wrapped(img, x, y, [&](double cx, double cy) {
      if (cx < -2 * max_size || cy < -2 * max_size || cx > img.cols + 2 * max_size ||
          cy > img.rows + 2 * max_size) {
        return;
      }
      if (kind < 0.35) {  // axis-aligned rectangle
        const cv::Point p0(static_cast<int>(cx - size * 0.5),
                           static_cast<int>(cy - size * 0.5 / aspect));
        const cv::Point p1(static_cast<int>(cx + size * 0.5),
                           static_cast<int>(cy + size * 0.5 / aspect));
        cv::rectangle(img, p0, p1, color, cv::FILLED, cv::LINE_8);
      } else if (kind < 0.55) {  // disc
        cv::circle(img, cv::Point(static_cast<int>(cx), static_cast<int>(cy)),
                   std::max(2, static_cast<int>(size * 0.5)), color, cv::FILLED, cv::LINE_8);
      } else if (kind < 0.8) {  // rotated box (corners at arbitrary angles)
        const double hx = size * 0.5;
        const double hy = size * 0.5 / aspect;
        const double ca = std::cos(angle);
        const double sa = std::sin(angle);
        std::array<cv::Point, 4> pts;
        const std::array<std::pair<double, double>, 4> corners{
            {{-hx, -hy}, {hx, -hy}, {hx, hy}, {-hx, hy}}};
        for (size_t k = 0; k < 4; ++k) {
          pts[k] = cv::Point(static_cast<int>(cx + ca * corners[k].first - sa * corners[k].second),
                             static_cast<int>(cy + sa * corners[k].first + ca * corners[k].second));
        }
        cv::fillConvexPoly(img, pts.data(), 4, color, cv::LINE_8);
      } else {  // checker patch of 3x3..5x5 squares
        const int sq = std::max(2, static_cast<int>(size / squares));
        const int x0 = static_cast<int>(cx) - sq * squares / 2;
        const int y0 = static_cast<int>(cy) - sq * squares / 2;
        for (int a = 0; a < squares; ++a) {
          for (int b = 0; b < squares; ++b) {
            const float g = ((a + b) % 2 == 0) ? gray : other;
            cv::rectangle(img, cv::Rect(x0 + a * sq, y0 + b * sq, sq, sq),
                          cv::Scalar(static_cast<double>(g)), cv::FILLED, cv::LINE_8);
          }
        }
      }
    });
  }
}

cv::Mat make_layer(Rng& rng, int size, int smallest_cell, int shape_count, double min_shape,
                   double max_shape) {
  cv::Mat acc(size, size, CV_32F, cv::Scalar(128.0));
  float amplitude = 55.0f;
  for (int cell = size / 8; cell >= smallest_cell; cell /= 2) {
    add_value_noise(acc, rng, cell, amplitude);
    amplitude *= 0.7f;
  }
  draw_shapes(acc, rng, shape_count, min_shape, max_shape);
  cv::Mat out;
  acc.convertTo(out, CV_8U);  // saturating, round to nearest
  return out;
}

}  // namespace

Result<MipTexture> MipTexture::create(const cv::Mat& gray8, double m_per_texel_x,
                                      double m_per_texel_y) {
  if (gray8.empty() || gray8.type() != CV_8UC1) {
    return fail(ErrorCode::kInvalidArgument, "texture: need a non-empty 8-bit gray image");
  }
  if (!is_pow2(gray8.cols) || !is_pow2(gray8.rows)) {
    return fail(ErrorCode::kInvalidArgument, "texture: sides must be powers of two, got {}x{}",
                gray8.cols, gray8.rows);
  }
  if (!(m_per_texel_x > 0.0) || !(m_per_texel_y > 0.0)) {
    return fail(ErrorCode::kOutOfRange, "texture: texel size must be positive");
  }
  MipTexture t;
  t.m_per_texel_x_ = m_per_texel_x;
  t.m_per_texel_y_ = m_per_texel_y;
  t.levels_.push_back(gray8.clone());
  while (t.levels_.back().cols > 1 && t.levels_.back().rows > 1) {
    const cv::Mat& prev = t.levels_.back();
    cv::Mat next;
    cv::resize(prev, next, cv::Size(prev.cols / 2, prev.rows / 2), 0, 0, cv::INTER_AREA);
    t.levels_.push_back(next);
  }
  for (size_t l = 0; l < t.levels_.size(); ++l) {
    const cv::Mat& m = t.levels_[l];
    t.fast_.push_back({m.ptr<uint8_t>(0), static_cast<ptrdiff_t>(m.step[0]), m.cols - 1, m.rows - 1,
                       std::ldexp(1.0f, -static_cast<int>(l))});
  }
  t.max_level_ = static_cast<int>(t.levels_.size()) - 1;
  return t;
}

std::shared_ptr<const GroundTexture> procedural_ground_texture(uint64_t texture_seed,
                                                               double detail_weight) {
  static std::mutex mutex;
  static std::map<std::pair<uint64_t, double>, std::weak_ptr<const GroundTexture>> cache;
  const std::lock_guard<std::mutex> lock(mutex);
  const auto key = std::make_pair(texture_seed, detail_weight);
  if (auto it = cache.find(key); it != cache.end()) {
    if (auto alive = it->second.lock()) return alive;
  }
  auto ground = std::make_shared<GroundTexture>();
  Rng coarse_rng(stream_seed(texture_seed, 101));
  // 2048 texels at 2 cm = 40.96 m; shapes 10 cm .. 2.4 m so 1.5–10 m heights see corners.
  const cv::Mat coarse = make_layer(coarse_rng, 2048, 2, 2600, 5.0, 120.0);
  ground->coarse = *MipTexture::create(coarse, 0.02, 0.02);
  if (detail_weight > 0.0) {
    Rng detail_rng(stream_seed(texture_seed, 202));
    // 2048 texels at 1.5 mm = 3.07 m; shapes 9 mm .. 12 cm for 0.3 m heights.
    const cv::Mat detail = make_layer(detail_rng, 2048, 2, 2600, 6.0, 80.0);
    ground->detail = *MipTexture::create(detail, 0.0015, 0.0015);
  }
  ground->detail_weight = static_cast<float>(detail_weight);
  std::shared_ptr<const GroundTexture> result = ground;
  cache[key] = result;
  return result;
}

}  // namespace vn::sim
