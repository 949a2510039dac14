// Scene geometry (axis-aligned box around the flight) and its per-face textures (pure: no files).
#include "sim/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace vn::sim {
namespace {

Status positive(const char* prefix, const char* field, double value, double lo, double hi) {
  if (!(std::isfinite(value) && value >= lo && value <= hi)) {
    return fail(ErrorCode::kOutOfRange, "{}.{}: must be in [{}, {}] m, got {}", prefix, field, lo,
                hi, value);
  }
  return ok();
}

}  // namespace

Result<SceneKind> parse_scene_kind(const std::string& kind) {
  if (kind == "ground") return SceneKind::kGround;
  if (kind == "room") return SceneKind::kRoom;
  if (kind == "corridor") return SceneKind::kCorridor;
  return fail(ErrorCode::kInvalidArgument, "scene.kind: unknown '{}' (ground|room|corridor)", kind);
}

Status validate(const SceneOptions& o, const char* prefix) {
  auto kind = parse_scene_kind(o.kind);
  if (!kind)
    return fail(kind.error().code, "{}.kind: unknown '{}' (ground|room|corridor)", prefix, o.kind);
  constexpr double kBig = 10000.0;
  for (const auto& [name, v] :
       {std::pair{"room_min_x_m", o.room_min_x_m}, std::pair{"room_max_x_m", o.room_max_x_m},
        std::pair{"room_min_y_m", o.room_min_y_m}, std::pair{"room_max_y_m", o.room_max_y_m},
        std::pair{"corridor_start_x_m", o.corridor_start_x_m},
        std::pair{"corridor_center_y_m", o.corridor_center_y_m}}) {
    if (auto s = positive(prefix, name, v, -kBig, kBig); !s) return s;
  }
  if (!(o.room_max_x_m - o.room_min_x_m >= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.room_max_x_m: must be >= room_min_x_m + 1 m, got {}",
                prefix, o.room_max_x_m);
  }
  if (!(o.room_max_y_m - o.room_min_y_m >= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.room_max_y_m: must be >= room_min_y_m + 1 m, got {}",
                prefix, o.room_max_y_m);
  }
  if (auto s = positive(prefix, "room_height_m", o.room_height_m, 1.0, 100.0); !s) return s;
  if (auto s = positive(prefix, "corridor_length_m", o.corridor_length_m, 1.0, kBig); !s) return s;
  if (auto s = positive(prefix, "corridor_width_m", o.corridor_width_m, 1.0, 100.0); !s) return s;
  if (auto s = positive(prefix, "corridor_height_m", o.corridor_height_m, 1.0, 100.0); !s) return s;
  if (auto s = positive(prefix, "trajectory_margin_m", o.trajectory_margin_m, 0.0, 10.0); !s) {
    return s;
  }
  if (!(o.wall_detail_weight >= 0.0 && o.wall_detail_weight <= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.wall_detail_weight: must be in [0, 1], got {}", prefix,
                o.wall_detail_weight);
  }
  return ok();
}

std::array<int, 2> Scene::face_axes(Face face) {
  switch (face) {
    case Face::kMinX:
    case Face::kMaxX:
      return {1, 2};
    case Face::kMinY:
    case Face::kMaxY:
      return {0, 2};
    case Face::kFloor:
    case Face::kCeiling:
      break;
  }
  return {0, 1};
}

Result<std::shared_ptr<const Scene>> Scene::create(const SceneOptions& o,
                                                   std::shared_ptr<const GroundTexture> ground) {
  if (auto s = validate(o, "scene"); !s) return tl::unexpected(s.error());
  if (!ground) return fail(ErrorCode::kInvalidArgument, "scene: no ground texture");
  auto scene = std::shared_ptr<Scene>(new Scene());
  scene->kind_ = *parse_scene_kind(o.kind);
  scene->textures_[static_cast<size_t>(Face::kFloor)] = ground;
  if (scene->kind_ == SceneKind::kGround) return std::shared_ptr<const Scene>(scene);
  if (scene->kind_ == SceneKind::kRoom) {
    scene->min_ = Vec3(o.room_min_x_m, o.room_min_y_m, 0.0);
    scene->max_ = Vec3(o.room_max_x_m, o.room_max_y_m, o.room_height_m);
    scene->field_names_ = {"scene.room_min_x_m", "scene.room_max_x_m", "scene.room_min_y_m",
                           "scene.room_max_y_m", "height_m",           "scene.room_height_m"};
  } else {
    const double half = 0.5 * o.corridor_width_m;
    scene->min_ = Vec3(o.corridor_start_x_m, o.corridor_center_y_m - half, 0.0);
    scene->max_ = Vec3(o.corridor_start_x_m + o.corridor_length_m, o.corridor_center_y_m + half,
                       o.corridor_height_m);
    scene->field_names_ = {"scene.corridor_start_x_m",
                           "scene.corridor_length_m",
                           "scene.corridor_width_m",
                           "scene.corridor_width_m",
                           "height_m",
                           "scene.corridor_height_m"};
  }
  scene->ceiling_ = o.ceiling;
  for (size_t i = 0; i < 6; ++i) {
    if (i == static_cast<size_t>(Face::kFloor)) continue;
    scene->textures_[i] = procedural_ground_texture(o.wall_texture_seed + i, o.wall_detail_weight);
  }
  return std::shared_ptr<const Scene>(scene);
}

