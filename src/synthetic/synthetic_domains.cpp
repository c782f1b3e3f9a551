#include "adaptive_mvs/synthetic/synthetic_domains.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/synthetic/camera_paths.h"
#include "adaptive_mvs/synthetic/photo_textures.h"

namespace adaptive_mvs {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Linear RGB from hue (degrees), saturation and value.
Eigen::Vector3f Hsv(double h, double s, double v) {
  h = std::fmod(std::fmod(h, 360.0) + 360.0, 360.0) / 60.0;
  const double c = v * s, x = c * (1 - std::abs(std::fmod(h, 2.0) - 1)), m = v - c;
  double r = 0, g = 0, b = 0;
  if (h < 1) {
    r = c, g = x;
  } else if (h < 2) {
    r = x, g = c;
  } else if (h < 3) {
    g = c, b = x;
  } else if (h < 4) {
    g = x, b = c;
  } else if (h < 5) {
    r = x, b = c;
  } else {
    r = c, b = x;
  }
  return Eigen::Vector3f(r + m, g + m, b + m);
}

Eigen::Vector3f Mix3(const Eigen::Vector3f& a, const Eigen::Vector3f& b, double t) {
  return a * static_cast<float>(1 - t) + b * static_cast<float>(t);
}

Eigen::Isometry3d Pose(const Eigen::Vector3d& t, double yaw_rad = 0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = t;
  return T;
}

uint32_t TextureSeed(Rng& rng) { return static_cast<uint32_t>(rng.Next() >> 32); }

Texture MakeTexture(TextureKind kind, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                    double scale, Rng& rng) {
  Texture t;
  t.kind = kind;
  t.color_a = a;
  t.color_b = b;
  t.scale = scale;
  t.seed = TextureSeed(rng);
  return t;
}

// Busy, colourful, fine-scale textures: the object-centric case (DTU-like).
Texture ObjectTexture(Rng& rng) {
  const double hue = rng.Uniform(0, 360);
  const Eigen::Vector3f a = Hsv(hue, rng.Uniform(0.4, 0.9), rng.Uniform(0.6, 0.95));
  const Eigen::Vector3f b =
      Hsv(hue + rng.Uniform(90, 270), rng.Uniform(0.3, 0.9), rng.Uniform(0.1, 0.45));
  const int pick = rng.UniformInt(0, 4);
  Texture t;
  switch (pick) {
    case 0:
      t = MakeTexture(TextureKind::kGradientNoise, a, b, rng.Uniform(0.015, 0.04), rng);
      t.octaves = 5;
      t.roughness = 0.6;
      break;
    case 1:
      t = MakeTexture(TextureKind::kMarble, a, b, rng.Uniform(0.03, 0.08), rng);
      break;
    case 2:
      t = MakeTexture(TextureKind::kStripes, a, b, rng.Uniform(0.015, 0.04), rng);
      t.axis = Eigen::Vector3d(rng.Normal(), rng.Normal(), rng.Normal()).normalized();
      t.detail = 0.25;
      break;
    case 3:
      t = MakeTexture(TextureKind::kChecker, a, b, rng.Uniform(0.02, 0.05), rng);
      t.detail = 0.25;
      break;
    default:
      t = MakeTexture(TextureKind::kValueNoise, a, b, rng.Uniform(0.01, 0.03), rng);
      t.octaves = 5;
      break;
  }
  return t;
}

struct Footprint {
  Eigen::Vector2d center;
  double radius;
};

bool Overlaps(const std::vector<Footprint>& taken, const Footprint& f, double gap) {
  for (const Footprint& o : taken) {
    if ((o.center - f.center).norm() < o.radius + f.radius + gap) return true;
  }
  return false;
}

double SequenceFrames(const SyntheticSequenceRequest& r) {
  return static_cast<double>(r.num_views - 1) * r.frame_stride + 1;
}

// Keeps every k-th pose of a 30 Hz path as the views, with their neighbouring frames (the
// shutter interval of motion blur).
void KeepEveryKth(const std::vector<Eigen::Isometry3d>& poses, int k, SyntheticSequence* s) {
  s->T_world_cam.clear();
  s->T_world_cam_prev.clear();
  s->T_world_cam_next.clear();
  for (size_t i = 0; i < poses.size(); i += k) {
    s->T_world_cam.push_back(poses[i]);
    // At the ends of the path the neighbour on the missing side mirrors the other one.
    const Eigen::Isometry3d& next = i + 1 < poses.size() ? poses[i + 1] : poses[i];
    const Eigen::Isometry3d& prev = i > 0 ? poses[i - 1] : poses[i];
    s->T_world_cam_prev.push_back(i > 0 ? prev : poses[i] * next.inverse() * poses[i]);
    s->T_world_cam_next.push_back(i + 1 < poses.size() ? next
                                                       : poses[i] * prev.inverse() * poses[i]);
  }
}

RenderOptions BaseOptions(const SyntheticSequenceRequest& r) {
  RenderOptions o;
  o.supersampling = r.supersampling;
  return o;
}

// --------------------------------------------------------------------------------------------
void BuildObjectTurntable(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  // The table / ground: large, textured, fills the lower part of the low views.
  const double hue = rng.Uniform(15, 45);
  Texture table;
  switch (rng.UniformInt(0, 2)) {
    case 0:
      table = MakeTexture(TextureKind::kChecker, Hsv(hue, 0.35, 0.75), Hsv(hue, 0.5, 0.35),
                          rng.Uniform(0.06, 0.12), rng);
      table.detail = 0.3;
      break;
    case 1:
      table = MakeTexture(TextureKind::kMarble, Hsv(hue, 0.45, 0.7), Hsv(hue + 10, 0.6, 0.3),
                          rng.Uniform(0.1, 0.25), rng);
      table.axis = Eigen::Vector3d(1, 0.2, 0).normalized();
      table.detail = 0.2;
      break;
    default:
      table = MakeTexture(TextureKind::kGradientNoise, Hsv(hue, 0.3, 0.8), Hsv(hue, 0.6, 0.25),
                          rng.Uniform(0.04, 0.1), rng);
      table.octaves = 5;
      break;
  }
  scene.primitives.push_back(MakeQuad(Eigen::Isometry3d::Identity(), 1.5, 1.5, table, "table"));

  const int num_objects = rng.UniformInt(6, 10);
  std::vector<Footprint> taken;
  for (int i = 0; i < num_objects * 20 && static_cast<int>(taken.size()) < num_objects; ++i) {
    const int kind = rng.UniformInt(0, 2);
    const double size = rng.Uniform(0.05, 0.14);
    const double reach = taken.empty() ? 0.05 : 0.36;
    const double ang = rng.Uniform(0, 2 * M_PI), rad = reach * std::sqrt(rng.Uniform());
    const Eigen::Vector2d c(rad * std::cos(ang), rad * std::sin(ang));
    Footprint f{c, kind == 1 ? size * 1.42 : size};
    if (Overlaps(taken, f, 0.02)) continue;
    taken.push_back(f);
    const Texture tex = ObjectTexture(rng);
    const std::string name = "object" + std::to_string(taken.size());
    if (kind == 0) {
      scene.primitives.push_back(MakeSphere({c.x(), c.y(), size}, size, tex, name));
    } else if (kind == 1) {
      const double hz = rng.Uniform(0.4, 1.6) * size;
      scene.primitives.push_back(MakeBox(Pose({c.x(), c.y(), hz}, rng.Uniform(0, M_PI)),
                                         {size, size * rng.Uniform(0.5, 1.0), hz}, tex, name));
      if (rng.Bernoulli(0.35)) {  // something stacked on top
        const double rs = rng.Uniform(0.4, 0.8) * size;
        scene.primitives.push_back(
            MakeSphere({c.x(), c.y(), 2 * hz + rs}, rs, ObjectTexture(rng), name + "_top"));
      }
    } else {
      const double hh = rng.Uniform(0.6, 2.0) * size;
      scene.primitives.push_back(
          MakeCylinder(Pose({c.x(), c.y(), hh}), size * rng.Uniform(0.5, 1.0), hh, tex, name));
    }
  }

  const double sun_az = rng.Uniform(0, 2 * M_PI), sun_el = rng.Uniform(40, 70) * kDegToRad;
  DirectionalLight key;
  key.direction_to_light = {std::cos(sun_el) * std::cos(sun_az),
                            std::cos(sun_el) * std::sin(sun_az), std::sin(sun_el)};
  key.radiance = Eigen::Vector3f(1.0f, 0.97f, 0.9f) * static_cast<float>(rng.Uniform(0.8, 1.1));
  scene.directional_lights.push_back(key);
  DirectionalLight fill;
  fill.direction_to_light = {-key.direction_to_light.x(), -key.direction_to_light.y(), 0.6};
  fill.radiance = Eigen::Vector3f(0.25f, 0.27f, 0.3f);
  fill.casts_shadows = false;
  scene.directional_lights.push_back(fill);
  scene.ambient = Eigen::Vector3f::Constant(static_cast<float>(rng.Uniform(0.15, 0.25)));
  scene.background = Eigen::Vector3f(0.02f, 0.02f, 0.025f);

  s->camera = PinholeCamera(1.1 * r.width, 1.1 * r.width, (r.width - 1) / 2.0, (r.height - 1) / 2.0,
                            r.width, r.height);
  OrbitPathConfig orbit;
  orbit.center = {0, 0, 0.08};
  orbit.radius = rng.Uniform(1.0, 1.3);
  orbit.elevations_deg = {20, 32, 44, 56};
  orbit.azimuth_start_deg = rng.Uniform(0, 360);
  orbit.azimuth_span_deg = 220;
  orbit.num_views = r.num_views;
  s->T_world_cam = OrbitPath(orbit);
  RenderOptions o = BaseOptions(r);
  o.noise_sigma = 0.004;
  s->render_options.assign(s->T_world_cam.size(), o);
}

// --------------------------------------------------------------------------------------------
// Furniture against the walls of a room with half extents (hx, hy) centred at the origin:
// boxes whose back touches a wall, kept apart by footprints.
void AddWallFurniture(Rng& rng, double hx, double hy, int count, double max_depth,
                      double max_height, const std::function<Texture(Rng&)>& texture,
                      std::vector<Footprint>* taken, Scene* scene) {
  int added = 0;
  for (int attempt = 0; attempt < count * 30 && added < count; ++attempt) {
    const int wall = rng.UniformInt(0, 3);  // -x, +x, -y, +y
    const double width = rng.Uniform(0.4, 1.4), depth = rng.Uniform(0.25, max_depth);
    const double height = rng.Uniform(0.4, max_height);
    const bool along_y = wall < 2;  // the box runs along the wall
    const double wall_len = along_y ? hy : hx;
    const double along = rng.Uniform(-wall_len + width / 2, wall_len - width / 2);
    const double sign = (wall % 2 == 0) ? -1 : 1;
    Eigen::Vector2d c;
    Eigen::Vector3d half;
    if (along_y) {
      c = {sign * (hx - depth / 2 - 0.01), along};
      half = {depth / 2, width / 2, height / 2};
    } else {
      c = {along, sign * (hy - depth / 2 - 0.01)};
      half = {width / 2, depth / 2, height / 2};
    }
    const Footprint f{c, std::hypot(half.x(), half.y())};
    if (Overlaps(*taken, f, 0.02)) continue;
    taken->push_back(f);
    scene->primitives.push_back(MakeBox(Pose({c.x(), c.y(), half.z()}), half, texture(rng),
                                        "furniture" + std::to_string(++added)));
  }
}

Texture FurnitureTexture(Rng& rng) {
  const double hue = rng.Uniform(0, 360);
  const int pick = rng.UniformInt(0, 3);
  Texture t;
  if (pick == 0) {  // wood-like: stretched marble in brown
    t = MakeTexture(TextureKind::kMarble, Hsv(25 + rng.Uniform(-10, 10), 0.55, 0.6),
                    Hsv(20, 0.7, 0.25), rng.Uniform(0.04, 0.1), rng);
    t.axis = Eigen::Vector3d(0, 0, 1);
    t.detail = 0.2;
  } else if (pick == 1) {
    t = MakeTexture(TextureKind::kGradientNoise, Hsv(hue, 0.5, 0.75), Hsv(hue + 40, 0.6, 0.3),
                    rng.Uniform(0.03, 0.08), rng);
  } else if (pick == 2) {
    t = MakeTexture(TextureKind::kChecker, Hsv(hue, 0.4, 0.8), Hsv(hue, 0.5, 0.35),
                    rng.Uniform(0.05, 0.12), rng);
    t.detail = 0.3;
  } else {
    t = MakeTexture(TextureKind::kStripes, Hsv(hue, 0.6, 0.7), Hsv(hue + 180, 0.4, 0.4),
                    rng.Uniform(0.04, 0.1), rng);
    t.axis = Eigen::Vector3d(0, 0, 1);
    t.detail = 0.3;
  }
  return t;
}

void BuildIndoorRoom(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const double hx = rng.Uniform(2.0, 3.0), hy = rng.Uniform(1.7, 2.4);
  const double height = rng.Uniform(2.5, 3.0);

  const double wall_hue = rng.Uniform(0, 360);
  auto wall_texture = [&]() {
    switch (rng.UniformInt(0, 3)) {
      case 0: {
        Texture t = MakeTexture(TextureKind::kBricks, Hsv(rng.Uniform(5, 25), 0.6, 0.6),
                                Eigen::Vector3f(0.75f, 0.73f, 0.7f), rng.Uniform(0.22, 0.3), rng);
        t.cell_variation = 0.2;
        return t;
      }
      case 1: {
        Texture t = MakeTexture(TextureKind::kValueNoise, Hsv(wall_hue, 0.25, 0.85),
                                Hsv(wall_hue, 0.45, 0.4), rng.Uniform(0.1, 0.3), rng);
        t.octaves = 6;
        t.roughness = 0.65;
        return t;
      }
      case 2: {
        Texture t = MakeTexture(TextureKind::kStripes, Hsv(wall_hue, 0.3, 0.85),
                                Hsv(wall_hue + 30, 0.5, 0.5), rng.Uniform(0.08, 0.2), rng);
        t.axis = Eigen::Vector3d(1, 1, 0).normalized();  // vertical stripes on every wall
        t.detail = 0.3;
        return t;
      }
      default: {
        Texture t = MakeTexture(TextureKind::kGradientNoise, Hsv(wall_hue, 0.2, 0.9),
                                Hsv(wall_hue + 60, 0.4, 0.45), rng.Uniform(0.15, 0.35), rng);
        t.octaves = 6;
        return t;
      }
    }
  };
  std::vector<Texture> faces;
  for (int i = 0; i < 4; ++i) faces.push_back(wall_texture());
  Texture floor = MakeTexture(TextureKind::kChecker, Hsv(rng.Uniform(0, 60), 0.2, 0.75),
                              Hsv(rng.Uniform(0, 60), 0.3, 0.3), rng.Uniform(0.25, 0.5), rng);
  floor.detail = 0.35;
  Texture ceiling = MakeTexture(TextureKind::kValueNoise, Eigen::Vector3f(0.85f, 0.85f, 0.82f),
                                Eigen::Vector3f(0.55f, 0.55f, 0.52f), 0.2, rng);
  faces.push_back(floor);
  faces.push_back(ceiling);
  scene.primitives.push_back(
      MakeRoom(Pose({0, 0, height / 2}), {hx, hy, height / 2}, faces, "room"));

  std::vector<Footprint> taken;
  // A table in the middle, below the camera height, with a few things on it.
  const Eigen::Vector2d table_c(rng.Uniform(-0.4, 0.4), rng.Uniform(-0.3, 0.3));
  const double table_h = rng.Uniform(0.72, 0.78), tx = rng.Uniform(0.4, 0.7),
               ty = rng.Uniform(0.3, 0.45), table_yaw = rng.Uniform(-0.3, 0.3);
  const Texture table_tex = FurnitureTexture(rng);
  scene.primitives.push_back(MakeBox(Pose({table_c.x(), table_c.y(), table_h - 0.02}, table_yaw),
                                     {tx, ty, 0.02}, table_tex, "table_top"));
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d corner((k & 1 ? 1 : -1) * (tx - 0.06), (k & 2 ? 1 : -1) * (ty - 0.06));
    const Eigen::Vector2d leg = table_c + Eigen::Rotation2Dd(table_yaw) * corner;
    scene.primitives.push_back(MakeCylinder(Pose({leg.x(), leg.y(), (table_h - 0.04) / 2}), 0.03,
                                            (table_h - 0.04) / 2, table_tex, "table_leg"));
  }
  for (int k = 0, n = rng.UniformInt(1, 3); k < n; ++k) {
    const Eigen::Vector2d p = table_c + Eigen::Rotation2Dd(table_yaw) *
                                            Eigen::Vector2d(rng.Uniform(-tx + 0.15, tx - 0.15),
                                                            rng.Uniform(-ty + 0.12, ty - 0.12));
    const double size = rng.Uniform(0.05, 0.1);
    if (rng.Bernoulli(0.5)) {
      scene.primitives.push_back(
          MakeSphere({p.x(), p.y(), table_h + size}, size, ObjectTexture(rng), "ball"));
    } else {
      scene.primitives.push_back(MakeBox(Pose({p.x(), p.y(), table_h + size}, rng.Uniform(0, 3)),
                                         {size, size * 0.7, size}, ObjectTexture(rng), "thing"));
    }
  }
  AddWallFurniture(rng, hx, hy, rng.UniformInt(5, 8), 0.6, 2.0, FurnitureTexture, &taken, &scene);
  // A floor lamp or bin near a corner.
  const Eigen::Vector2d corner((rng.Bernoulli(0.5) ? 1 : -1) * (hx - 0.35),
                               (rng.Bernoulli(0.5) ? 1 : -1) * (hy - 0.35));
  if (!Overlaps(taken, {corner, 0.2}, 0.02)) {
    const double hh = rng.Uniform(0.2, 0.8);
    scene.primitives.push_back(MakeCylinder(Pose({corner.x(), corner.y(), hh}),
                                            rng.Uniform(0.1, 0.2), hh, FurnitureTexture(rng),
                                            "cylinder"));
  }

