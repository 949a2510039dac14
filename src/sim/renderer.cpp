#include "sim/renderer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <utility>

namespace vn::sim {

namespace {

// One mip texture as local level views plus its texel coordinates of the camera centre.
struct LayerView {
  static constexpr int kMaxLevels = 24;
  std::array<MipTexture::Level, kMaxLevels> levels{};
  int max_level{0};
  float s0{0.0f}, t0{0.0f}, inv_s{0.0f}, inv_t{0.0f}, lod_off{0.0f};

  LayerView() = default;
  // c_s, c_t: the camera centre's coordinates [m] along the surface's texture axes.
  LayerView(const MipTexture& tex, double c_s, double c_t) {
    // Wrapped to the tile in double so that the float per-pixel offsets stay small and precise.
    auto wrapped = [](double coord, int size) {
      return static_cast<float>(coord - std::floor(coord / size) * size);
    };
    max_level = std::min(tex.max_level(), kMaxLevels - 1);
    for (int l = 0; l <= max_level; ++l) {
      levels[static_cast<size_t>(l)] = tex.levels()[static_cast<size_t>(l)];
    }
    s0 = wrapped(c_s / tex.m_per_texel_x(), tex.width());
    t0 = wrapped(c_t / tex.m_per_texel_y(), tex.height());
    inv_s = static_cast<float>(1.0 / tex.m_per_texel_x());
    inv_t = static_cast<float>(1.0 / tex.m_per_texel_y());
    lod_off =
        fast_log2(static_cast<float>(1.0 / std::sqrt(tex.m_per_texel_x() * tex.m_per_texel_y())));
  }

  // Trilinear sample at offsets (os, ot) [m] from the camera centre, at mip level lod.
  [[nodiscard]] float sample(float os, float ot, float lod) const {
    return MipTexture::sample_levels(levels.data(), max_level, s0 + os * inv_s, t0 + ot * inv_t,
                                     lod);
  }
};

// One surface's texture (the ground, or a box face): coarse layer blended with the faded fine one.
struct SurfaceView {
  LayerView coarse;
  LayerView detail;
  bool use_detail{false};
  float wd{0.0f};
  int axis_s{0};
  int axis_t{1};

  SurfaceView(const GroundTexture& g, std::array<int, 2> axes, const Vec3& c)
      : coarse(g.coarse, c[axes[0]], c[axes[1]]),
        use_detail(g.detail_weight > 0.0f && g.detail.level_count() > 0),
        wd(g.detail_weight),
        axis_s(axes[0]),
        axis_t(axes[1]) {
    if (use_detail) detail = LayerView(g.detail, c[axis_s], c[axis_t]);
  }

  // Intensity at offsets (os, ot) [m] from the camera centre's projection on this surface, for a
  // pixel footprint of 2^log_fp m.
  [[nodiscard]] float shade(float os, float ot, float log_fp) const {
    float value = coarse.sample(os, ot, log_fp + coarse.lod_off);
    if (use_detail) {
      const float dlod = log_fp + detail.lod_off;
      const float fade =
          std::clamp((kDetailFadeEnd - dlod) / (kDetailFadeEnd - kDetailFadeStart), 0.0f, 1.0f);
      if (fade > 0.0f) value += wd * fade * (detail.sample(os, ot, dlod) - value);
    }
    return value;
  }
};

}  // namespace

Renderer::Renderer(const CameraModel& camera, std::shared_ptr<const GroundTexture> texture,
                   int sky_gray)
    : k_(camera.intrinsics()),
      texture_(std::move(texture)),
      sky_gray_(static_cast<float>(sky_gray)) {
  const int w = k_.width;
  const int h = k_.height;
  const auto n = static_cast<size_t>(w) * static_cast<size_t>(h);
  rays_.resize(3 * n);
  angular_.resize(n);
  auto ray = [&](double u, double v) -> Vec3 {
    // validate() guarantees the corners undistort; inner pixels are closer to the centre.
    const auto r = camera.unproject(Vec2(u, v));
    return r ? r->normalized() : Vec3(0, 0, 1);
  };
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const Vec3 d = ray(u, v);
      const Vec3 du = ray(u + 0.5, v) - ray(u - 0.5, v);
      const Vec3 dv = ray(u, v + 0.5) - ray(u, v - 0.5);
      const auto i = static_cast<size_t>(v) * static_cast<size_t>(w) + static_cast<size_t>(u);
      rays_[3 * i + 0] = static_cast<float>(d.x());
      rays_[3 * i + 1] = static_cast<float>(d.y());
      rays_[3 * i + 2] = static_cast<float>(d.z());
      angular_[i] = static_cast<float>(std::sqrt(du.cross(dv).norm()));
    }
  }
}

Renderer::Renderer(const CameraModel& camera, std::shared_ptr<const Scene> scene, int sky_gray)
    : Renderer(camera, scene ? scene->ground() : nullptr, sky_gray) {
  scene_ = std::move(scene);
}

void Renderer::render(const Iso3& T_world_cam, cv::Mat& out) const {
  out.create(k_.height, k_.width, CV_32F);
  out.setTo(cv::Scalar(0.0));
  render_add(T_world_cam, 1.0f, out);
}

