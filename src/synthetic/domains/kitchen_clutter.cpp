#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "adaptive_mvs/synthetic/camera_paths.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

constexpr double kCounterDepth = 0.6;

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

// Painted walls (mostly one paint), a tiled or wooden floor, sometimes polished, a painted
// ceiling.
RoomShell AddShell(Rng& rng, Scene* scene) {
  const RoomShell room = DrawRoomShell(rng, {1.8, 2.6}, {1.5, 2.2}, {2.4, 2.7});
  const Texture paint = PaintTexture(rng);
  RoomShellTextures textures;
  textures.wall = [&]() { return rng.Bernoulli(0.7) ? paint : PaintTexture(rng); };
  textures.floor = [&]() {
    Texture floor =
        rng.Bernoulli(0.5)
            ? MakeTexture(TextureKind::kChecker, Hsv(rng.Uniform(0, 50), 0.15, 0.8),
                          Hsv(rng.Uniform(0, 50), 0.2, 0.35), rng.Uniform(0.2, 0.4), rng)
            : FurnitureTexture(rng);
    floor.detail = 0.25;
    return floor;
  };
  textures.ceiling = [&]() { return PaintTexture(rng); };
  Primitive& kitchen = AddRoomShell(room, textures, "kitchen", scene);
  kitchen.specular = rng.Bernoulli(0.4) ? 0.3f : 0.f;  // polished floor
  kitchen.shininess = 60;
  return room;
}