  PointLight lamp;
  lamp.position = {rng.Uniform(-0.5, 0.5), rng.Uniform(-0.5, 0.5), height - 0.3};
  lamp.intensity = Eigen::Vector3f(1.0f, 0.92f, 0.8f) * static_cast<float>(rng.Uniform(2.5, 3.5));
  scene.point_lights.push_back(lamp);
  DirectionalLight window;  // daylight through a window: soft, no shadows
  window.direction_to_light = {rng.Normal(), rng.Normal(), 0.8};
  window.radiance = Eigen::Vector3f(0.25f, 0.28f, 0.32f);
  window.casts_shadows = false;
  scene.directional_lights.push_back(window);
  scene.ambient = Eigen::Vector3f(0.22f, 0.22f, 0.24f);
  scene.background = Eigen::Vector3f::Zero();

  s->camera = PinholeCamera(0.82 * r.width, 0.82 * r.width, (r.width - 1) / 2.0,
                            (r.height - 1) / 2.0, r.width, r.height);
  HandheldPathConfig path;
  path.region_min = {-hx + 1.1, -hy + 1.1, 1.35};
  path.region_max = {hx - 1.1, hy - 1.1, 1.65};
  path.gaze_min = {-hx + 0.05, -hy + 0.05, 0.3};
  path.gaze_max = {hx - 0.05, hy - 0.05, 2.0};
  path.num_frames = static_cast<int>(SequenceFrames(r));
  path.seed = rng.Next();
  if (r.realism) path.stop_share = 0.25;
  KeepEveryKth(HandheldPath(path), r.frame_stride, s);
  RenderOptions o = BaseOptions(r);
  o.noise_sigma = 0.006;
  o.shot_noise = 0.008;
  s->render_options.assign(s->T_world_cam.size(), o);
}

