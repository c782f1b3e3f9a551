#include <cmath>
#include <string>
#include <vector>

#include "adaptive_mvs/synthetic/camera_paths.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

// The table / ground: large, textured, fills the lower part of the low views.
Texture TableTexture(Rng& rng) {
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
  return table;
}

// Spheres, boxes (some with a ball on top) and cylinders scattered round the centre.
void AddObjects(Rng& rng, Scene* scene) {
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
      scene->primitives.push_back(MakeSphere({c.x(), c.y(), size}, size, tex, name));
    } else if (kind == 1) {
      const double hz = rng.Uniform(0.4, 1.6) * size;
      scene->primitives.push_back(MakeBox(Pose({c.x(), c.y(), hz}, rng.Uniform(0, M_PI)),
                                          {size, size * rng.Uniform(0.5, 1.0), hz}, tex, name));
      if (rng.Bernoulli(0.35)) {  // something stacked on top
        const double rs = rng.Uniform(0.4, 0.8) * size;
        scene->primitives.push_back(
            MakeSphere({c.x(), c.y(), 2 * hz + rs}, rs, ObjectTexture(rng), name + "_top"));
      }
    } else {
      const double hh = rng.Uniform(0.6, 2.0) * size;
      scene->primitives.push_back(
          MakeCylinder(Pose({c.x(), c.y(), hh}), size * rng.Uniform(0.5, 1.0), hh, tex, name));
    }
  }
}

// One key light with shadows from a random azimuth, a soft fill from the other side.
void AddLights(Rng& rng, Scene* scene) {
  const double sun_az = rng.Uniform(0, 2 * M_PI), sun_el = rng.Uniform(40, 70) * kDegToRad;
  DirectionalLight key;
  key.direction_to_light = {std::cos(sun_el) * std::cos(sun_az),
                            std::cos(sun_el) * std::sin(sun_az), std::sin(sun_el)};
  key.radiance = Eigen::Vector3f(1.0f, 0.97f, 0.9f) * static_cast<float>(rng.Uniform(0.8, 1.1));
  scene->directional_lights.push_back(key);
  DirectionalLight fill;
  fill.direction_to_light = {-key.direction_to_light.x(), -key.direction_to_light.y(), 0.6};
  fill.radiance = Eigen::Vector3f(0.25f, 0.27f, 0.3f);
  fill.casts_shadows = false;
  scene->directional_lights.push_back(fill);
  scene->ambient = Eigen::Vector3f::Constant(static_cast<float>(rng.Uniform(0.15, 0.25)));
  scene->background = Eigen::Vector3f(0.02f, 0.02f, 0.025f);
}

}  // namespace

void BuildObjectTurntable(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s) {
  Scene& scene = s->scene;
  const Texture table = TableTexture(rng);
  scene.primitives.push_back(MakeQuad(Eigen::Isometry3d::Identity(), 1.5, 1.5, table, "table"));
  AddObjects(rng, &scene);
  AddLights(rng, &scene);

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

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
