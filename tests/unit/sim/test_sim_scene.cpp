// Scenes (room, corridor) for a forward camera, the forward mount, and the hover_square /
// corridor_run / corridor_dash trajectories of the VIO evaluation suite.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/time.hpp"
#include "sim/renderer.hpp"
#include "sim/simulator.hpp"

namespace vn::sim {
namespace {

uint64_t fnv1a(const cv::Mat& m) {
  uint64_t h = 1469598103934665603ULL;
  for (int r = 0; r < m.rows; ++r) {
    const auto* p = m.ptr<uint8_t>(r);
    for (int c = 0; c < m.cols; ++c) {
      h ^= p[c];
      h *= 1099511628211ULL;
    }
  }
  return h;
}

Iso3 body_at(const Vec3& p, double yaw_rad) {
  Iso3 t = Iso3::Identity();
  t.linear() = Eigen::AngleAxisd(yaw_rad, Vec3::UnitZ()).toRotationMatrix();
  t.translation() = p;
  return t;
}

// Unit ray of a pixel and its angular size, computed as the renderer documents it (sqrt of the
// solid angle spanned by half-pixel steps) but in double precision.
struct PixelRay {
  Vec3 dir;
  double angular;
};
PixelRay pixel_ray(const CameraModel& cam, double u, double v) {
  auto ray = [&](double uu, double vv) { return cam.unproject(Vec2(uu, vv))->normalized(); };
  const Vec3 du = ray(u + 0.5, v) - ray(u - 0.5, v);
  const Vec3 dv = ray(u, v + 0.5) - ray(u, v - 0.5);
  return {ray(u, v), std::sqrt(du.cross(dv).norm())};
}

// Procedural textures are cached only while someone holds them: keep the default wall and floor
// textures alive for the whole test binary so each test does not regenerate them.
const bool kTexturesHeld = [] {
  static std::vector<std::shared_ptr<const GroundTexture>> held;
  for (uint64_t i = 0; i < 6; ++i) {
    held.push_back(procedural_ground_texture(SceneOptions{}.wall_texture_seed + i, 0.6));
  }
  held.push_back(procedural_ground_texture(7, 0.6));
  return true;
}();

std::shared_ptr<const Scene> make_scene(const SceneOptions& so) {
  auto ground = load_ground_texture(TextureOptions{});
  EXPECT_TRUE(ground);
  auto scene = Scene::create(so, *ground);
  EXPECT_TRUE(scene) << scene.error().describe();
  return *scene;
}

TEST(SimScene, ForwardMountLooksAlongBodyX) {
  const Iso3 t = forward_T_body_cam();
  EXPECT_TRUE(t.linear().col(2).isApprox(Vec3::UnitX()));   // optical axis = nose
  EXPECT_TRUE(t.linear().col(0).isApprox(-Vec3::UnitY()));  // image right = body right
  EXPECT_TRUE(t.linear().col(1).isApprox(-Vec3::UnitZ()));  // image down = body down
  EXPECT_NEAR(t.linear().determinant(), 1.0, 1e-12);
  // A point 6 m ahead, 1 m left (body +y) and 0.5 m up appears left of and above the centre.
  const CameraModel cam{CameraIntrinsics{}};
  const auto px = cam.project(t.inverse() * Vec3(6.0, 1.0, 0.5));
  ASSERT_TRUE(px);
  EXPECT_LT(px->x(), 319.5);  // left of centre
  EXPECT_LT(px->y(), 239.5);  // above centre
}

// A wall point projected into the forward camera shows that wall's texture, looked up directly
// (coarse layer only: detail weight 0) at the point the pixel's ray meets the wall 6 m away.
TEST(SimScene, PixelOnAWallShowsTheWallTextureAtItsDepth) {
  SceneOptions so;
  so.kind = "room";
  so.wall_detail_weight = 0.0;
  const auto scene = make_scene(so);
  const CameraIntrinsics k;
  const CameraModel cam(k);
  const Renderer renderer(cam, scene, 200);
  const Iso3 T_world_cam = body_at(Vec3(0.3, -0.2, 1.5), 0.1) * forward_T_body_cam();
  cv::Mat img;
  renderer.render(T_world_cam, img);
  const MipTexture& tex = scene->face_texture(Face::kMaxX).coarse;
  ASSERT_EQ(scene->face_texture(Face::kMaxX).detail_weight, 0.0f);
  int checked = 0;
  double wrong_depth_diff = 0.0;
  for (double wy = -2.0; wy <= 2.0; wy += 0.25) {
    for (double wz = 0.5; wz <= 2.5; wz += 0.25) {
      const Vec3 p_wall(6.0, wy, wz);
      const auto px = cam.project(T_world_cam.inverse() * p_wall);
      ASSERT_TRUE(px);
      ASSERT_TRUE(cam.in_image(*px));
      const double u = std::round(px->x());
      const double v = std::round(px->y());
      const PixelRay pr = pixel_ray(cam, u, v);
      const Vec3 d = T_world_cam.linear() * pr.dir;
      const Vec3 c = T_world_cam.translation();
      const double lambda = (6.0 - c.x()) / d.x();
      const Vec3 hit = c + lambda * d;
      // Depth along the optical axis is the wall distance from the camera (within a pixel).
      EXPECT_NEAR((hit - p_wall).norm(), 0.0, 0.02);
      const double footprint = lambda * pr.angular / std::sqrt(std::abs(d.x()));
      const double lod = std::log2(footprint / tex.m_per_texel_x());
      const double s = hit.y() / tex.m_per_texel_x();
      const double t = hit.z() / tex.m_per_texel_y();
      auto wrap = [](double x, int n) { return static_cast<float>(x - std::floor(x / n) * n); };
      const float expected =
          tex.sample(wrap(s, tex.width()), wrap(t, tex.height()), static_cast<float>(lod));
      const float got = img.at<float>(static_cast<int>(v), static_cast<int>(u));
      EXPECT_NEAR(got, expected, 0.75) << "wall point y=" << wy << " z=" << wz;
      // The same pixel looked up as if the wall were at 7 m lands elsewhere on the texture.
      const double lambda7 = (7.0 - c.x()) / d.x();
      const Vec3 hit7 = c + lambda7 * d;
      wrong_depth_diff += static_cast<double>(
          std::abs(got - tex.sample(wrap(hit7.y() / tex.m_per_texel_x(), tex.width()),
                                    wrap(hit7.z() / tex.m_per_texel_y(), tex.height()),
                                    static_cast<float>(lod))));
      ++checked;
    }
  }
  EXPECT_EQ(checked, 17 * 9);
  EXPECT_GT(wrong_depth_diff / checked, 8.0);  // the check above can tell the depth apart
}

// Every pixel of a room and a corridor render equals the double-precision ray cast + shade of
// the scene (with the fine layers on), away from face edges where float rounding picks a face.
TEST(SimScene, RenderMatchesTheSceneRayCastOnEveryFace) {
  for (const char* kind : {"room", "corridor"}) {
    SceneOptions so;
    so.kind = kind;
    const auto scene = make_scene(so);
    const CameraIntrinsics k;
    const CameraModel cam(k);
    const Renderer renderer(cam, scene, 200);
    // Room: from the centre toward the (+x, +y) corner; corridor: down its length.
    const bool room = std::string(kind) == "room";
    const Iso3 T_world_cam = (room ? body_at(Vec3(0.0, 0.0, 2.5), 0.25 * std::numbers::pi)
                                   : body_at(Vec3(1.0, 0.4, 1.2), 0.05)) *
                             forward_T_body_cam();
    cv::Mat img;
    renderer.render(T_world_cam, img);
    std::array<int, 6> per_face{};
    int compared = 0;
    int mismatched = 0;
    for (int v = 2; v < k.height; v += 7) {
      for (int u = 3; u < k.width; u += 7) {
        const PixelRay pr = pixel_ray(cam, u, v);
        const Vec3 d = T_world_cam.linear() * pr.dir;
        const auto hit = scene->intersect(T_world_cam.translation(), d);
        ASSERT_TRUE(hit) << kind << " closed box: every ray hits a face";
        // Skip pixels within 2 footprints of another face (the edge can round either way).
        const double footprint = hit->range_m * pr.angular / std::sqrt(hit->cos_incidence);
        bool near_edge = false;
        for (int a = 0; a < 3; ++a) {
          if (a == static_cast<int>(hit->face) / 2) continue;
          near_edge = near_edge || hit->p_world[a] - scene->box_min()[a] < 2 * footprint ||
                      scene->box_max()[a] - hit->p_world[a] < 2 * footprint;
        }
        if (near_edge) continue;
        const float expected = scene->shade(hit->face, hit->tex_m, footprint);
        const float got = img.at<float>(v, u);
        ++compared;
        ++per_face[static_cast<size_t>(hit->face)];
        if (std::abs(got - expected) > 1.0f) ++mismatched;
      }
    }
    EXPECT_GT(compared, 4000) << kind;
    EXPECT_LE(mismatched, compared / 200) << kind;  // float vs double texel rounding only
    // The room view sees two walls, floor and ceiling; the corridor view both side walls, floor
    // and ceiling (its end wall 74 m away is a few samples).
    const auto faces = room ? std::array{Face::kMaxX, Face::kMaxY, Face::kFloor, Face::kCeiling}
                            : std::array{Face::kMinY, Face::kMaxY, Face::kFloor, Face::kCeiling};
    for (Face f : faces) {
      EXPECT_GT(per_face[static_cast<size_t>(f)], 20) << kind << " face " << static_cast<int>(f);
    }
  }
}

TEST(SimScene, CorridorCentrePixelSeesTheEndWallAndWallsHaveTheirOwnTextures) {
  SceneOptions so;
  so.kind = "corridor";
  const auto scene = make_scene(so);
  EXPECT_DOUBLE_EQ(scene->box_min().x(), -5.0);
  EXPECT_DOUBLE_EQ(scene->box_max().x(), 75.0);
  EXPECT_DOUBLE_EQ(scene->box_max().y() - scene->box_min().y(), 3.0);
  EXPECT_DOUBLE_EQ(scene->box_max().z(), 2.5);
  const auto hit = scene->intersect(Vec3(10.0, 0.0, 1.2), Vec3::UnitX());
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->face, Face::kMaxX);
  EXPECT_NEAR(hit->range_m, 65.0, 1e-9);
  const auto side = scene->intersect(Vec3(10.0, 0.0, 1.2), Vec3(0.6, 0.8, 0.0));
  ASSERT_TRUE(side);
  EXPECT_EQ(side->face, Face::kMaxY);
  EXPECT_NEAR(side->range_m, 1.5 / 0.8, 1e-9);
  EXPECT_NEAR(side->cos_incidence, 0.8, 1e-12);
  // Walls are textured independently of each other and of the floor.
  const cv::Mat& a = scene->face_texture(Face::kMinY).coarse.base();
  const cv::Mat& b = scene->face_texture(Face::kMaxY).coarse.base();
  const cv::Mat& g = scene->face_texture(Face::kFloor).coarse.base();
  EXPECT_GT(cv::norm(a, b, cv::NORM_L1) / static_cast<double>(a.total()), 10.0);
  EXPECT_GT(cv::norm(a, g, cv::NORM_L1) / static_cast<double>(a.total()), 10.0);
  // Without a ceiling, rays above the wall tops see the sky.
  so.ceiling = false;
  const auto open = make_scene(so);
  EXPECT_FALSE(open->intersect(Vec3(10.0, 0.0, 1.2), Vec3(0.0, 0.0, 1.0)));
  EXPECT_FALSE(open->intersect(Vec3(10.0, 0.0, 1.2), Vec3(0.0, 0.6, 0.8)));
  EXPECT_TRUE(open->intersect(Vec3(10.0, 0.0, 1.2), Vec3(0.0, 0.8, 0.6)));  // wall at z 2.3
}

// Hashes of the ground-only frames made by the renderer before scenes existed (commit dff6fe1,
// same options): scene = ground must not change a single byte.
TEST(SimScene, GroundSceneRendersBitIdenticalToTheGroundOnlyRenderer) {
  SimOptions o;
  o.duration_s = 5.0;
  o.trajectory = "figure8";
  ASSERT_EQ(o.scene.kind, "ground");
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim) << sim.error().describe();
  EXPECT_EQ(fnv1a(sim->render_clean(sim->frame_stamp_ns(0))), 0x17aca2fb3fa96007ULL);
  EXPECT_EQ(fnv1a(sim->render_clean(sim->frame_stamp_ns(17))), 0xe84464e086070ee4ULL);
  EXPECT_EQ(fnv1a(sim->render_clean(sim->frame_stamp_ns(60))), 0x057afda1e411896dULL);
  (void)sim->next_frame();
  EXPECT_EQ(fnv1a(sim->next_frame()->frame.gray), 0x9d8c2be196729e43ULL);  // with pixel noise
  o.render.motion_blur_samples = 4;
  o.render.exposure_s = 0.01;
  o.height_m = 4.0;
  o.seed = 5;
  auto blurred = Simulator::create(o);
  ASSERT_TRUE(blurred);
  (void)blurred->next_frame();
  EXPECT_EQ(fnv1a(blurred->next_frame()->frame.gray), 0xa221f592efee987fULL);
  // And the scene-taking constructor with a ground scene equals the ground-only one.
  const CameraModel cam{CameraIntrinsics{}};
  const auto ground = procedural_ground_texture(7, 0.6);
  auto scene = Scene::create(SceneOptions{}, ground);
  ASSERT_TRUE(scene);
  const Renderer plain(cam, ground, 200);
  const Renderer scened(cam, *scene, 200);
  cv::Mat a;
  cv::Mat b;
  const Iso3 pose = body_at(Vec3(0.4, 0.1, 2.0), 0.7) * default_T_body_cam();
  plain.render(pose, a);
  scened.render(pose, b);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
}