// --------------------------------------------------------------------------------------------
void BuildOutdoorFacades(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  // The street is short enough that no surface lies beyond 65 m, the 16-bit millimetre limit
  // of the RGB-D layout, from anywhere on the robot's route.
  const double x_begin = -32, x_end = 32;
  const double road_half = 4.0, walk_outer = 7.0;
  Texture asphalt = MakeTexture(TextureKind::kGradientNoise, Eigen::Vector3f(0.3f, 0.3f, 0.31f),
                                Eigen::Vector3f(0.12f, 0.12f, 0.13f), rng.Uniform(0.3, 0.6), rng);
  asphalt.octaves = 7;
  asphalt.roughness = 0.7;
  scene.primitives.push_back(MakeQuad(Pose({(x_begin + x_end) / 2, 0, 0}), (x_end - x_begin) / 2,
                                      road_half, asphalt, "road"));
  for (const double side : {-1.0, 1.0}) {
    Texture slabs = MakeTexture(TextureKind::kChecker, Eigen::Vector3f(0.6f, 0.58f, 0.55f),
                                Eigen::Vector3f(0.5f, 0.48f, 0.46f), rng.Uniform(0.4, 0.6), rng);
    slabs.detail = 0.35;
    slabs.cell_variation = 0.15;
    scene.primitives.push_back(
        MakeBox(Pose({(x_begin + x_end) / 2, side * (road_half + walk_outer) / 2, 0.075}),
                {(x_end - x_begin) / 2, (walk_outer - road_half) / 2, 0.075}, slabs, "sidewalk"));
  }

  for (const double side : {-1.0, 1.0}) {
    double x = x_begin;
    while (x < x_end) {
      const double width = std::min(rng.Uniform(7, 15), x_end - x);
      if (width < 3) break;
      const double depth = rng.Uniform(6, 10), height = rng.Uniform(6, 22);
      const double front = walk_outer + rng.Uniform(0, 1.5);
      const double hue = rng.Uniform(0, 360);
      Texture t;
      const double pick = rng.Uniform();
      if (pick < 0.6) {
        t = MakeTexture(TextureKind::kWindows,
                        Hsv(hue, rng.Uniform(0.1, 0.4), rng.Uniform(0.5, 0.9)),
                        Eigen::Vector3f(0.12f, 0.16f, 0.22f), rng.Uniform(2.6, 3.6), rng);
        t.mortar = rng.Uniform(0.2, 0.32);
        t.detail = 0.25;
        t.cell_variation = 0.15;
      } else if (pick < 0.85) {
        t = MakeTexture(TextureKind::kBricks, Hsv(rng.Uniform(0, 30), 0.55, rng.Uniform(0.4, 0.65)),
                        Eigen::Vector3f(0.7f, 0.68f, 0.64f), rng.Uniform(0.25, 0.32), rng);
        t.cell_variation = 0.25;
      } else {
        t = MakeTexture(TextureKind::kValueNoise, Hsv(hue, 0.25, 0.85), Hsv(hue, 0.35, 0.45),
                        rng.Uniform(0.3, 0.8), rng);
        t.octaves = 7;
        t.roughness = 0.65;
      }
      scene.primitives.push_back(
          MakeBox(Pose({x + width / 2, side * (front + depth / 2), height / 2}),
                  {width / 2 - 0.05, depth / 2, height / 2}, t, "building"));
      x += width;
    }
  }
  // Parked cars at the kerb and trees on the sidewalk.
  for (int k = 0, n = rng.UniformInt(2, 5); k < n; ++k) {
    const double side = rng.Bernoulli(0.5) ? 1 : -1;
    Texture paint = MakeTexture(TextureKind::kSolid, Hsv(rng.Uniform(0, 360), 0.7, 0.6),
                                Eigen::Vector3f::Zero(), 0.3, rng);
    paint.detail = 0.3;
    scene.primitives.push_back(
        MakeBox(Pose({rng.Uniform(-20, 28), side * 3.3, 0.75}), {2.1, 0.85, 0.7}, paint, "car"));
  }
  for (int k = 0, n = rng.UniformInt(3, 6); k < n; ++k) {
    const double side = rng.Bernoulli(0.5) ? 1 : -1;
    const Eigen::Vector2d p(rng.Uniform(-22, 30), side * 5.5);
    Texture bark = MakeTexture(TextureKind::kValueNoise, Eigen::Vector3f(0.35f, 0.25f, 0.15f),
                               Eigen::Vector3f(0.15f, 0.1f, 0.06f), 0.05, rng);
    Texture leaves = MakeTexture(TextureKind::kGradientNoise, Eigen::Vector3f(0.3f, 0.55f, 0.15f),
                                 Eigen::Vector3f(0.05f, 0.2f, 0.04f), 0.15, rng);
    leaves.octaves = 6;
    const double trunk = rng.Uniform(1.2, 1.8);
    scene.primitives.push_back(
        MakeCylinder(Pose({p.x(), p.y(), trunk}), 0.15, trunk, bark, "trunk"));
    const double crown = rng.Uniform(1.0, 1.6);
    scene.primitives.push_back(
        MakeSphere({p.x(), p.y(), 2 * trunk + crown * 0.7}, crown, leaves, "crown"));
  }

  const double sun_az = rng.Uniform(0, 2 * M_PI), sun_el = rng.Uniform(30, 60) * kDegToRad;
  DirectionalLight sun;
  sun.direction_to_light = {std::cos(sun_el) * std::cos(sun_az),
                            std::cos(sun_el) * std::sin(sun_az), std::sin(sun_el)};
  sun.radiance = Eigen::Vector3f(1.0f, 0.95f, 0.85f) * static_cast<float>(rng.Uniform(2.2, 2.8));
  scene.directional_lights.push_back(sun);
  scene.ambient = Eigen::Vector3f(0.3f, 0.36f, 0.45f);
  scene.background = Eigen::Vector3f(0.5f, 0.68f, 0.95f);

  s->camera = PinholeCamera(0.7 * r.width, 0.7 * r.width, (r.width - 1) / 2.0, (r.height - 1) / 2.0,
                            r.width, r.height);
  RobotPathConfig path;
  path.start = {-25, rng.Uniform(-1, 1)};
  for (double x = -17; x <= 22; x += rng.Uniform(6, 10)) {
    path.waypoints.emplace_back(x, rng.Uniform(-1.0, 1.0));
  }
  path.camera_height = rng.Uniform(1.2, 1.6);
  path.speed = 1.5;
  // Tight enough to turn round between the parked cars at the end of the street.
  path.max_yaw_rate_deg = 30;
  path.pitch_deg = 3;
  path.waypoint_radius = 1.5;
  path.num_frames = static_cast<int>(SequenceFrames(r));
  path.seed = rng.Next();
  if (r.realism) path.spin_share = 0.3;
  KeepEveryKth(RobotPath(path), r.frame_stride, s);
  RenderOptions o = BaseOptions(r);
  o.exposure = 0.55;
  o.noise_sigma = 0.003;
  s->render_options.assign(s->T_world_cam.size(), o);
}