// Counter along the -y wall, leaving the +x corner for the fridge: cabinets, a worktop with
// clutter, a tiled backsplash, wall cabinets and open shelves above, the fridge.
void AddCounter(Rng& rng, const RoomShell& room, Scene* scene) {
  const double hx = room.hx, hy = room.hy;
  const double counter_h = rng.Uniform(0.86, 0.92);
  const double depth = kCounterDepth;
  const double x0 = -hx + 0.02, x1 = hx - 0.8;
  const Texture cabinet = FurnitureTexture(rng);
  scene->primitives.push_back(
      MakeBox(Pose({(x0 + x1) / 2, -hy + depth / 2, (counter_h - 0.04) / 2}),
              {(x1 - x0) / 2, depth / 2 - 0.02, (counter_h - 0.04) / 2}, cabinet, "cabinets"));
  Primitive top = MakeBox(Pose({(x0 + x1) / 2, -hy + depth / 2, counter_h - 0.02}),
                          {(x1 - x0) / 2, depth / 2, 0.02}, ObjectTexture(rng), "worktop");
  top.texture.scale *= 3;
  top.specular = static_cast<float>(rng.Uniform(0.2, 0.7));
  top.shininess = rng.Uniform(30, 150);
  scene->primitives.push_back(top);
  // Tiled backsplash between the worktop and the wall cabinets.
  Texture tiles = MakeTexture(TextureKind::kBricks, Hsv(rng.Uniform(0, 360), 0.2, 0.85),
                              Hsv(0, 0, 0.6), rng.Uniform(0.1, 0.2), rng);
  tiles.mortar = 0.06;
  Primitive splash =
      MakeQuad(Pose({(x0 + x1) / 2, -hy + 0.005, counter_h + 0.3}) *
                   Eigen::Isometry3d(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX())),
               (x1 - x0) / 2, 0.3, tiles, "backsplash");
  splash.specular = 0.4f;
  scene->primitives.push_back(splash);
  AddClutter(rng, {x0 + 0.1, -hy + 0.08}, {x1 - 0.1, -hy + depth - 0.1}, counter_h,
             rng.UniformInt(6, 14), scene);
  // Wall cabinets with a gap of open shelf.
  for (double x = x0; x < x1 - 0.3;) {
    const double w = std::min(rng.Uniform(0.4, 0.9), x1 - x);
    if (rng.Bernoulli(0.3)) {  // an open shelf with jars
      scene->primitives.push_back(
          MakeBox(Pose({x + w / 2, -hy + 0.14, 1.55}), {w / 2, 0.14, 0.012}, cabinet, "shelf"));
      AddClutter(rng, {x + 0.06, -hy + 0.05}, {x + w - 0.06, -hy + 0.22}, 1.562,
                 rng.UniformInt(1, 4), scene);
    } else {
      scene->primitives.push_back(MakeBox(Pose({x + w / 2, -hy + 0.18, 1.85}),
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
  scene->primitives.push_back(fridge);
}

// The middle of the kitchen: its centre and half length along y, and the wood of its furniture.
struct Table {
  Eigen::Vector2d c;
  double ty;
  Texture wood;
};

// Table with chairs in the middle of the room, clutter on it, a lamp on a cable above it.
Table AddTableAndChairs(Rng& rng, const RoomShell& room, Scene* scene) {
  const double height = room.height;
  const Eigen::Vector2d table_c(rng.Uniform(-0.3, 0.3), rng.Uniform(0.1, 0.5));
  const double table_h = 0.74, tx = rng.Uniform(0.4, 0.6), ty = rng.Uniform(0.35, 0.45);
  const Texture wood = FurnitureTexture(rng);
  scene->primitives.push_back(
      MakeBox(Pose({table_c.x(), table_c.y(), table_h - 0.02}), {tx, ty, 0.02}, wood, "table"));
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d leg =
        table_c + Eigen::Vector2d((k & 1 ? 1 : -1) * (tx - 0.05), (k & 2 ? 1 : -1) * (ty - 0.05));
    scene->primitives.push_back(MakeCylinder(Pose({leg.x(), leg.y(), (table_h - 0.04) / 2}), 0.02,
                                             (table_h - 0.04) / 2, wood, "table_leg"));
  }
  AddClutter(rng, table_c - Eigen::Vector2d(tx - 0.1, ty - 0.1),
             table_c + Eigen::Vector2d(tx - 0.1, ty - 0.1), table_h, rng.UniformInt(2, 6), scene);
  const Texture chair = FurnitureTexture(rng);
  for (int k = 0, n = rng.UniformInt(2, 4); k < n; ++k) {
    const double side = (k % 2 == 0) ? -1 : 1;
    const Eigen::Vector2d at = table_c + Eigen::Vector2d(side * (tx + 0.3), (k < 2 ? -1 : 1) * 0.2);
    AddChair(at, side < 0 ? 0 : M_PI, chair, scene);
  }
  const Texture metal = MakeTexture(TextureKind::kSolid, Hsv(0, 0, 0.2), Hsv(0, 0, 0.2), 0.1, rng);
  scene->primitives.push_back(MakeCylinder(Pose({table_c.x(), table_c.y(), (height + 2.12) / 2}),
                                           0.004, (height - 2.12) / 2, metal, "lamp_cable"));
  Primitive shade = MakeSphere({table_c.x(), table_c.y(), 2.05}, 0.09, ObjectTexture(rng), "lamp");
  shade.casts_shadows = false;
  scene->primitives.push_back(shade);
  return {table_c, ty, wood};
}

// Pictures and boards on the walls, so that a look at a wall still sees something.
void AddWallPictures(Rng& rng, const RoomShell& room, Scene* scene) {
  const double hx = room.hx, hy = room.hy;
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
    scene->primitives.push_back(MakeBox(Pose(c), half, ObjectTexture(rng), "wall_picture"));
  }
}

// A coat stand in a free corner: a thin pole with a few pegs.
void AddCoatStand(const RoomShell& room, const Texture& wood, Scene* scene) {
  const Eigen::Vector2d corner(-room.hx + 0.3, room.hy - 0.3);
  scene->primitives.push_back(
      MakeCylinder(Pose({corner.x(), corner.y(), 0.9}), 0.015, 0.9, wood, "coat_stand"));
  for (int k = 0; k < 3; ++k) {
    Eigen::Isometry3d peg = Pose({corner.x(), corner.y(), 1.6 + 0.1 * k}, k * 2.1);
    peg.rotate(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
    scene->primitives.push_back(MakeCylinder(peg * Pose({0, 0, 0.1}), 0.008, 0.1, wood, "peg"));
  }
}

// The lamp over the table, a ceiling light over the counter and soft daylight.
void AddLights(Rng& rng, const RoomShell& room, const Eigen::Vector2d& table_c, Scene* scene) {
  PointLight lamp;
  lamp.position = {table_c.x(), table_c.y(), 1.9};
  lamp.intensity = Eigen::Vector3f(1.0f, 0.9f, 0.75f) * static_cast<float>(rng.Uniform(0.6, 1.2));
  scene->point_lights.push_back(lamp);
  PointLight ceiling;
  ceiling.position = {rng.Uniform(-0.5, 0.5), -room.hy + 1.0, room.height - 0.1};
  ceiling.intensity =
      Eigen::Vector3f(0.95f, 0.95f, 1.0f) * static_cast<float>(rng.Uniform(0.8, 1.5));
  scene->point_lights.push_back(ceiling);
  DirectionalLight window;
  window.direction_to_light = {rng.Normal(), 1.0, 0.7};
  window.radiance = Eigen::Vector3f(0.3f, 0.32f, 0.36f) * static_cast<float>(rng.Uniform(0.4, 1.0));
  window.casts_shadows = false;
  scene->directional_lights.push_back(window);
  scene->ambient = Eigen::Vector3f::Constant(static_cast<float>(rng.Uniform(0.1, 0.2)));
  scene->background = Eigen::Vector3f::Zero();
}

}  // namespace

// A kitchen seen from close up by a handheld camera: counters with clutter, wall cabinets and
// open shelves, a table with chairs (thin legs and slats), a shiny fridge and kettle, a lamp on
// a cable, plain painted walls and a tiled backsplash. Depths from about 0.3 m to 5 m.
void BuildKitchenClutter(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const RoomShell room = AddShell(rng, &scene);
  const double hx = room.hx, hy = room.hy;
  AddCounter(rng, room, &scene);
  const Table table = AddTableAndChairs(rng, room, &scene);
  AddWallPictures(rng, room, &scene);
  AddCoatStand(room, table.wood, &scene);
  AddLights(rng, room, table.c, &scene);

  s->camera = PinholeCamera(0.85 * r.width, 0.85 * r.width, (r.width - 1) / 2.0,
                            (r.height - 1) / 2.0, r.width, r.height);
  // Close to the counter and the table: the nearest surfaces are 0.3-0.5 m away.
  HandheldPathConfig path;
  path.region_min = {-hx + 0.9, -hy + kCounterDepth + 0.12, 1.15};
  path.region_max = {hx - 1.0, hy - 0.6, 1.65};
  path.gaze_min = {-hx + 0.05, -hy + 0.05, 0.6};
  // Most of what people look at in a kitchen: the counter, the shelves and the table.
  path.gaze_max = {hx - 0.05, std::min(hy - 0.05, table.c.y() + table.ty + 0.4), 1.7};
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

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