TEST(SimScene, TrajectoryMustStayInsideTheRoomOrCorridor) {
  SimOptions o;
  o.T_body_cam = forward_T_body_cam();
  o.trajectory = "hover_square";
  o.height_m = 3.0;
  o.speed_m_s = 2.0;
  o.duration_s = 200.0;
  o.scene.kind = "room";  // default room ±6 m: the square reaches x = −10 m
  auto sim = Simulator::create(o);
  ASSERT_FALSE(sim);
  EXPECT_NE(sim.error().message.find("scene.room_min_x_m"), std::string::npos)
      << sim.error().message;
  o.scene.room_min_x_m = -16.0;
  o.scene.room_min_y_m = -7.0;
  o.scene.room_max_y_m = 7.0;
  o.scene.room_height_m = 3.2;  // hover at 3 m with 0.3 m margin needs 3.3 m + jitter
  sim = Simulator::create(o);
  ASSERT_FALSE(sim);
  EXPECT_NE(sim.error().message.find("scene.room_height_m"), std::string::npos)
      << sim.error().message;
  o.scene.room_height_m = 5.0;
  sim = Simulator::create(o);
  ASSERT_TRUE(sim) << sim.error().describe();

  SimOptions c;
  c.T_body_cam = forward_T_body_cam();
  c.trajectory = "corridor_run";
  c.height_m = 1.3;
  c.speed_m_s = 1.5;
  c.duration_s = 200.0;
  c.scene.kind = "corridor";
  ASSERT_TRUE(Simulator::create(c)) << Simulator::create(c).error().describe();
  c.scene.corridor_length_m = 40.0;  // the run is 60 m
  auto short_corridor = Simulator::create(c);
  ASSERT_FALSE(short_corridor);
  EXPECT_NE(short_corridor.error().message.find("scene.corridor_length_m"), std::string::npos)
      << short_corridor.error().message;
  c.scene.corridor_length_m = 80.0;
  c.scene.corridor_width_m = 1.2;  // ±0.4 m weave + 0.3 m margin needs 1.4 m
  auto narrow = Simulator::create(c);
  ASSERT_FALSE(narrow);
  EXPECT_NE(narrow.error().message.find("scene.corridor_width_m"), std::string::npos)
      << narrow.error().message;
  c.scene.corridor_width_m = 3.0;
  c.scene.kind = "cave";
  auto bad = Simulator::create(c);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("scene.kind"), std::string::npos) << bad.error().message;
}