// --------------------------------------------------------------------------------------------
// Low-contrast, fine-grained textures: what a dim room looks like to a small sensor.
Texture DullTexture(Rng& rng) {
  const double hue = rng.Uniform(0, 360), v = rng.Uniform(0.35, 0.7);
  Texture t = MakeTexture(
      rng.Bernoulli(0.5) ? TextureKind::kValueNoise : TextureKind::kGradientNoise, Hsv(hue, 0.2, v),
      Hsv(hue, 0.25, v * rng.Uniform(0.6, 0.8)), rng.Uniform(0.03, 0.1), rng);
  t.octaves = 5;
  return t;
}

void BuildLowLightNoisy(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const double hx = rng.Uniform(2.5, 3.5), hy = rng.Uniform(2.0, 3.0);
  const double height = rng.Uniform(2.4, 2.8);
  std::vector<Texture> faces;
  for (int i = 0; i < 4; ++i) {
    if (rng.Bernoulli(0.3)) {
      Texture t = MakeTexture(TextureKind::kBricks, Hsv(rng.Uniform(0, 30), 0.3, 0.45),
                              Eigen::Vector3f(0.35f, 0.34f, 0.33f), rng.Uniform(0.22, 0.3), rng);
      t.cell_variation = 0.08;
      faces.push_back(t);
    } else {
      faces.push_back(DullTexture(rng));
    }
  }
  Texture floor = DullTexture(rng);
  floor.color_a *= 0.7f;
  floor.color_b *= 0.7f;
  faces.push_back(floor);
  faces.push_back(DullTexture(rng));
  scene.primitives.push_back(
      MakeRoom(Pose({0, 0, height / 2}), {hx, hy, height / 2}, faces, "room"));
  std::vector<Footprint> taken;
  AddWallFurniture(rng, hx, hy, rng.UniformInt(5, 9), 0.7, 1.8, DullTexture, &taken, &scene);
  for (int k = 0, n = rng.UniformInt(1, 3); k < n; ++k) {
    // Things on the floor near the walls, out of the robot's way.
    const double ang = rng.Uniform(0, 2 * M_PI);
    const Eigen::Vector2d p((hx - 0.45) * std::cos(ang), (hy - 0.45) * std::sin(ang));
    if (Overlaps(taken, {p, 0.3}, 0.02)) continue;
    taken.push_back({p, 0.3});
    if (rng.Bernoulli(0.5)) {
      scene.primitives.push_back(MakeSphere({p.x(), p.y(), 0.25}, 0.25, DullTexture(rng), "ball"));
    } else {
      const double hh = rng.Uniform(0.2, 0.5);
      scene.primitives.push_back(
          MakeCylinder(Pose({p.x(), p.y(), hh}), 0.25, hh, DullTexture(rng), "bin"));
    }
  }
  PointLight lamp;
  lamp.position = {rng.Uniform(-hx + 0.8, hx - 0.8), rng.Uniform(-hy + 0.8, hy - 0.8),
                   height - 0.2};
  lamp.intensity = Eigen::Vector3f(1.0f, 0.85f, 0.65f) * static_cast<float>(rng.Uniform(0.5, 0.8));
  scene.point_lights.push_back(lamp);
  scene.ambient = Eigen::Vector3f(0.025f, 0.025f, 0.03f);
  scene.background = Eigen::Vector3f::Zero();

  s->camera = PinholeCamera(0.75 * r.width, 0.75 * r.width, (r.width - 1) / 2.0,
                            (r.height - 1) / 2.0, r.width, r.height);
  RobotPathConfig path;
  const double mx = hx - 1.3, my = hy - 1.3;
  path.start = {rng.Uniform(-mx, mx), rng.Uniform(-my, my)};
  path.start_yaw_deg = rng.Uniform(0, 360);
  for (int k = 0; k < 8; ++k)
    path.waypoints.emplace_back(rng.Uniform(-mx, mx), rng.Uniform(-my, my));
  path.camera_height = rng.Uniform(0.3, 0.5);
  path.speed = 0.5;
  path.max_yaw_rate_deg = 35;
  path.pitch_deg = -2;  // a little upwards: a low camera sees more than the floor
  path.pitch_wobble_deg = 1.0;
  path.num_frames = static_cast<int>(SequenceFrames(r));
  path.seed = rng.Next();
  if (r.realism) path.spin_share = 0.3;
  const std::vector<Eigen::Isometry3d> all = RobotPath(path);
  KeepEveryKth(all, r.frame_stride, s);

  // Auto-exposure hunting: a smooth random gain over the 30 Hz frames, plus occasional steps.
  const double base = rng.Uniform(2.5, 3.5);
  const double f1 = rng.Uniform(0.1, 0.3), f2 = rng.Uniform(0.5, 1.0);
  const double p1 = rng.Uniform(0, 2 * M_PI), p2 = rng.Uniform(0, 2 * M_PI);
  double step = 1.0;
  for (size_t i = 0; i < all.size(); ++i) {
    if (i % r.frame_stride != 0) {
      if (rng.Bernoulli(0.01)) step = rng.Uniform(0.8, 1.25);
      continue;
    }
    const double t = i / 30.0;
    RenderOptions o = BaseOptions(r);
    o.exposure =
        base * step *
        std::exp(0.25 * std::sin(2 * M_PI * f1 * t + p1) + 0.08 * std::sin(2 * M_PI * f2 * t + p2));
    o.vignetting = 0.5;
    o.noise_sigma = 0.03;
    o.shot_noise = 0.04;
    s->render_options.push_back(o);
    if (rng.Bernoulli(0.01)) step = rng.Uniform(0.8, 1.25);
  }
}

