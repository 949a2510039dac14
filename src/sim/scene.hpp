#pragma once
// What the simulated camera looks at: the infinite textured ground plane z = 0 alone, or the
// inside of an axis-aligned box (a room or a long corridor) whose floor is that ground and whose
// walls and ceiling carry their own procedural textures. A forward camera needs walls to see
// anything near; the rangefinder and the ground-flow helpers only ever use the floor z = 0.

#include <array>
#include <memory>
#include <optional>
#include <string>

#include "core/geometry.hpp"
#include "core/result.hpp"
#include "sim/texture.hpp"

namespace vn::sim {

/// The scene kinds: the ground plane only, a room, a corridor (both closed boxes).
enum class SceneKind { kGround, kRoom, kCorridor };

/// Geometry and textures of the world around the vehicle (all in the world frame, z up).
struct SceneOptions {
  std::string kind{"ground"};       ///< ground|room|corridor; ground keeps the old renderer
  double room_min_x_m{-6.0};        ///< room wall at x = min [m]; 6 m: a 5–7 m view from 0
  double room_max_x_m{6.0};         ///< room wall at x = max [m]
  double room_min_y_m{-6.0};        ///< room wall at y = min [m]
  double room_max_y_m{6.0};         ///< room wall at y = max [m]
  double room_height_m{5.0};        ///< room ceiling / wall top [m]
  double corridor_start_x_m{-5.0};  ///< corridor end wall behind the start [m]
  double corridor_length_m{80.0};   ///< corridor length along +x [m]
  double corridor_center_y_m{0.0};  ///< corridor centre line y [m]
  double corridor_width_m{3.0};     ///< wall-to-wall width [m]
  double corridor_height_m{2.5};    ///< ceiling / wall top [m]
  bool ceiling{true};               ///< closed top; false: walls end at the height, sky above
  uint64_t wall_texture_seed{31};   ///< wall i (and the ceiling) uses seed + i: no two alike
  double wall_detail_weight{0.6};   ///< fine-layer weight of the wall textures (close walls)
  double trajectory_margin_m{0.3};  ///< the body must stay this far inside every face [m]
};

/// Parses SceneOptions::kind; the error names the field.
Result<SceneKind> parse_scene_kind(const std::string& kind);

/// Checks every field (sizes positive, kind known); the message names the field ("scene.…").
Status validate(const SceneOptions& options, const char* prefix);

/// Box faces in a fixed order (index into Scene::face_texture).
enum class Face : int { kMinX = 0, kMaxX = 1, kMinY = 2, kMaxY = 3, kFloor = 4, kCeiling = 5 };

/// Where a ray first meets the scene.
struct SceneHit {
  Face face{Face::kFloor};     ///< face hit
  double range_m{0.0};         ///< distance along the unit ray [m]
  Vec3 p_world{Vec3::Zero()};  ///< hit point [m]
  Vec2 tex_m{Vec2::Zero()};    ///< texture coordinates on the face [m] (see face_axes)
  double cos_incidence{1.0};   ///< |ray · face normal|
};

/// The built scene: geometry plus one texture per face (floor = the ground texture).
class Scene {
 public:
  /// Builds the scene; the floor of every kind is `ground`. Validates the options.
  static Result<std::shared_ptr<const Scene>> create(const SceneOptions& options,
                                                     std::shared_ptr<const GroundTexture> ground);

  /// The kind this scene was built as.
  [[nodiscard]] SceneKind kind() const { return kind_; }
  /// Box corners (min.z = 0 is the floor); meaningless for kGround.
  [[nodiscard]] const Vec3& box_min() const { return min_; }
  [[nodiscard]] const Vec3& box_max() const { return max_; }
  /// True when the top is closed.
  [[nodiscard]] bool has_ceiling() const { return ceiling_; }
  /// Texture of a face (floor: the ground texture).
  [[nodiscard]] const GroundTexture& face_texture(Face face) const {
    return *textures_[static_cast<size_t>(face)];
  }
  /// The floor's texture (shared).
  [[nodiscard]] std::shared_ptr<const GroundTexture> ground() const {
    return textures_[static_cast<size_t>(Face::kFloor)];
  }
  /// World axes that are a face's texture (s, t) coordinates: x=const walls use (y, z), y=const
  /// walls (x, z), floor and ceiling (x, y).
  static std::array<int, 2> face_axes(Face face);

  /// Nearest intersection of the ray origin + λ·dir (dir unit, λ > 0) with the scene; nullopt
  /// when it sees the sky (or, for a box, the origin is not strictly inside it).
  [[nodiscard]] std::optional<SceneHit> intersect(const Vec3& origin, const Vec3& dir) const;
  /// Intensity of a face at texture coordinates [m] for a pixel footprint [m], exactly as the
  /// renderer shades it (coarse layer blended with the faded fine layer).
  [[nodiscard]] float shade(Face face, const Vec2& tex_m, double footprint_m) const;
  /// Empty when `p_world` is at least `margin_m` inside every face; else the error names the
  /// SceneOptions field of the face it crosses and where.
  [[nodiscard]] Status check_inside(const Vec3& p_world, double margin_m, double t_s) const;

 private:
  Scene() = default;
  SceneKind kind_{SceneKind::kGround};
  Vec3 min_{Vec3::Zero()};
  Vec3 max_{Vec3::Zero()};
  bool ceiling_{false};
  std::array<std::shared_ptr<const GroundTexture>, 6> textures_;
  std::array<std::string, 6> field_names_;
};

}  // namespace vn::sim
