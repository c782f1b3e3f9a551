#include "adaptive_mvs/synthetic/camera_paths.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

// Brick, wallpaper, striped or plaster walls around the hue `wall_hue`.
Texture WallTexture(Rng& rng, double wall_hue) {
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
}

// Walls of one hue family, a tiled floor and a plaster ceiling.
RoomShell AddShell(Rng& rng, Scene* scene) {
  const RoomShell room = DrawRoomShell(rng, {2.0, 3.0}, {1.7, 2.4}, {2.5, 3.0});
  const double wall_hue = rng.Uniform(0, 360);
  RoomShellTextures textures;
  textures.wall = [&]() { return WallTexture(rng, wall_hue); };
  textures.floor = [&]() {
    Texture floor = MakeTexture(TextureKind::kChecker, Hsv(rng.Uniform(0, 60), 0.2, 0.75),
                                Hsv(rng.Uniform(0, 60), 0.3, 0.3), rng.Uniform(0.25, 0.5), rng);
    floor.detail = 0.35;
    return floor;
  };
  textures.ceiling = [&]() {
    return MakeTexture(TextureKind::kValueNoise, Eigen::Vector3f(0.85f, 0.85f, 0.82f),
                       Eigen::Vector3f(0.55f, 0.55f, 0.52f), 0.2, rng);
  };
  AddRoomShell(room, textures, "room", scene);
  return room;
}

// A table in the middle, below the camera height, with a few things on it.
void AddTable(Rng& rng, Scene* scene) {
  const Eigen::Vector2d table_c(rng.Uniform(-0.4, 0.4), rng.Uniform(-0.3, 0.3));
  const double table_h = rng.Uniform(0.72, 0.78), tx = rng.Uniform(0.4, 0.7),
               ty = rng.Uniform(0.3, 0.45), table_yaw = rng.Uniform(-0.3, 0.3);
  const Texture table_tex = FurnitureTexture(rng);
  scene->primitives.push_back(MakeBox(Pose({table_c.x(), table_c.y(), table_h - 0.02}, table_yaw),
                                      {tx, ty, 0.02}, table_tex, "table_top"));
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d corner((k & 1 ? 1 : -1) * (tx - 0.06), (k & 2 ? 1 : -1) * (ty - 0.06));
    const Eigen::Vector2d leg = table_c + Eigen::Rotation2Dd(table_yaw) * corner;
    scene->primitives.push_back(MakeCylinder(Pose({leg.x(), leg.y(), (table_h - 0.04) / 2}), 0.03,
                                             (table_h - 0.04) / 2, table_tex, "table_leg"));
  }
  for (int k = 0, n = rng.UniformInt(1, 3); k < n; ++k) {
    const Eigen::Vector2d p = table_c + Eigen::Rotation2Dd(table_yaw) *
                                            Eigen::Vector2d(rng.Uniform(-tx + 0.15, tx - 0.15),
                                                            rng.Uniform(-ty + 0.12, ty - 0.12));
    const double size = rng.Uniform(0.05, 0.1);
    if (rng.Bernoulli(0.5)) {
      scene->primitives.push_back(
          MakeSphere({p.x(), p.y(), table_h + size}, size, ObjectTexture(rng), "ball"));
    } else {
      scene->primitives.push_back(MakeBox(Pose({p.x(), p.y(), table_h + size}, rng.Uniform(0, 3)),
                                          {size, size * 0.7, size}, ObjectTexture(rng), "thing"));
    }
  }
}

// A floor lamp or bin near a corner, unless furniture stands there.
void AddCornerCylinder(Rng& rng, const RoomShell& room, const std::vector<Footprint>& taken,
                       Scene* scene) {
  const Eigen::Vector2d corner((rng.Bernoulli(0.5) ? 1 : -1) * (room.hx - 0.35),
                               (rng.Bernoulli(0.5) ? 1 : -1) * (room.hy - 0.35));
  if (!Overlaps(taken, {corner, 0.2}, 0.02)) {
    const double hh = rng.Uniform(0.2, 0.8);
    scene->primitives.push_back(MakeCylinder(Pose({corner.x(), corner.y(), hh}),
                                             rng.Uniform(0.1, 0.2), hh, FurnitureTexture(rng),
                                             "cylinder"));
  }
}

// A ceiling lamp and soft daylight through a window.
void AddLights(Rng& rng, const RoomShell& room, Scene* scene) {
  PointLight lamp;
  lamp.position = {rng.Uniform(-0.5, 0.5), rng.Uniform(-0.5, 0.5), room.height - 0.3};
  lamp.intensity = Eigen::Vector3f(1.0f, 0.92f, 0.8f) * static_cast<float>(rng.Uniform(2.5, 3.5));
  scene->point_lights.push_back(lamp);
  DirectionalLight window;  // daylight through a window: soft, no shadows
  window.direction_to_light = {rng.Normal(), rng.Normal(), 0.8};
  window.radiance = Eigen::Vector3f(0.25f, 0.28f, 0.32f);
  window.casts_shadows = false;
  scene->directional_lights.push_back(window);
  scene->ambient = Eigen::Vector3f(0.22f, 0.22f, 0.24f);
  scene->background = Eigen::Vector3f::Zero();
}

}  // namespace

void BuildIndoorRoom(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const RoomShell room = AddShell(rng, &scene);
  const double hx = room.hx, hy = room.hy;
  std::vector<Footprint> taken;
  AddTable(rng, &scene);
  AddWallFurniture(rng, hx, hy, rng.UniformInt(5, 8), 0.6, 2.0, FurnitureTexture, &taken, &scene);
  AddCornerCylinder(rng, room, taken, &scene);
  AddLights(rng, room, &scene);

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

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
