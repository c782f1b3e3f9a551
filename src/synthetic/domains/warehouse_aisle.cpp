#include <cmath>
#include <string>

#include "adaptive_mvs/synthetic/camera_paths.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

// Cardboard boxes, plain or printed with bands of a brand colour.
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

// Corrugated walls, a concrete floor and a ceiling of panels.
RoomShell AddHall(Rng& rng, Scene* scene) {
  const RoomShell hall = DrawRoomShell(rng, {5.0, 7.0}, {2.2, 2.8}, {3.5, 4.5});
  RoomShellTextures textures;
  textures.wall = [&]() {
    Texture wall = MakeTexture(TextureKind::kStripes, Hsv(rng.Uniform(190, 230), 0.15, 0.7),
                               Hsv(210, 0.2, 0.45), rng.Uniform(0.08, 0.16), rng);
    wall.axis = Eigen::Vector3d(0, 0, 1);
    wall.detail = 0.3;
    return wall;
  };
  textures.floor = [&]() {
    Texture floor = MakeTexture(TextureKind::kValueNoise, Hsv(40, 0.05, 0.62), Hsv(40, 0.08, 0.38),
                                rng.Uniform(0.02, 0.05), rng);
    floor.octaves = 6;
    floor.detail = 0.3;
    return floor;
  };
  textures.ceiling = [&]() {
    return MakeTexture(TextureKind::kChecker, Hsv(0, 0, 0.6), Hsv(0, 0, 0.45), 0.6, rng);
  };
  AddRoomShell(hall, textures, "hall", scene);
  return hall;
}

// Shelves along both long walls: columns of stacked boxes, with gaps.
void AddShelves(Rng& rng, const RoomShell& hall, Scene* scene) {
  const double hx = hall.hx, hy = hall.hy;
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
      for (int k = 0, n = rng.UniformInt(1, 4); k < n && z < hall.height - 1.0; ++k) {
        const double h = rng.Uniform(0.3, 0.9);
        const double y = side * (hy - d / 2 - rng.Uniform(0.01, 0.1));
        scene->primitives.push_back(MakeBox(Pose({x + w / 2, y, z + h / 2}),
                                            {w / 2 - 0.02, d / 2, h / 2}, CardboardTexture(rng),
                                            "box" + std::to_string(++boxes)));
        z += h;
      }
      x += w;
    }
  }
}

// A few pallets of boxes near the ends of the aisle, out of the robot's way, and bright lamps
// under the ceiling along the aisle.
void AddPalletsAndLamps(Rng& rng, const RoomShell& hall, Scene* scene) {
  const double hx = hall.hx;
  for (int k = 0, n = rng.UniformInt(1, 3); k < n; ++k) {
    const double x = (rng.Bernoulli(0.5) ? 1 : -1) * (hx - rng.Uniform(0.4, 0.8));
    const double h = rng.Uniform(0.3, 0.8);
    scene->primitives.push_back(
        MakeBox(Pose({x, rng.Uniform(-0.8, 0.8), h / 2}, rng.Uniform(-0.3, 0.3)),
                {0.35, 0.4, h / 2}, CardboardTexture(rng), "pallet" + std::to_string(k)));
  }
  for (int k = 0, n = rng.UniformInt(2, 3); k < n; ++k) {
    PointLight lamp;
    lamp.position = {-hx + (k + 0.5) * 2 * hx / n, rng.Uniform(-0.5, 0.5), hall.height - 0.2};
    lamp.intensity = Eigen::Vector3f(1.0f, 0.97f, 0.9f) * static_cast<float>(rng.Uniform(3.0, 4.0));
    scene->point_lights.push_back(lamp);
  }
  scene->ambient = Eigen::Vector3f(0.2f, 0.2f, 0.21f);
  scene->background = Eigen::Vector3f::Zero();
}

// A shelf-scanning robot: it drives down the aisle and back, weaving a little, with its
// camera turned sideways to the shelves on its left (lateral motion, shelves at 1-3 m).
void AddShelfScanPath(const SyntheticSequenceRequest& r, Rng& rng, const RoomShell& hall,
                      SyntheticSequence* s) {
  const double hx = hall.hx;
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
}

}  // namespace

// Held out of the default weights' training (the demo's domain): a storage hall's aisle seen
// from a ground robot, shelves of cardboard boxes on both sides, a concrete floor, corrugated
// walls, bright overhead lamps, moderate sensor noise.
void BuildWarehouseAisle(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const RoomShell hall = AddHall(rng, &scene);
  AddShelves(rng, hall, &scene);
  AddPalletsAndLamps(rng, hall, &scene);

  s->camera = PinholeCamera(0.7 * r.width, 0.7 * r.width, (r.width - 1) / 2.0, (r.height - 1) / 2.0,
                            r.width, r.height);
  AddShelfScanPath(r, rng, hall, s);
  RenderOptions o = BaseOptions(r);
  o.vignetting = 0.25;
  o.noise_sigma = 0.012;
  o.shot_noise = 0.015;
  s->render_options.assign(s->T_world_cam.size(), o);
}

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