TEST(SimScene, ForwardCameraInTheRoomSeesTheFrontWallFiveToSevenMetresAway) {
  SimOptions o;
  o.T_body_cam = forward_T_body_cam();
  o.trajectory = "hover_square";
  o.height_m = 3.0;
  o.speed_m_s = 2.0;
  o.duration_s = 40.0;
  o.scene.kind = "room";
  o.scene.room_min_x_m = -16.0;
  o.scene.room_min_y_m = -7.0;
  o.scene.room_max_y_m = 7.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim) << sim.error().describe();
  const int64_t t_cam = sim->start_ns() + 30 * kNsPerSec;  // in the first hover
  const Iso3 T_world_cam = sim->T_world_cam_at(t_cam);
  const auto& scene_opt = sim->options().scene;
  auto scene = Scene::create(scene_opt, procedural_ground_texture(7, 0.6));
  ASSERT_TRUE(scene);
  const auto hit =
      (*scene)->intersect(T_world_cam.translation(), T_world_cam.linear() * Vec3::UnitZ());
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->face, Face::kMaxX);
  EXPECT_GE(hit->range_m, 5.0);
  EXPECT_LE(hit->range_m, 7.0);
  // The simulator's own scene (what it renders) is that room: the same ray meets it there.
  EXPECT_EQ(sim->scene().kind(), SceneKind::kRoom);
  const auto own_hit =
      sim->scene().intersect(T_world_cam.translation(), T_world_cam.linear() * Vec3::UnitZ());
  ASSERT_TRUE(own_hit);
  EXPECT_EQ(own_hit->face, Face::kMaxX);
  EXPECT_NEAR(own_hit->range_m, hit->range_m, 1e-12);
  // Every pixel sees a face (closed room, no sky) and the frame is textured.
  const CameraModel cam(sim->camera());
  for (int v = 0; v < 480; v += 12) {
    for (int u = 0; u < 640; u += 12) {
      const Vec3 d = T_world_cam.linear() * cam.unproject(Vec2(u, v))->normalized();
      ASSERT_TRUE((*scene)->intersect(T_world_cam.translation(), d)) << u << "," << v;
    }
  }
  const cv::Mat img = sim->render_clean(t_cam);
  cv::Mat mean;
  cv::Mat sd;
  cv::meanStdDev(img, mean, sd);
  EXPECT_GT(sd.at<double>(0), 25.0);
}