// --------------------------------------------------------------------------------------------
// Held out of the default weights' training (the demo's domain): a storage hall's aisle seen
// from a ground robot, shelves of cardboard boxes on both sides, a concrete floor, corrugated
// walls, bright overhead lamps, moderate sensor noise.
Texture CardboardTexture(Rng& rng) {
  const double hue = rng.Uniform(22, 38), v = rng.Uniform(0.5, 0.75);
  Texture t;
  if (rng.Bernoulli(0.7)) {
    t = MakeTexture(TextureKind::kValueNoise, Hsv(hue, 0.5, v), Hsv(hue + 5, 0.6, v * 0.6),
                    rng.Uniform(0.03, 0.08), rng);
    t.octaves = 4;
  } else {  // printed boxes: bands of a brand colour
    t = MakeTexture(TextureKind::kStripes, Hsv(hue, 0.45, v), Hsv(rng.Uniform(0, 360), 0.7, 0.5),
                    rng.Uniform(0.06, 0.15), rng);
    t.axis = rng.Bernoulli(0.5) ? Eigen::Vector3d(0, 0, 1) : Eigen::Vector3d(1, 0, 0);
  }
  t.detail = 0.25;
  return t;
}

void BuildWarehouseAisle(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const double hx = rng.Uniform(5.0, 7.0), hy = rng.Uniform(2.2, 2.8);
  const double height = rng.Uniform(3.5, 4.5);
  std::vector<Texture> faces;
  for (int i = 0; i < 4; ++i) {
    Texture wall = MakeTexture(TextureKind::kStripes, Hsv(rng.Uniform(190, 230), 0.15, 0.7),
                               Hsv(210, 0.2, 0.45), rng.Uniform(0.08, 0.16), rng);
    wall.axis = Eigen::Vector3d(0, 0, 1);
    wall.detail = 0.3;
    faces.push_back(wall);
  }
  Texture floor = MakeTexture(TextureKind::kValueNoise, Hsv(40, 0.05, 0.62), Hsv(40, 0.08, 0.38),
                              rng.Uniform(0.02, 0.05), rng);
  floor.octaves = 6;
  floor.detail = 0.3;
  faces.push_back(floor);
  faces.push_back(MakeTexture(TextureKind::kChecker, Hsv(0, 0, 0.6), Hsv(0, 0, 0.45), 0.6, rng));
  scene.primitives.push_back(
      MakeRoom(Pose({0, 0, height / 2}), {hx, hy, height / 2}, faces, "hall"));
  // Shelves along both long walls: columns of stacked boxes.
  int boxes = 0;
  for (const double side : {-1.0, 1.0}) {
    for (double x = -hx + 0.3; x < hx - 0.3;) {
      const double w = rng.Uniform(0.4, 1.0);
      if (x + w > hx - 0.2) break;
      if (rng.Bernoulli(0.15)) {  // a gap in the shelf
        x += w;
        continue;
      }
      const double d = rng.Uniform(0.4, 0.8);
      double z = 0;
      for (int k = 0, n = rng.UniformInt(1, 4); k < n && z < height - 1.0; ++k) {
        const double h = rng.Uniform(0.3, 0.9);
        const double y = side * (hy - d / 2 - rng.Uniform(0.01, 0.1));
        scene.primitives.push_back(MakeBox(Pose({x + w / 2, y, z + h / 2}),
                                           {w / 2 - 0.02, d / 2, h / 2}, CardboardTexture(rng),
                                           "box" + std::to_string(++boxes)));
        z += h;
      }
      x += w;
    }
  }
  // A few pallets of boxes near the ends of the aisle, out of the robot's way.
  for (int k = 0, n = rng.UniformInt(1, 3); k < n; ++k) {
    const double x = (rng.Bernoulli(0.5) ? 1 : -1) * (hx - rng.Uniform(0.4, 0.8));
    const double h = rng.Uniform(0.3, 0.8);
    scene.primitives.push_back(
        MakeBox(Pose({x, rng.Uniform(-0.8, 0.8), h / 2}, rng.Uniform(-0.3, 0.3)),
                {0.35, 0.4, h / 2}, CardboardTexture(rng), "pallet" + std::to_string(k)));
  }
  for (int k = 0, n = rng.UniformInt(2, 3); k < n; ++k) {
    PointLight lamp;
    lamp.position = {-hx + (k + 0.5) * 2 * hx / n, rng.Uniform(-0.5, 0.5), height - 0.2};
    lamp.intensity = Eigen::Vector3f(1.0f, 0.97f, 0.9f) * static_cast<float>(rng.Uniform(3.0, 4.0));
    scene.point_lights.push_back(lamp);
  }
  scene.ambient = Eigen::Vector3f(0.2f, 0.2f, 0.21f);
  scene.background = Eigen::Vector3f::Zero();

  s->camera = PinholeCamera(0.7 * r.width, 0.7 * r.width, (r.width - 1) / 2.0, (r.height - 1) / 2.0,
                            r.width, r.height);
  // A shelf-scanning robot: it drives down the aisle and back, weaving a little, with its
  // camera turned sideways to the shelves on its left (lateral motion, shelves at 1-3 m).
  RobotPathConfig path;
  path.start = {-hx + 1.2, rng.Uniform(-0.2, 0.2)};
  path.start_yaw_deg = rng.Uniform(-5, 5);
  for (int k = 1; k <= 4; ++k)
    path.waypoints.emplace_back(-hx + 1.2 + k * (2 * hx - 2.4) / 4, rng.Uniform(-0.4, 0.4));
  for (int k = 3; k >= 0; --k)
    path.waypoints.emplace_back(-hx + 1.2 + k * (2 * hx - 2.4) / 4, rng.Uniform(-0.4, 0.4));
  path.camera_height = rng.Uniform(0.6, 0.9);
  path.speed = 0.4;
  path.max_yaw_rate_deg = 40;
  path.pitch_deg = 2;
  path.num_frames = static_cast<int>(SequenceFrames(r));
  path.seed = rng.Next();
  if (r.realism) path.spin_share = 0.3;
  KeepEveryKth(RobotPath(path), r.frame_stride, s);
  // Camera y points down: a negative turn about it looks to the left of the heading.
  for (auto* poses : {&s->T_world_cam, &s->T_world_cam_prev, &s->T_world_cam_next}) {
    for (Eigen::Isometry3d& T : *poses)
      T.rotate(Eigen::AngleAxisd(-0.5 * M_PI, Eigen::Vector3d::UnitY()));
  }
  RenderOptions o = BaseOptions(r);
  o.vignetting = 0.25;
  o.noise_sigma = 0.012;
  o.shot_noise = 0.015;
  s->render_options.assign(s->T_world_cam.size(), o);
}

// --------------------------------------------------------------------------------------------
// A kitchen seen from close up by a handheld camera: counters with clutter, wall cabinets and
// open shelves, a table with chairs (thin legs and slats), a shiny fridge and kettle, a lamp on
// a cable, plain painted walls and a tiled backsplash. Depths from about 0.3 m to 5 m.
Texture PaintTexture(Rng& rng) {
  // Nearly untextured paint: large surfaces on which stereo has little to match.
  Texture t = MakeTexture(TextureKind::kValueNoise,
                          Hsv(rng.Uniform(0, 360), rng.Uniform(0, 0.25), rng.Uniform(0.45, 0.8)),
                          Hsv(rng.Uniform(0, 360), 0.1, 0.55), rng.Uniform(0.3, 0.8), rng);
  t.octaves = 3;
  t.detail = 0.03;
  t.color_b = Mix3(t.color_a, t.color_b, 0.15);
  return t;
}