void Renderer::render_add(const Iso3& T_world_cam, float weight, cv::Mat& acc) const {
  CV_Assert(acc.type() == CV_32F && acc.rows == k_.height && acc.cols == k_.width);
  if (scene_ && scene_->kind() != SceneKind::kGround) {
    render_box(T_world_cam, weight, acc);
    return;
  }
  const Mat3 r = T_world_cam.linear();
  const Vec3 c = T_world_cam.translation();
  const float sky = weight * sky_gray_;
  if (!(c.z() > 1e-6)) {  // at or below the ground: nothing sensible to see
    acc += cv::Scalar(static_cast<double>(sky));
    return;
  }
  // Built once per render; each row worker takes a local copy.
  const SurfaceView ground(*texture_, {0, 1}, c);
  const auto r00 = static_cast<float>(r(0, 0)), r01 = static_cast<float>(r(0, 1)),
             r02 = static_cast<float>(r(0, 2));
  const auto r10 = static_cast<float>(r(1, 0)), r11 = static_cast<float>(r(1, 1)),
             r12 = static_cast<float>(r(1, 2));
  const auto r20 = static_cast<float>(r(2, 0)), r21 = static_cast<float>(r(2, 1)),
             r22 = static_cast<float>(r(2, 2));
  const auto cz = static_cast<float>(c.z());
  const int w = k_.width;

  cv::parallel_for_(cv::Range(0, k_.height), [&](const cv::Range& rows) {
    // A local copy of the level views: the float output writes cannot alias it.
    const SurfaceView view = ground;
    for (int v = rows.start; v < rows.end; ++v) {
      auto* dst = acc.ptr<float>(v);
      const size_t base = static_cast<size_t>(v) * static_cast<size_t>(w);
      const float* ray = rays_.data() + 3 * base;
      const float* ang = angular_.data() + base;
      for (int u = 0; u < w; ++u, ray += 3) {
        const float dx = r00 * ray[0] + r01 * ray[1] + r02 * ray[2];
        const float dy = r10 * ray[0] + r11 * ray[1] + r12 * ray[2];
        const float dz = r20 * ray[0] + r21 * ray[1] + r22 * ray[2];
        if (!(dz < -1e-4f)) {
          dst[u] += sky;
          continue;
        }
        const float inv_cos = -1.0f / dz;
        const float lambda = cz * inv_cos;  // range along the unit ray
        const float gx = lambda * dx;
        const float gy = lambda * dy;
        // Footprint: geometric mean of the two axes, range·angle and range·angle/cos.
        const float footprint_m = lambda * ang[u] * std::sqrt(inv_cos);
        const float value = view.shade(gx, gy, fast_log2(footprint_m));
        dst[u] += weight * value;
      }
    }
  });
}

void Renderer::render_box(const Iso3& T_world_cam, float weight, cv::Mat& acc) const {
  const Scene& scene = *scene_;
  const Mat3 r = T_world_cam.linear();
  const Vec3 c = T_world_cam.translation();
  const float sky = weight * sky_gray_;
  const Vec3& lo = scene.box_min();
  const Vec3& hi = scene.box_max();
  for (int a = 0; a < 3; ++a) {
    if (!(c[a] > lo[a] && c[a] < hi[a])) {  // outside the box: its faces are not what it sees
      acc += cv::Scalar(static_cast<double>(sky));
      return;
    }
  }
  // Face views are ~3 KiB each; built once per render, shared read-only by the row workers.
  std::vector<SurfaceView> faces;
  faces.reserve(6);
  for (int f = 0; f < 6; ++f) {
    const auto face = static_cast<Face>(f);
    faces.emplace_back(scene.face_texture(face), Scene::face_axes(face), c);
  }
  // Distances from the camera to the low / high face of each axis (positive inside).
  const std::array<float, 3> to_lo{static_cast<float>(lo.x() - c.x()),
                                   static_cast<float>(lo.y() - c.y()),
                                   static_cast<float>(lo.z() - c.z())};
  const std::array<float, 3> to_hi{static_cast<float>(hi.x() - c.x()),
                                   static_cast<float>(hi.y() - c.y()),
                                   static_cast<float>(hi.z() - c.z())};
  const bool ceiling = scene.has_ceiling();
  Eigen::Matrix3f rf = r.cast<float>();
  const int w = k_.width;

  cv::parallel_for_(cv::Range(0, k_.height), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      auto* dst = acc.ptr<float>(v);
      const size_t base = static_cast<size_t>(v) * static_cast<size_t>(w);
      const float* ray = rays_.data() + 3 * base;
      const float* ang = angular_.data() + base;
      for (int u = 0; u < w; ++u, ray += 3) {
        std::array<float, 3> d{};
        for (int i = 0; i < 3; ++i) {
          d[static_cast<size_t>(i)] = rf(i, 0) * ray[0] + rf(i, 1) * ray[1] + rf(i, 2) * ray[2];
        }
        // Nearest face: per axis the face the ray heads to, then the smallest distance.
        float best = std::numeric_limits<float>::infinity();
        int face = -1;
        for (size_t a = 0; a < 3; ++a) {
          const float da = d[a];
          if (da > 1e-7f) {
            const float t = to_hi[a] / da;
            if (t < best) {
              best = t;
              face = static_cast<int>(2 * a + 1);
            }
          } else if (da < -1e-7f) {
            const float t = to_lo[a] / da;
            if (t < best) {
              best = t;
              face = static_cast<int>(2 * a);
            }
          }
        }
        const auto fz = static_cast<int>(Face::kCeiling);
        if (face < 0 || (!ceiling && (face == fz || best * d[2] > to_hi[2]))) {
          dst[u] += sky;
          continue;
        }
        const SurfaceView& fv = faces[static_cast<size_t>(face)];
        const float cos_inc = std::abs(d[static_cast<size_t>(face / 2)]);
        // Footprint as on the ground: geometric mean of range·angle and range·angle/cos.
        const float footprint_m = best * ang[u] / std::sqrt(cos_inc);
        const float value =
            fv.shade(best * d[static_cast<size_t>(fv.axis_s)],
                     best * d[static_cast<size_t>(fv.axis_t)], fast_log2(footprint_m));
        dst[u] += weight * value;
      }
    }
  });
}

}  // namespace vn::sim
