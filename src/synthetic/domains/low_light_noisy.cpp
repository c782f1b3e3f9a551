#include <cmath>
#include <vector>

#include "adaptive_mvs/synthetic/camera_paths.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

// Low-contrast, fine-grained textures: what a dim room looks like to a small sensor.
Texture DullTexture(Rng& rng) {
  const double hue = rng.Uniform(0, 360), v = rng.Uniform(0.35, 0.7);
  Texture t = MakeTexture(
      rng.Bernoulli(0.5) ? TextureKind::kValueNoise : TextureKind::kGradientNoise, Hsv(hue, 0.2, v),
      Hsv(hue, 0.25, v * rng.Uniform(0.6, 0.8)), rng.Uniform(0.03, 0.1), rng);
  t.octaves = 5;
  return t;
}

// Dull walls (now and then of dark bricks), a darker dull floor and a dull ceiling.
RoomShell AddShell(Rng& rng, Scene* scene) {
  const RoomShell room = DrawRoomShell(rng, {2.5, 3.5}, {2.0, 3.0}, {2.4, 2.8});
  RoomShellTextures textures;
  textures.wall = [&]() {
    if (rng.Bernoulli(0.3)) {
      Texture t = MakeTexture(TextureKind::kBricks, Hsv(rng.Uniform(0, 30), 0.3, 0.45),
                              Eigen::Vector3f(0.35f, 0.34f, 0.33f), rng.Uniform(0.22, 0.3), rng);
      t.cell_variation = 0.08;
      return t;
    }
    return DullTexture(rng);
  };
  textures.floor = [&]() {
    Texture floor = DullTexture(rng);
    floor.color_a *= 0.7f;
    floor.color_b *= 0.7f;
    return floor;
  };
  textures.ceiling = [&]() { return DullTexture(rng); };
  AddRoomShell(room, textures, "room", scene);
  return room;
}

// Things on the floor near the walls, out of the robot's way.
void AddFloorThings(Rng& rng, const RoomShell& room, std::vector<Footprint>* taken, Scene* scene) {
  const double hx = room.hx, hy = room.hy;
  for (int k = 0, n = rng.UniformInt(1, 3); k < n; ++k) {
    const double ang = rng.Uniform(0, 2 * M_PI);
    const Eigen::Vector2d p((hx - 0.45) * std::cos(ang), (hy - 0.45) * std::sin(ang));
    if (Overlaps(*taken, {p, 0.3}, 0.02)) continue;
    taken->push_back({p, 0.3});
    if (rng.Bernoulli(0.5)) {
      scene->primitives.push_back(MakeSphere({p.x(), p.y(), 0.25}, 0.25, DullTexture(rng), "ball"));
    } else {
      const double hh = rng.Uniform(0.2, 0.5);
      scene->primitives.push_back(
          MakeCylinder(Pose({p.x(), p.y(), hh}), 0.25, hh, DullTexture(rng), "bin"));
    }
  }
}

// One weak lamp under the ceiling and hardly any ambient light.
void AddLamp(Rng& rng, const RoomShell& room, Scene* scene) {
  const double hx = room.hx, hy = room.hy;
  PointLight lamp;
  lamp.position = {rng.Uniform(-hx + 0.8, hx - 0.8), rng.Uniform(-hy + 0.8, hy - 0.8),
                   room.height - 0.2};
  lamp.intensity = Eigen::Vector3f(1.0f, 0.85f, 0.65f) * static_cast<float>(rng.Uniform(0.5, 0.8));
  scene->point_lights.push_back(lamp);
  scene->ambient = Eigen::Vector3f(0.025f, 0.025f, 0.03f);
  scene->background = Eigen::Vector3f::Zero();
}

// A low ground robot wandering between random points of the room; returns every 30 Hz pose.
std::vector<Eigen::Isometry3d> RobotPoses(const SyntheticSequenceRequest& r, Rng& rng,
                                          const RoomShell& room) {
  RobotPathConfig path;
  const double mx = room.hx - 1.3, my = room.hy - 1.3;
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
  return RobotPath(path);
}

// Auto-exposure hunting: a smooth random gain over the 30 Hz frames, plus occasional steps;
// one set of options per kept frame, with vignetting and strong sensor noise.
void AddHuntingExposure(const SyntheticSequenceRequest& r, size_t num_frames, Rng& rng,
                        SyntheticSequence* s) {
  const double base = rng.Uniform(2.5, 3.5);
  const double f1 = rng.Uniform(0.1, 0.3), f2 = rng.Uniform(0.5, 1.0);
  const double p1 = rng.Uniform(0, 2 * M_PI), p2 = rng.Uniform(0, 2 * M_PI);
  double step = 1.0;
  for (size_t i = 0; i < num_frames; ++i) {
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

}  // namespace

void BuildLowLightNoisy(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const RoomShell room = AddShell(rng, &scene);
  std::vector<Footprint> taken;
  AddWallFurniture(rng, room.hx, room.hy, rng.UniformInt(5, 9), 0.7, 1.8, DullTexture, &taken,
                   &scene);
  AddFloorThings(rng, room, &taken, &scene);
  AddLamp(rng, room, &scene);

  s->camera = PinholeCamera(0.75 * r.width, 0.75 * r.width, (r.width - 1) / 2.0,
                            (r.height - 1) / 2.0, r.width, r.height);
  const std::vector<Eigen::Isometry3d> all = RobotPoses(r, rng, room);
  KeepEveryKth(all, r.frame_stride, s);
  AddHuntingExposure(r, all.size(), rng, s);
}

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