void AddClutter(Rng& rng, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, double z, int count,
                Scene* scene) {
  std::vector<Footprint> taken;
  for (int attempt = 0, added = 0; attempt < count * 20 && added < count; ++attempt) {
    const Eigen::Vector2d c(rng.Uniform(lo.x(), hi.x()), rng.Uniform(lo.y(), hi.y()));
    const int kind = rng.UniformInt(0, 4);
    const double r = kind == 3 ? rng.Uniform(0.06, 0.12) : rng.Uniform(0.03, 0.06);
    if (Overlaps(taken, {c, r}, 0.01)) continue;
    taken.push_back({c, r});
    ++added;
    const std::string name = "clutter" + std::to_string(added);
    Primitive p;
    if (kind == 0) {  // cup or jar
      const double hh = rng.Uniform(0.04, 0.09);
      p = MakeCylinder(Pose({c.x(), c.y(), z + hh}), r, hh, ObjectTexture(rng), name);
    } else if (kind == 1) {  // bottle: tall and thin
      const double hh = rng.Uniform(0.1, 0.17);
      p = MakeCylinder(Pose({c.x(), c.y(), z + hh}), r * 0.7, hh, ObjectTexture(rng), name);
      if (rng.Bernoulli(0.5)) p.reflectivity = static_cast<float>(rng.Uniform(0.2, 0.5));
    } else if (kind == 2) {  // fruit
      p = MakeSphere({c.x(), c.y(), z + r}, r, ObjectTexture(rng), name);
    } else if (kind == 3) {  // a packet or a toaster
      const double hz = rng.Uniform(0.06, 0.16);
      p = MakeBox(Pose({c.x(), c.y(), z + hz}, rng.Uniform(0, M_PI)), {r, r * 0.45, hz},
                  ObjectTexture(rng), name);
    } else {  // a kettle or pot: shiny metal
      const double hh = rng.Uniform(0.06, 0.11);
      p = MakeCylinder(Pose({c.x(), c.y(), z + hh}), r * 1.4, hh,
                       MakeTexture(TextureKind::kSolid, Hsv(0, 0, rng.Uniform(0.5, 0.8)),
                                   Hsv(0, 0, 0.3), 0.1, rng),
                       name);
      p.reflectivity = static_cast<float>(rng.Uniform(0.3, 0.6));
      p.specular = 0.6f;
      p.shininess = 80;
    }
    scene->primitives.push_back(p);
  }
}

// A chair facing +x at (x, y) rotated by yaw: four thin legs, a seat, a backrest of slats.
void AddChair(const Eigen::Vector2d& at, double yaw, const Texture& tex, Scene* scene) {
  const Eigen::Isometry3d base = Pose({at.x(), at.y(), 0}, yaw);
  const double seat = 0.45, half = 0.2, leg_r = 0.012;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d leg((k & 1 ? 1 : -1) * (half - 0.02), (k & 2 ? 1 : -1) * (half - 0.02),
                              seat / 2);
    scene->primitives.push_back(MakeCylinder(base * Pose(leg), leg_r, seat / 2, tex, "chair_leg"));
  }
  scene->primitives.push_back(
      MakeBox(base * Pose({0, 0, seat + 0.015}), {half, half, 0.015}, tex, "chair_seat"));
  for (int k = -1; k <= 1; ++k) {  // slats of the backrest
    scene->primitives.push_back(MakeBox(base * Pose({-half + 0.01, k * 0.12, seat + 0.25}),
                                        {0.01, 0.015, 0.22}, tex, "chair_slat"));
  }
  scene->primitives.push_back(MakeBox(base * Pose({-half + 0.01, 0, seat + 0.48}),
                                      {0.012, half, 0.025}, tex, "chair_rail"));
}

void BuildKitchenClutter(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const double hx = rng.Uniform(1.8, 2.6), hy = rng.Uniform(1.5, 2.2);
  const double height = rng.Uniform(2.4, 2.7);
  std::vector<Texture> faces;
  const Texture paint = PaintTexture(rng);
  for (int i = 0; i < 4; ++i) faces.push_back(rng.Bernoulli(0.7) ? paint : PaintTexture(rng));
  Texture floor = rng.Bernoulli(0.5)
                      ? MakeTexture(TextureKind::kChecker, Hsv(rng.Uniform(0, 50), 0.15, 0.8),
                                    Hsv(rng.Uniform(0, 50), 0.2, 0.35), rng.Uniform(0.2, 0.4), rng)
                      : FurnitureTexture(rng);
  floor.detail = 0.25;
  faces.push_back(floor);
  faces.push_back(PaintTexture(rng));
  scene.primitives.push_back(
      MakeRoom(Pose({0, 0, height / 2}), {hx, hy, height / 2}, faces, "kitchen"));
  scene.primitives.back().specular = rng.Bernoulli(0.4) ? 0.3f : 0.f;  // polished floor
  scene.primitives.back().shininess = 60;

  // Counter along the -y wall, leaving the +x corner for the fridge.
  const double counter_h = rng.Uniform(0.86, 0.92), depth = 0.6;
  const double x0 = -hx + 0.02, x1 = hx - 0.8;
  const Texture cabinet = FurnitureTexture(rng);
  scene.primitives.push_back(MakeBox(Pose({(x0 + x1) / 2, -hy + depth / 2, (counter_h - 0.04) / 2}),
                                     {(x1 - x0) / 2, depth / 2 - 0.02, (counter_h - 0.04) / 2},
                                     cabinet, "cabinets"));
  Primitive top = MakeBox(Pose({(x0 + x1) / 2, -hy + depth / 2, counter_h - 0.02}),
                          {(x1 - x0) / 2, depth / 2, 0.02}, ObjectTexture(rng), "worktop");
  top.texture.scale *= 3;
  top.specular = static_cast<float>(rng.Uniform(0.2, 0.7));
  top.shininess = rng.Uniform(30, 150);
  scene.primitives.push_back(top);
  // Tiled backsplash between the worktop and the wall cabinets.
  Texture tiles = MakeTexture(TextureKind::kBricks, Hsv(rng.Uniform(0, 360), 0.2, 0.85),
                              Hsv(0, 0, 0.6), rng.Uniform(0.1, 0.2), rng);
  tiles.mortar = 0.06;
  Primitive splash =
      MakeQuad(Pose({(x0 + x1) / 2, -hy + 0.005, counter_h + 0.3}) *
                   Eigen::Isometry3d(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX())),
               (x1 - x0) / 2, 0.3, tiles, "backsplash");
  splash.specular = 0.4f;
  scene.primitives.push_back(splash);
  AddClutter(rng, {x0 + 0.1, -hy + 0.08}, {x1 - 0.1, -hy + depth - 0.1}, counter_h,
             rng.UniformInt(6, 14), &scene);
  // Wall cabinets with a gap of open shelf.
  for (double x = x0; x < x1 - 0.3;) {
    const double w = std::min(rng.Uniform(0.4, 0.9), x1 - x);
    if (rng.Bernoulli(0.3)) {  // an open shelf with jars
      scene.primitives.push_back(
          MakeBox(Pose({x + w / 2, -hy + 0.14, 1.55}), {w / 2, 0.14, 0.012}, cabinet, "shelf"));
      AddClutter(rng, {x + 0.06, -hy + 0.05}, {x + w - 0.06, -hy + 0.22}, 1.562,
                 rng.UniformInt(1, 4), &scene);
    } else {
      scene.primitives.push_back(MakeBox(Pose({x + w / 2, -hy + 0.18, 1.85}),
                                         {w / 2 - 0.01, 0.17, 0.33}, cabinet, "wall_cabinet"));
    }
    x += w;
  }
  // Fridge in the corner: tall, smooth and shiny.
  Primitive fridge =
      MakeBox(Pose({hx - 0.4, -hy + 0.36, 0.9}), {0.36, 0.34, 0.9}, PaintTexture(rng), "fridge");
  fridge.specular = 0.6f;
  fridge.shininess = 90;
  fridge.reflectivity = static_cast<float>(rng.Uniform(0.1, 0.35));
  scene.primitives.push_back(fridge);

  // Table with chairs in the middle of the room, a lamp on a cable above it.
  const Eigen::Vector2d table_c(rng.Uniform(-0.3, 0.3), rng.Uniform(0.1, 0.5));
  const double table_h = 0.74, tx = rng.Uniform(0.4, 0.6), ty = rng.Uniform(0.35, 0.45);
  const Texture wood = FurnitureTexture(rng);
  scene.primitives.push_back(
      MakeBox(Pose({table_c.x(), table_c.y(), table_h - 0.02}), {tx, ty, 0.02}, wood, "table"));
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d leg =
        table_c + Eigen::Vector2d((k & 1 ? 1 : -1) * (tx - 0.05), (k & 2 ? 1 : -1) * (ty - 0.05));
    scene.primitives.push_back(MakeCylinder(Pose({leg.x(), leg.y(), (table_h - 0.04) / 2}), 0.02,
                                            (table_h - 0.04) / 2, wood, "table_leg"));
  }
  AddClutter(rng, table_c - Eigen::Vector2d(tx - 0.1, ty - 0.1),
             table_c + Eigen::Vector2d(tx - 0.1, ty - 0.1), table_h, rng.UniformInt(2, 6), &scene);
  const Texture chair = FurnitureTexture(rng);
  for (int k = 0, n = rng.UniformInt(2, 4); k < n; ++k) {
    const double side = (k % 2 == 0) ? -1 : 1;
    const Eigen::Vector2d at = table_c + Eigen::Vector2d(side * (tx + 0.3), (k < 2 ? -1 : 1) * 0.2);
    AddChair(at, side < 0 ? 0 : M_PI, chair, &scene);
  }
  const Texture metal = MakeTexture(TextureKind::kSolid, Hsv(0, 0, 0.2), Hsv(0, 0, 0.2), 0.1, rng);
  scene.primitives.push_back(MakeCylinder(Pose({table_c.x(), table_c.y(), (height + 2.12) / 2}),
                                          0.004, (height - 2.12) / 2, metal, "lamp_cable"));
  Primitive shade = MakeSphere({table_c.x(), table_c.y(), 2.05}, 0.09, ObjectTexture(rng), "lamp");
  shade.casts_shadows = false;
  scene.primitives.push_back(shade);
  // Pictures and boards on the walls, so that a look at a wall still sees something.
  for (int k = 0, n = rng.UniformInt(2, 5); k < n; ++k) {
    const int wall = rng.UniformInt(0, 2);  // -x, +x, +y (the counter takes -y)
    const double w = rng.Uniform(0.25, 0.8), h = rng.Uniform(0.2, 0.6);
    const double z = rng.Uniform(1.1, 2.0);
    Eigen::Vector3d c, half;
    if (wall < 2) {
      const double sx = wall == 0 ? -1 : 1;
      c = {sx * (hx - 0.015), rng.Uniform(-hy + 0.9, hy - 0.5), z};
      half = {0.012, w / 2, h / 2};
    } else {
      c = {rng.Uniform(-hx + 0.5, hx - 0.5), hy - 0.015, z};
      half = {w / 2, 0.012, h / 2};
    }
    scene.primitives.push_back(MakeBox(Pose(c), half, ObjectTexture(rng), "wall_picture"));
  }
  // A coat stand in a free corner: a thin pole with a few pegs.
  const Eigen::Vector2d corner(-hx + 0.3, hy - 0.3);
  scene.primitives.push_back(
      MakeCylinder(Pose({corner.x(), corner.y(), 0.9}), 0.015, 0.9, wood, "coat_stand"));
  for (int k = 0; k < 3; ++k) {
    Eigen::Isometry3d peg = Pose({corner.x(), corner.y(), 1.6 + 0.1 * k}, k * 2.1);
    peg.rotate(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
    scene.primitives.push_back(MakeCylinder(peg * Pose({0, 0, 0.1}), 0.008, 0.1, wood, "peg"));
  }

  PointLight lamp;
  lamp.position = {table_c.x(), table_c.y(), 1.9};
  lamp.intensity = Eigen::Vector3f(1.0f, 0.9f, 0.75f) * static_cast<float>(rng.Uniform(0.6, 1.2));
  scene.point_lights.push_back(lamp);
  PointLight ceiling;
  ceiling.position = {rng.Uniform(-0.5, 0.5), -hy + 1.0, height - 0.1};
  ceiling.intensity =
      Eigen::Vector3f(0.95f, 0.95f, 1.0f) * static_cast<float>(rng.Uniform(0.8, 1.5));
  scene.point_lights.push_back(ceiling);
  DirectionalLight window;
  window.direction_to_light = {rng.Normal(), 1.0, 0.7};
  window.radiance = Eigen::Vector3f(0.3f, 0.32f, 0.36f) * static_cast<float>(rng.Uniform(0.4, 1.0));
  window.casts_shadows = false;
  scene.directional_lights.push_back(window);
  scene.ambient = Eigen::Vector3f::Constant(static_cast<float>(rng.Uniform(0.1, 0.2)));
  scene.background = Eigen::Vector3f::Zero();

  s->camera = PinholeCamera(0.85 * r.width, 0.85 * r.width, (r.width - 1) / 2.0,
                            (r.height - 1) / 2.0, r.width, r.height);
  // Close to the counter and the table: the nearest surfaces are 0.3-0.5 m away.
  HandheldPathConfig path;
  path.region_min = {-hx + 0.9, -hy + depth + 0.12, 1.15};
  path.region_max = {hx - 1.0, hy - 0.6, 1.65};
  path.gaze_min = {-hx + 0.05, -hy + 0.05, 0.6};
  // Most of what people look at in a kitchen: the counter, the shelves and the table.
  path.gaze_max = {hx - 0.05, std::min(hy - 0.05, table_c.y() + ty + 0.4), 1.7};
  path.min_gaze_distance = 0.35;
  path.speed = rng.Uniform(0.25, 0.5);
  path.control_step = 0.6;
  path.num_frames = static_cast<int>(SequenceFrames(r));
  path.seed = rng.Next();
  if (r.realism) path.stop_share = 0.25;
  KeepEveryKth(HandheldPath(path), r.frame_stride, s);
  RenderOptions o = BaseOptions(r);
  o.noise_sigma = 0.006;
  o.shot_noise = 0.01;
  o.vignetting = 0.15;
  s->render_options.assign(s->T_world_cam.size(), o);
}

