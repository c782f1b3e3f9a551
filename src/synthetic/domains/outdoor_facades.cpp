#include <algorithm>
#include <cmath>

#include "adaptive_mvs/synthetic/camera_paths.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

// The street is short enough that no surface lies beyond 65 m, the 16-bit millimetre limit
// of the RGB-D layout, from anywhere on the robot's route.
constexpr double kXBegin = -32, kXEnd = 32;
constexpr double kRoadHalf = 4.0, kWalkOuter = 7.0;

// The road and a sidewalk of slabs on each side.
void AddStreet(Rng& rng, Scene* scene) {
  Texture asphalt = MakeTexture(TextureKind::kGradientNoise, Eigen::Vector3f(0.3f, 0.3f, 0.31f),
                                Eigen::Vector3f(0.12f, 0.12f, 0.13f), rng.Uniform(0.3, 0.6), rng);
  asphalt.octaves = 7;
  asphalt.roughness = 0.7;
  scene->primitives.push_back(MakeQuad(Pose({(kXBegin + kXEnd) / 2, 0, 0}), (kXEnd - kXBegin) / 2,
                                       kRoadHalf, asphalt, "road"));
  for (const double side : {-1.0, 1.0}) {
    Texture slabs = MakeTexture(TextureKind::kChecker, Eigen::Vector3f(0.6f, 0.58f, 0.55f),
                                Eigen::Vector3f(0.5f, 0.48f, 0.46f), rng.Uniform(0.4, 0.6), rng);
    slabs.detail = 0.35;
    slabs.cell_variation = 0.15;
    scene->primitives.push_back(
        MakeBox(Pose({(kXBegin + kXEnd) / 2, side * (kRoadHalf + kWalkOuter) / 2, 0.075}),
                {(kXEnd - kXBegin) / 2, (kWalkOuter - kRoadHalf) / 2, 0.075}, slabs, "sidewalk"));
  }
}

// A facade with windows, of bricks or of rendered plaster.
Texture FacadeTexture(Rng& rng) {
  const double hue = rng.Uniform(0, 360);
  Texture t;
  const double pick = rng.Uniform();
  if (pick < 0.6) {
    t = MakeTexture(TextureKind::kWindows, Hsv(hue, rng.Uniform(0.1, 0.4), rng.Uniform(0.5, 0.9)),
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
  return t;
}

// Rows of buildings behind both sidewalks, side by side along the street.
void AddBuildings(Rng& rng, Scene* scene) {
  for (const double side : {-1.0, 1.0}) {
    double x = kXBegin;
    while (x < kXEnd) {
      const double width = std::min(rng.Uniform(7, 15), kXEnd - x);
      if (width < 3) break;
      const double depth = rng.Uniform(6, 10), height = rng.Uniform(6, 22);
      const double front = kWalkOuter + rng.Uniform(0, 1.5);
      const Texture t = FacadeTexture(rng);
      scene->primitives.push_back(
          MakeBox(Pose({x + width / 2, side * (front + depth / 2), height / 2}),
                  {width / 2 - 0.05, depth / 2, height / 2}, t, "building"));
      x += width;
    }
  }
}

// Parked cars at the kerb and trees on the sidewalk.
void AddCarsAndTrees(Rng& rng, Scene* scene) {
  for (int k = 0, n = rng.UniformInt(2, 5); k < n; ++k) {
    const double side = rng.Bernoulli(0.5) ? 1 : -1;
    Texture paint = MakeTexture(TextureKind::kSolid, Hsv(rng.Uniform(0, 360), 0.7, 0.6),
                                Eigen::Vector3f::Zero(), 0.3, rng);
    paint.detail = 0.3;
    scene->primitives.push_back(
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
    scene->primitives.push_back(
        MakeCylinder(Pose({p.x(), p.y(), trunk}), 0.15, trunk, bark, "trunk"));
    const double crown = rng.Uniform(1.0, 1.6);
    scene->primitives.push_back(
        MakeSphere({p.x(), p.y(), 2 * trunk + crown * 0.7}, crown, leaves, "crown"));
  }
}

// Bright sun with hard shadows, a blue sky (no depth) and its ambient light.
void AddSunAndSky(Rng& rng, Scene* scene) {
  const double sun_az = rng.Uniform(0, 2 * M_PI), sun_el = rng.Uniform(30, 60) * kDegToRad;
  DirectionalLight sun;
  sun.direction_to_light = {std::cos(sun_el) * std::cos(sun_az),
                            std::cos(sun_el) * std::sin(sun_az), std::sin(sun_el)};
  sun.radiance = Eigen::Vector3f(1.0f, 0.95f, 0.85f) * static_cast<float>(rng.Uniform(2.2, 2.8));
  scene->directional_lights.push_back(sun);
  scene->ambient = Eigen::Vector3f(0.3f, 0.36f, 0.45f);
  scene->background = Eigen::Vector3f(0.5f, 0.68f, 0.95f);
}

}  // namespace

void BuildOutdoorFacades(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  AddStreet(rng, &scene);
  AddBuildings(rng, &scene);
  AddCarsAndTrees(rng, &scene);
  AddSunAndSky(rng, &scene);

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

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