TrajectoryParams square_params(uint64_t seed) {
  TrajectoryParams p;
  p.height_m = 3.0;
  p.speed_m_s = 2.0;
  p.seed = seed;
  return p;
}

TEST(SimScene, HoverSquareTakesOffHoversWithJitterFliesTheSquareAndHovers) {
  const auto traj = make_builtin_trajectory("hover_square", square_params(3));
  ASSERT_TRUE(traj);
  const Trajectory& t = **traj;
  const double end = builtin_trajectory_end_s("hover_square", square_params(3));
  // Legs: 5 + 10 + 10 + 10 + 5 m at 2.1875·d/2 s each, 4 stops of 1 s.
  const double legs = 2.1875 * 40.0 / 2.0 + 4.0;
  EXPECT_NEAR(end, 8.0 + 60.0 + legs + 50.0, 1e-9);
  // At rest before the take-off.
  EXPECT_TRUE(t.pva(1.0).p.isApprox(Vec3(0, 0, 0.3)));
  EXPECT_LT(t.pva(1.0).v.norm(), 1e-12);
  // First hover (8..68 s): within ±2.5 cm of (0, 0, 3) and actually jittering by >= 1 cm.
  double max_dev = 0.0;
  for (double s = 8.0; s <= 68.0; s += 0.01) {
    const Vec3 dev = t.pva(s).p - Vec3(0, 0, 3.0);
    for (int a = 0; a < 3; ++a) max_dev = std::max(max_dev, std::abs(dev[a]));
    ASSERT_LE(dev.cwiseAbs().maxCoeff(), 0.025 + 1e-12) << "t " << s;
  }
  EXPECT_GT(max_dev, 0.01);
  // Corners of the square (reached at the end of each leg; jitter stays on).
  const std::array<Vec2, 5> corners{Vec2(0, 5), Vec2(-10, 5), Vec2(-10, -5), Vec2(0, -5),
                                    Vec2(0, 0)};
  double tc = 68.0;
  const std::array<double, 5> lengths{5, 10, 10, 10, 5};
  for (size_t i = 0; i < corners.size(); ++i) {
    tc += 2.1875 * lengths[i] / 2.0;
    EXPECT_LT((t.pva(tc).p.head<2>() - corners[i]).norm(), 0.036) << "corner " << i;
    tc += 1.0;
  }
  // Peak speed of the legs is the requested 2 m/s (plus the jitter's few cm/s).
  double peak = 0.0;
  for (double s = 68.0; s < end - 50.0; s += 0.01) peak = std::max(peak, t.pva(s).v.norm());
  EXPECT_NEAR(peak, 2.0, 0.1);
  // Final hover at (0, 0, 3).
  EXPECT_LT((t.pva(end - 1.0).p - Vec3(0, 0, 3.0)).norm(), 0.045);
  // Heading +x throughout (tilt only).
  for (double s = 0.0; s < end; s += 0.5) {
    ASSERT_NEAR(t.rotation(s).col(0).head<2>().normalized().y(), 0.0, 2e-3) << "t " << s;
  }
}