// --------------------------------------------------------------------------------------------
// Realism for training corpora (SyntheticSequenceRequest::realism, photo_share). It runs after
// the domain's builder on its own random stream, so the layout and the path of a seed are the
// same with and without it.
Texture PhotoTexture(const PhotoLibrary& photos, double width_m, Rng& rng) {
  Texture t;
  t.kind = TextureKind::kPhoto;
  // Detailed photographs are preferred: smooth abstract art is taken only now and then, since
  // real surfaces carry texture at every scale.
  for (int attempt = 0; attempt < 8; ++attempt) {
    const int last = static_cast<int>(photos.size()) - 1;
    t.photo = photos.Load(static_cast<size_t>(rng.UniformInt(0, last)));
    if (rng.Uniform() < std::clamp((t.photo->detail - 0.012) / 0.04, 0.05, 1.0)) break;
  }
  t.scale = width_m;
  // Brightness of a plausible surface whatever the picture's exposure, with a slight tint.
  const Eigen::Vector3f& m = t.photo->mean;
  const double luminance = 0.2126 * m.x() + 0.7152 * m.y() + 0.0722 * m.z();
  const double gain = std::clamp(rng.Uniform(0.2, 0.7) / std::max(0.02, luminance), 0.3, 4.0);
  for (int c = 0; c < 3; ++c) {
    t.color_a[c] = static_cast<float>(gain * std::clamp(1.0 + 0.08 * rng.Normal(), 0.8, 1.2));
  }
  t.photo_rotation = rng.Bernoulli(0.3) ? rng.UniformInt(0, 3) * M_PI / 2 : rng.Uniform(-0.1, 0.1);
  t.photo_offset = {rng.Uniform(0, 1), rng.Uniform(0, 1)};
  t.detail = 0;
  return t;
}