std::optional<SceneHit> Scene::intersect(const Vec3& origin, const Vec3& dir) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  SceneHit hit;
  if (kind_ == SceneKind::kGround) {
    if (!(origin.z() > 1e-6) || !(dir.z() < -1e-4)) return std::nullopt;
    hit.face = Face::kFloor;
    hit.range_m = -origin.z() / dir.z();
  } else {
    for (int a = 0; a < 3; ++a) {
      if (!(origin[a] > min_[a] && origin[a] < max_[a])) return std::nullopt;
    }
    double best = kInf;
    for (int a = 0; a < 3; ++a) {
      double t = kInf;
      Face f = Face::kFloor;
      if (dir[a] > 0.0) {
        t = (max_[a] - origin[a]) / dir[a];
        f = static_cast<Face>(2 * a + 1);
      } else if (dir[a] < 0.0) {
        t = (min_[a] - origin[a]) / dir[a];
        f = static_cast<Face>(2 * a);
      }
      if (t < best) {
        best = t;
        hit.face = f;
      }
    }
    if (!std::isfinite(best)) return std::nullopt;
    hit.range_m = best;
    if (!ceiling_ && hit.face == Face::kCeiling) return std::nullopt;
  }
  hit.p_world = origin + hit.range_m * dir;
  if (!ceiling_ && kind_ != SceneKind::kGround && hit.p_world.z() > max_.z()) return std::nullopt;
  const auto axes = face_axes(hit.face);
  hit.tex_m = Vec2(hit.p_world[axes[0]], hit.p_world[axes[1]]);
  const int normal_axis = static_cast<int>(hit.face) / 2;
  hit.cos_incidence = std::abs(dir[normal_axis]);
  return hit;
}

float Scene::shade(Face face, const Vec2& tex_m, double footprint_m) const {
  const GroundTexture& g = face_texture(face);
  const MipTexture& coarse = g.coarse;
  const MipTexture& detail = g.detail;
  const auto log_fp = static_cast<float>(std::log2(footprint_m));
  const float clod =
      log_fp + static_cast<float>(
                   std::log2(1.0 / std::sqrt(coarse.m_per_texel_x() * coarse.m_per_texel_y())));
  auto wrap = [](double texel, int size) {
    return static_cast<float>(texel - std::floor(texel / size) * size);
  };
  float value = coarse.sample(wrap(tex_m.x() / coarse.m_per_texel_x(), coarse.width()),
                              wrap(tex_m.y() / coarse.m_per_texel_y(), coarse.height()), clod);
  if (g.detail_weight > 0.0f && detail.level_count() > 0) {
    const float dlod =
        log_fp + static_cast<float>(
                     std::log2(1.0 / std::sqrt(detail.m_per_texel_x() * detail.m_per_texel_y())));
    const float fade =
        std::clamp((kDetailFadeEnd - dlod) / (kDetailFadeEnd - kDetailFadeStart), 0.0f, 1.0f);
    if (fade > 0.0f) {
      const float d =
          detail.sample(wrap(tex_m.x() / detail.m_per_texel_x(), detail.width()),
                        wrap(tex_m.y() / detail.m_per_texel_y(), detail.height()), dlod);
      value += g.detail_weight * fade * (d - value);
    }
  }
  return value;
}

Status Scene::check_inside(const Vec3& p, double margin_m, double t_s) const {
  if (kind_ == SceneKind::kGround) return ok();
  static constexpr std::array<const char*, 3> kAxis{"x", "y", "z"};
  // Face 2a (low) / 2a + 1 (high) of axis a, at `bound`.
  auto crossed = [&](int a, int face, double bound) {
    return fail(ErrorCode::kOutOfRange,
                "{}: the trajectory reaches {} = {:.2f} m at t = {:.1f} s, within {} m of (or "
                "past) the face at {:.2f} m",
                field_names_[static_cast<size_t>(face)], kAxis[static_cast<size_t>(a)], p[a], t_s,
                margin_m, bound);
  };
  for (int a = 0; a < 3; ++a) {
    if (a == 2 && !ceiling_) {
      // Open top: only the floor bounds the body (walls above the top are sky).
    } else if (!(p[a] <= max_[a] - margin_m)) {
      return crossed(a, 2 * a + 1, max_[a]);
    }
    if (a < 2 && !(p[a] >= min_[a] + margin_m)) return crossed(a, 2 * a, min_[a]);
  }
  return ok();
}

}  // namespace vn::sim