TEST(SimScene, HoverSquareIsSmoothAndSeededJitter) {
  const auto a = make_builtin_trajectory("hover_square", square_params(3));
  const auto b = make_builtin_trajectory("hover_square", square_params(3));
  const auto c = make_builtin_trajectory("hover_square", square_params(4));
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ((*a)->pva(30.0).p, (*b)->pva(30.0).p);
  EXPECT_GT(((*a)->pva(30.0).p - (*c)->pva(30.0).p).norm(), 1e-4);
  // v and a are the derivatives of p and v (central differences), across move joints too.
  constexpr double kH = 1e-4;
  for (double s = 0.5; s < 170.0; s += 0.37) {
    const Pva m = (*a)->pva(s - kH);
    const Pva p = (*a)->pva(s + kH);
    const Pva x = (*a)->pva(s);
    EXPECT_LT(((p.p - m.p) / (2 * kH) - x.v).norm(), 1e-6) << "t " << s;
    EXPECT_LT(((p.v - m.v) / (2 * kH) - x.a).norm(), 1e-5) << "t " << s;
  }
  // Angular rate is continuous (C3 profile: no jerk steps at the start of a leg).
  const double leg_start = 68.0;
  const Vec3 before = (*a)->omega_body(leg_start - 1e-3);
  const Vec3 after = (*a)->omega_body(leg_start + 1e-3);
  EXPECT_LT((after - before).norm(), 1e-3);
}

