#include "adaptive_mvs/data/synthetic_domains.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/camera_paths.h"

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

std::vector<Eigen::Isometry3d> EveryKth(const std::vector<Eigen::Isometry3d>& poses, int k) {
  std::vector<Eigen::Isometry3d> out;
  for (size_t i = 0; i < poses.size(); i += k) out.push_back(poses[i]);
  return out;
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
  s->T_world_cam = EveryKth(HandheldPath(path), r.frame_stride);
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
  s->T_world_cam = EveryKth(RobotPath(path), r.frame_stride);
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
  const std::vector<Eigen::Isometry3d> all = RobotPath(path);
  s->T_world_cam = EveryKth(all, r.frame_stride);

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
    t = MakeTexture(TextureKind::kStripes, Hsv(hue, 0.45, v),
                    Hsv(rng.Uniform(0, 360), 0.7, 0.5), rng.Uniform(0.06, 0.15), rng);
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
    scene.primitives.push_back(MakeBox(Pose({x, rng.Uniform(-0.8, 0.8), h / 2}, rng.Uniform(-0.3, 0.3)),
                                       {0.35, 0.4, h / 2}, CardboardTexture(rng),
                                       "pallet" + std::to_string(k)));
  }
  for (int k = 0, n = rng.UniformInt(2, 3); k < n; ++k) {
    PointLight lamp;
    lamp.position = {-hx + (k + 0.5) * 2 * hx / n, rng.Uniform(-0.5, 0.5), height - 0.2};
    lamp.intensity = Eigen::Vector3f(1.0f, 0.97f, 0.9f) * static_cast<float>(rng.Uniform(3.0, 4.0));
    scene.point_lights.push_back(lamp);
  }
  scene.ambient = Eigen::Vector3f(0.2f, 0.2f, 0.21f);
  scene.background = Eigen::Vector3f::Zero();

  s->camera = PinholeCamera(0.7 * r.width, 0.7 * r.width, (r.width - 1) / 2.0,
                            (r.height - 1) / 2.0, r.width, r.height);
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
  s->T_world_cam = EveryKth(RobotPath(path), r.frame_stride);
  // Camera y points down: a negative turn about it looks to the left of the heading.
  for (Eigen::Isometry3d& T : s->T_world_cam)
    T.rotate(Eigen::AngleAxisd(-0.5 * M_PI, Eigen::Vector3d::UnitY()));
  RenderOptions o = BaseOptions(r);
  o.vignetting = 0.25;
  o.noise_sigma = 0.012;
  o.shot_noise = 0.015;
  s->render_options.assign(s->T_world_cam.size(), o);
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