void ApplyRealism(const SyntheticSequenceRequest& r, double photo_share, uint64_t seed,
                  SyntheticSequence* s) {
  Rng rng(seed);
  const PhotoLibrary* photos = nullptr;
  if (photo_share > 0) {
    photos = r.photo_library ? r.photo_library : &PhotoLibrary::Installed();
    if (photos->empty()) {
      throw InputError("synthetic sequence",
                       "photo textures were asked for but no photograph was found (" +
                           photos->Describe() +
                           "); install the wallpaper packages with scripts/setup.sh, point "
                           "AMVS_PHOTO_DIRS at folders of photographs, or set the photo share "
                           "to 0");
    }
  }
  const double untextured_share = r.realism ? 0.1 : 0.0;
  for (Primitive& p : s->scene.primitives) {
    const Eigen::Vector3d& h = p.half_extents;
    const double size = 2 * (p.kind == PrimitiveKind::kSphere ? h.x() : h.maxCoeff());
    auto restyle = [&](Texture& t, double width_lo, double width_hi) {
      const double u = rng.Uniform();
      if (photos && u < photo_share) {
        t = PhotoTexture(*photos, rng.Uniform(width_lo, width_hi), rng);
      } else if (u < photo_share + untextured_share) {
        t.kind = TextureKind::kSolid;  // a plain surface: nothing for stereo to match
        t.detail = 0.02;
      }
    };
    if (!p.face_textures.empty()) {
      // Walls take pictures often; floors and ceilings (faces -z, +z) seldom, as in real rooms.
      for (size_t f = 0; f < p.face_textures.size(); ++f) {
        if (f >= 4 && !rng.Bernoulli(0.3)) continue;
        restyle(p.face_textures[f], 0.8, 3.5);
      }
    } else if (p.kind == PrimitiveKind::kQuad && size > 4) {
      if (rng.Bernoulli(0.3)) restyle(p.texture, 1.5, 6.0);  // ground, road: seldom a picture
    } else {
      restyle(p.texture, 0.7 * size, 2.5 * size);
    }
    if (!r.realism || p.inside_out) continue;
    if (rng.Bernoulli(0.2)) {
      p.specular = static_cast<float>(rng.Uniform(0.15, 0.7));
      p.shininess = rng.Uniform(15, 200);
    }
    if (rng.Bernoulli(0.05)) p.reflectivity = static_cast<float>(rng.Uniform(0.15, 0.5));
  }
  if (!r.realism) return;

  // Sensor noise of this camera, auto-exposure drifting over time with occasional steps.
  const double read_noise = rng.Uniform(0.002, 0.02), shot_noise = rng.Uniform(0.0, 0.03);
  const double f1 = rng.Uniform(0.05, 0.3), f2 = rng.Uniform(0.4, 1.0);
  const double p1 = rng.Uniform(0, 2 * M_PI), p2 = rng.Uniform(0, 2 * M_PI);
  const double drift = rng.Uniform(0.05, 0.3);
  const bool timed = s->T_world_cam_prev.size() == s->T_world_cam.size();
  const bool blur = timed && rng.Bernoulli(0.6);
  const double shutter = rng.Uniform(0.3, 1.0);  // share of the 1/30 s frame the shutter is open
  double step = 1.0;
  for (size_t i = 0; i < s->render_options.size(); ++i) {
    RenderOptions& o = s->render_options[i];
    const double t = timed ? i * r.frame_stride / 30.0 : 0.5 * i;
    if (rng.Bernoulli(0.03)) step = rng.Uniform(0.8, 1.25);
    o.exposure *= step * std::exp(drift * std::sin(2 * M_PI * f1 * t + p1) +
                                  0.3 * drift * std::sin(2 * M_PI * f2 * t + p2));
    o.noise_sigma = std::max(o.noise_sigma, read_noise);
    o.shot_noise = std::max(o.shot_noise, shot_noise);
    if (!blur) continue;
    const Eigen::Isometry3d& T = s->T_world_cam[i];
    o.shutter_open = InterpolatePose(T, s->T_world_cam_prev[i], shutter / 2);
    o.shutter_close = InterpolatePose(T, s->T_world_cam_next[i], shutter / 2);
    // Blur only where it shows: over half a pixel of motion at 1 m.
    const Eigen::Isometry3d delta = o.shutter_open.inverse() * o.shutter_close;
    const double angle = Eigen::AngleAxisd(delta.linear()).angle();
    const double pixels = s->camera.fx() * (angle + delta.translation().norm() / 1.0);
    if (pixels > 0.5) {
      o.motion_blur = true;
      o.supersampling = std::max(o.supersampling, 2);
    }
  }
}

struct DomainEntry {
  SyntheticDomainInfo info;
  std::function<void(const SyntheticSequenceRequest&, Rng&, SyntheticSequence*)> build;
};

const std::vector<DomainEntry>& Registry() {
  static const std::vector<DomainEntry> entries = {
      {{"object-turntable",
        "objects with busy colourful textures on a textured table, one key light with shadows, "
        "orbit rings at 4 elevations looking at the centre (DTU-like)"},
       BuildObjectTurntable},
      {{"indoor-room",
        "room with brick / wallpaper / plaster walls, tiled floor, furniture and a table, lamp "
        "+ window light, handheld camera at 30 Hz (7-Scenes-like)"},
       BuildIndoorRoom},
      {{"outdoor-facades",
        "street of building facades (windows, bricks), road, cars, trees, bright sun with hard "
        "shadows, sky = no depth, robot driving down the street"},
       BuildOutdoorFacades},
      {{"low-light-noisy",
        "dim room with low-contrast fine textures, one weak lamp, strong sensor noise, "
        "vignetting and auto-exposure changes, low ground-robot camera"},
       BuildLowLightNoisy},
      {{"warehouse-aisle",
        "storage hall aisle between shelves of cardboard boxes, concrete floor, corrugated "
        "walls, bright overhead lamps, shelf-scanning robot driving down the aisle and back "
        "with its camera turned to the shelves"},
       BuildWarehouseAisle},
      {{"kitchen-clutter",
        "kitchen seen from close up by a handheld camera: counters with clutter, cabinets and "
        "shelves, table and chairs (thin legs), shiny fridge and kettle, plain walls"},
       BuildKitchenClutter},
  };
  return entries;
}

void CheckRange(int value, int lo, int hi, const std::string& what) {
  if (value < lo || value > hi) {
    throw InputError("synthetic sequence", what + " must be between " + std::to_string(lo) +
                                               " and " + std::to_string(hi) + ", got " +
                                               std::to_string(value));
  }
}

}  // namespace

const std::vector<SyntheticDomainInfo>& SyntheticDomains() {
  static const std::vector<SyntheticDomainInfo> infos = [] {
    std::vector<SyntheticDomainInfo> v;
    for (const auto& e : Registry()) v.push_back(e.info);
    return v;
  }();
  return infos;
}

SyntheticSequence BuildSyntheticSequence(const SyntheticSequenceRequest& r) {
  const DomainEntry* entry = nullptr;
  for (const auto& e : Registry()) {
    if (e.info.name == r.domain) entry = &e;
  }
  if (!entry) {
    std::string names;
    for (const auto& e : Registry()) names += (names.empty() ? "" : ", ") + e.info.name;
    throw InputError("synthetic sequence",
                     "unknown domain '" + r.domain + "'; valid domains are: " + names);
  }
  CheckRange(r.width, 16, 8192, "image width");
  CheckRange(r.height, 16, 8192, "image height");
  CheckRange(r.num_views, 1, 100000, "the number of views");
  CheckRange(r.frame_stride, 1, 1000, "the frame stride");
  CheckRange(r.supersampling, 1, 8, "supersampling");
  if (!(r.photo_share <= 1) || std::isnan(r.photo_share)) {
    throw InputError("synthetic sequence", "the photo share must be at most 1 (< 0 = default)");
  }
  if (!std::isfinite(r.noise_sigma) || r.noise_sigma > 1) {
    throw InputError("synthetic sequence", "noise sigma must be at most 1 (values are in [0, 1])");
  }

  SyntheticSequence s;
  s.domain = r.domain;
  s.seed = r.seed;
  s.name = r.domain + "_" + std::to_string(r.seed);
  // The layout generator's stream depends on the domain too, so that seed 0 of two domains
  // does not share its random choices.
  uint64_t domain_hash = 0;
  for (const char ch : r.domain) domain_hash = HashSeed(domain_hash, static_cast<uint8_t>(ch));
  Rng rng(HashSeed(r.seed, domain_hash));
  entry->build(r, rng, &s);
  const double photo_share = r.photo_share >= 0 ? r.photo_share : (r.realism ? 0.55 : 0.0);
  if (r.realism || photo_share > 0) {
    ApplyRealism(r, photo_share, HashSeed(r.seed ^ domain_hash, 0x5245414C), &s);
  }
  ValidateScene(s.scene);

  for (size_t i = 0; i < s.render_options.size(); ++i) {
    RenderOptions& o = s.render_options[i];
    o.noise_seed = HashSeed(r.seed ^ domain_hash, 1000003 + i);
    if (r.noise_sigma >= 0) {
      o.noise_sigma = r.noise_sigma;
      o.shot_noise = 0;
    }
  }
  const SceneRenderer renderer(s.scene, {1});
  const auto [lo, hi] = renderer.EstimateDepthRange(s.camera, s.T_world_cam, 24);
  s.depth_min = lo * 0.95;
  s.depth_max = hi * 1.05;
  return s;
}

}  // namespace adaptive_mvs