TEST(SimScene, CorridorRunRunsSixtyMetresAlongX) {
  TrajectoryParams p;
  p.height_m = 1.3;
  p.speed_m_s = 1.5;
  const auto traj = make_builtin_trajectory("corridor_run", p);
  ASSERT_TRUE(traj);
  const double end = builtin_trajectory_end_s("corridor_run", p);
  EXPECT_NEAR(end, 3.0 + 2.1875 * 60.0 / 1.5 + 2.0, 1e-9);
  EXPECT_TRUE((*traj)->pva(2.0).p.isApprox(Vec3(0, 0, 1.3)));
  EXPECT_NEAR((*traj)->pva(end).p.x(), 60.0, 1e-9);
  double peak = 0.0;
  double max_y = 0.0;
  for (double s = 0.0; s < end; s += 0.01) {
    const Pva x = (*traj)->pva(s);
    peak = std::max(peak, x.v.x());
    max_y = std::max(max_y, std::abs(x.p.y()));
    const Pva lo = (*traj)->pva(s - 1e-4);
    const Pva hi = (*traj)->pva(s + 1e-4);
    ASSERT_LT(((hi.v - lo.v) / 2e-4 - x.a).norm(), 1e-5) << "t " << s;
  }
  EXPECT_NEAR(peak, 1.5, 1e-3);
  EXPECT_NEAR(max_y, 0.4, 1e-3);
  EXPECT_FALSE(make_builtin_trajectory("corridor_run", TrajectoryParams{1.3, 0.0}));
}

TEST(SimScene, CorridorDashRunsTheSameSixtyMetresAtAMultirotorsAcceleration) {
  TrajectoryParams p;
  p.height_m = 1.3;
  p.speed_m_s = 1.5;
  const auto dash = make_builtin_trajectory("corridor_dash", p);
  const auto run = make_builtin_trajectory("corridor_run", p);
  ASSERT_TRUE(dash && run);
  const double ramp_s = 2.1875 * 1.5 / 1.0;
  const double end = builtin_trajectory_end_s("corridor_dash", p);
  EXPECT_NEAR(end, 3.0 + 60.0 / 1.5 + ramp_s + 2.0, 1e-9);
  EXPECT_TRUE((*dash)->pva(2.0).p.isApprox(Vec3(0, 0, 1.3)));
  EXPECT_NEAR((*dash)->pva(end).p.x(), 60.0, 1e-9);
  EXPECT_LT((*dash)->pva(end).v.norm(), 1e-12);
  double peak_v = 0.0;
  double peak_ax = 0.0;
  for (double s = 0.0; s < end; s += 0.01) {
    const Pva x = (*dash)->pva(s);
    peak_v = std::max(peak_v, x.v.x());
    peak_ax = std::max(peak_ax, std::abs(x.a.x()));
    // The same weave at the same distance run, and p, v, a derivatives of each other through
    // the ramp/cruise joints.
    const Pva lo = (*dash)->pva(s - 1e-4);
    const Pva hi = (*dash)->pva(s + 1e-4);
    ASSERT_LT(((hi.p - lo.p) / 2e-4 - x.v).norm(), 1e-6) << "t " << s;
    ASSERT_LT(((hi.v - lo.v) / 2e-4 - x.a).norm(), 1e-5) << "t " << s;
  }
  EXPECT_NEAR(peak_v, 1.5, 1e-6);
  EXPECT_NEAR(peak_ax, 1.0, 2e-3);
  // corridor_run reaches the same point of the weave at the same x.
  const Vec3 p_dash = (*dash)->pva(20.0).p;
  for (double s = 3.0; s < 100.0; s += 0.001) {
    const Vec3 p_run = (*run)->pva(s).p;
    if (p_run.x() >= p_dash.x()) {
      EXPECT_NEAR(p_run.y(), p_dash.y(), 2e-3);
      EXPECT_NEAR(p_run.z(), p_dash.z(), 2e-3);
      break;
    }
  }
}

}  // namespace
}  // namespace vn::sim
