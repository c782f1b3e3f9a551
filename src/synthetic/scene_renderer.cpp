#include "adaptive_mvs/synthetic/scene_renderer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <limits>
#include <thread>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace {

struct LocalHit {
  double t = 0;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // object frame, not yet facing the ray
  int face = 0;                                       // box face: 2 * axis + (positive side)
};

// Slab test for |x_i| <= h_i. A solid box reports its entry point; an inside-out box (a room)
// reports only its exit point, so from inside one sees the walls and from outside one sees
// through the near walls into the room.
bool IntersectBox(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& h,
                  bool inside_out, double t_min, double t_max, LocalHit* hit) {
  double t_near = -std::numeric_limits<double>::infinity();
  double t_far = std::numeric_limits<double>::infinity();
  int axis_near = 0, axis_far = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-300) {
      if (std::abs(o[a]) > h[a]) return false;
      continue;
    }
    const double inv = 1.0 / d[a];
    double t0 = (-h[a] - o[a]) * inv, t1 = (h[a] - o[a]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_near) t_near = t0, axis_near = a;
    if (t1 < t_far) t_far = t1, axis_far = a;
  }
  if (t_near > t_far) return false;
  if (!inside_out && t_near > t_min && t_near < t_max) {
    hit->t = t_near;
    hit->normal = Eigen::Vector3d::Zero();
    hit->normal[axis_near] = d[axis_near] > 0 ? -1 : 1;
    hit->face = 2 * axis_near + (d[axis_near] > 0 ? 0 : 1);
    return true;
  }
  if (t_far > t_min && t_far < t_max) {
    hit->t = t_far;
    hit->normal = Eigen::Vector3d::Zero();
    hit->normal[axis_far] = d[axis_far] > 0 ? 1 : -1;
    hit->face = 2 * axis_far + (d[axis_far] > 0 ? 1 : 0);
    return true;
  }
  return false;
}

bool IntersectQuad(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& h,
                   double t_min, double t_max, LocalHit* hit) {
  if (std::abs(d.z()) < 1e-300) return false;
  const double t = -o.z() / d.z();
  if (!(t > t_min && t < t_max)) return false;
  const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
  if (std::abs(x) > h.x() || std::abs(y) > h.y()) return false;
  hit->t = t;
  hit->normal = Eigen::Vector3d::UnitZ();
  hit->face = 5;
  return true;
}

bool IntersectSphere(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double r, double t_min,
                     double t_max, LocalHit* hit) {
  const double a = d.squaredNorm(), b = o.dot(d), c = o.squaredNorm() - r * r;
  const double disc = b * b - a * c;
  if (disc < 0) return false;
  const double s = std::sqrt(disc);
  // The numerically stable pair of roots (no cancellation of b against s).
  const double q = b > 0 ? -(b + s) : -(b - s);
  double t0 = q / a, t1 = q != 0 ? c / q : t0;
  if (t0 > t1) std::swap(t0, t1);
  double t;
  if (t0 > t_min && t0 < t_max) {
    t = t0;
  } else if (t1 > t_min && t1 < t_max) {
    t = t1;
  } else {
    return false;
  }
  hit->t = t;
  hit->normal = (o + t * d) / r;
  hit->face = 0;
  return true;
}

bool IntersectCylinder(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double r, double h,
                       double t_min, double t_max, LocalHit* hit) {
  bool found = false;
  double best = t_max;
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-300) {
    const double b = o.x() * d.x() + o.y() * d.y();
    const double c = o.x() * o.x() + o.y() * o.y() - r * r;
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double s = std::sqrt(disc);
      for (const double t : {(-b - s) / a, (-b + s) / a}) {
        if (t > t_min && t < best && std::abs(o.z() + t * d.z()) <= h) {
          best = t;
          found = true;
          hit->normal = Eigen::Vector3d(o.x() + t * d.x(), o.y() + t * d.y(), 0) / r;
          hit->face = 0;
        }
      }
    }
  }
  if (std::abs(d.z()) > 1e-300) {
    for (const double zc : {-h, h}) {
      const double t = (zc - o.z()) / d.z();
      if (!(t > t_min && t < best)) continue;
      const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
      if (x * x + y * y <= r * r) {
        best = t;
        found = true;
        hit->normal = Eigen::Vector3d(0, 0, zc > 0 ? 1 : -1);
        hit->face = zc > 0 ? 5 : 4;
      }
    }
  }
  if (found) hit->t = best;
  return found;
}

bool IntersectLocal(const Primitive& p, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                    double t_min, double t_max, LocalHit* hit) {
  switch (p.kind) {
    case PrimitiveKind::kQuad:
      return IntersectQuad(o, d, p.half_extents, t_min, t_max, hit);
    case PrimitiveKind::kBox:
      return IntersectBox(o, d, p.half_extents, p.inside_out, t_min, t_max, hit);
    case PrimitiveKind::kSphere:
      return IntersectSphere(o, d, p.half_extents.x(), t_min, t_max, hit);
    case PrimitiveKind::kCylinder:
      return IntersectCylinder(o, d, p.half_extents.x(), p.half_extents.z(), t_min, t_max, hit);
  }
  return false;
}

double BoundingRadius(const Primitive& p) {
  const Eigen::Vector3d& h = p.half_extents;
  switch (p.kind) {
    case PrimitiveKind::kQuad:
      return std::hypot(h.x(), h.y());
    case PrimitiveKind::kBox:
      return h.norm();
    case PrimitiveKind::kSphere:
      return h.x();
    case PrimitiveKind::kCylinder:
      return std::hypot(h.x(), h.z());
  }
  return h.norm();
}

// Standard normal from a counter, so that noise depends only on (seed, pixel, channel).
double CounterNormal(uint64_t seed, uint64_t counter) {
  const uint64_t a = HashSeed(seed, 2 * counter), b = HashSeed(seed, 2 * counter + 1);
  const double u1 = std::max(static_cast<double>(a >> 11) / 9007199254740992.0, 1e-300);
  const double u2 = static_cast<double>(b >> 11) / 9007199254740992.0;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

void ValidateOptions(const RenderOptions& o) {
  if (o.supersampling < 1 || o.supersampling > 8) {
    throw InputError("render options",
                     "supersampling must be 1..8, got " + std::to_string(o.supersampling));
  }
  if (!(o.exposure > 0) || !std::isfinite(o.exposure)) {
    throw InputError("render options", "exposure must be positive");
  }
  if (!(o.gamma > 0) || !std::isfinite(o.gamma)) {
    throw InputError("render options", "gamma must be positive");
  }
  if (!(o.vignetting >= 0 && o.vignetting <= 1)) {
    throw InputError("render options", "vignetting must be in [0, 1]");
  }
  if (!(o.noise_sigma >= 0) || !(o.shot_noise >= 0) || !std::isfinite(o.noise_sigma) ||
      !std::isfinite(o.shot_noise)) {
    throw InputError("render options", "noise levels must be non-negative and finite");
  }
  if (o.motion_blur &&
      (!o.shutter_open.matrix().allFinite() || !o.shutter_close.matrix().allFinite())) {
    throw InputError("render options", "motion blur needs finite shutter poses");
  }
}

// The largest squared distance of an image corner from the principal point (at least 1): the
// radius at which vignetting takes its full effect.
double CornerRadius2(const PinholeCamera& camera) {
  const int width = camera.width(), height = camera.height();
  const double cx = camera.cx(), cy = camera.cy();
  double corner2 = 0;
  for (const double u : {0.0, width - 1.0}) {
    for (const double v : {0.0, height - 1.0}) {
      corner2 = std::max(corner2, (u - cx) * (u - cx) + (v - cy) * (v - cy));
    }
  }
  return std::max(corner2, 1.0);
}

// Motion blur: one camera pose per colour sample, spread evenly over the exposure.
void ShutterPoses(const RenderOptions& options, int num_samples,
                  std::vector<Eigen::Matrix3d>* sample_R,
                  std::vector<Eigen::Vector3d>* sample_origin) {
  for (int k = 0; k < num_samples; ++k) {
    const Eigen::Isometry3d T =
        InterpolatePose(options.shutter_open, options.shutter_close, (k + 0.5) / num_samples);
    sample_R->push_back(T.linear());
    sample_origin->push_back(T.translation());
  }
}

// What the sensor records of the radiance `sum` at a pixel: gain, gamma, read and shot noise
// (drawn from the counters first_counter .. + 2, one per channel), clamped to [0, 1].
cv::Vec3f SensorPixel(const Eigen::Vector3f& sum, float gain, float inv_gamma,
                      const RenderOptions& options, uint64_t first_counter) {
  cv::Vec3f pixel;
  for (int c = 0; c < 3; ++c) {
    float value = std::pow(std::clamp(sum[c] * gain, 0.f, 1.f), inv_gamma);
    if (options.noise_sigma > 0 || options.shot_noise > 0) {
      const double sigma = options.noise_sigma + options.shot_noise * std::sqrt(value);
      const uint64_t counter = first_counter + c;
      value += static_cast<float>(sigma * CounterNormal(options.noise_seed, counter));
    }
    pixel[c] = std::clamp(value, 0.f, 1.f);
  }
  return pixel;
}

// Runs render_row(v) for every row v of the image, on num_threads threads (0 = all cores),
// each taking the next row left.
void ForEachRow(int num_threads, int height, const std::function<void(int)>& render_row) {
  int threads =
      num_threads > 0 ? num_threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, height);
  std::atomic<int> next_row{0};
  auto worker = [&]() {
    for (int v = next_row++; v < height; v = next_row++) render_row(v);
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
}

}  // namespace

SceneRenderer::SceneRenderer(Scene scene, Config config)
    : scene_(std::move(scene)), config_(config) {
  ValidateScene(scene_);
  prepared_.reserve(scene_.primitives.size());
  for (const Primitive& p : scene_.primitives) {
    Prepared q;
    const Eigen::Isometry3d T_object_world = p.T_world_object.inverse();
    q.R_object_world = T_object_world.linear();
    q.t_object_world = T_object_world.translation();
    q.bound_center = p.T_world_object.translation();
    const double r = BoundingRadius(p) * (1 + 1e-9) + 1e-12;
    q.bound_radius2 = r * r;
    prepared_.push_back(q);
  }
}

std::optional<RayHit> SceneRenderer::Intersect(const Eigen::Vector3d& origin,
                                               const Eigen::Vector3d& direction, double t_min,
                                               double t_max) const {
  const double dd = direction.squaredNorm();
  if (!(dd > 0)) return std::nullopt;
  double best = t_max;
  int best_index = -1;
  LocalHit best_hit;
  for (size_t i = 0; i < prepared_.size(); ++i) {
    const Prepared& q = prepared_[i];
    // Bounding sphere: skip when the ray's closest approach misses it or it lies behind.
    const Eigen::Vector3d oc = q.bound_center - origin;
    const double tc = oc.dot(direction) / dd;
    const double oc2 = oc.squaredNorm();
    if (oc2 - tc * tc * dd > q.bound_radius2) continue;
    if (tc < 0 && oc2 > q.bound_radius2) continue;
    const Eigen::Vector3d o = q.R_object_world * origin + q.t_object_world;
    const Eigen::Vector3d d = q.R_object_world * direction;
    LocalHit hit;
    if (IntersectLocal(scene_.primitives[i], o, d, t_min, best, &hit)) {
      best = hit.t;
      best_index = static_cast<int>(i);
      best_hit = hit;
    }
  }
  if (best_index < 0) return std::nullopt;
  const Primitive& p = scene_.primitives[best_index];
  RayHit out;
  out.t = best;
  out.point = origin + best * direction;
  out.normal = (p.T_world_object.linear() * best_hit.normal).normalized();
  if (out.normal.dot(direction) > 0) out.normal = -out.normal;
  out.primitive = best_index;
  out.view = direction.normalized();
  return out;
}

bool SceneRenderer::Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                             double t_max) const {
  const double dd = direction.squaredNorm();
  for (size_t i = 0; i < prepared_.size(); ++i) {
    if (!scene_.primitives[i].casts_shadows) continue;
    const Prepared& q = prepared_[i];
    const Eigen::Vector3d oc = q.bound_center - origin;
    const double tc = oc.dot(direction) / dd;
    const double oc2 = oc.squaredNorm();
    if (oc2 - tc * tc * dd > q.bound_radius2) continue;
    if (tc < 0 && oc2 > q.bound_radius2) continue;
    const Eigen::Vector3d o = q.R_object_world * origin + q.t_object_world;
    const Eigen::Vector3d d = q.R_object_world * direction;
    LocalHit hit;
    if (IntersectLocal(scene_.primitives[i], o, d, 0.0, t_max, &hit)) return true;
  }
  return false;
}

Eigen::Vector3f SceneRenderer::Shade(const RayHit& hit, bool shadows) const {
  return ShadeSurface(hit, shadows, true);
}

Eigen::Vector3f SceneRenderer::ShadeSurface(const RayHit& hit, bool shadows,
                                            bool reflections) const {
  const Primitive& p = scene_.primitives[hit.primitive];
  const Prepared& q = prepared_[hit.primitive];
  const Eigen::Vector3d p_local = q.R_object_world * hit.point + q.t_object_world;
  const Eigen::Vector3d n_local = q.R_object_world * hit.normal;
  const Texture* texture = &p.texture;
  if (p.kind == PrimitiveKind::kBox && p.face_textures.size() == 6) {
    const Eigen::Vector3d a = p_local.cwiseQuotient(p.half_extents).cwiseAbs();
    int axis = 0;
    if (a.y() > a[axis]) axis = 1;
    if (a.z() > a[axis]) axis = 2;
    texture = &p.face_textures[2 * axis + (p_local[axis] > 0 ? 1 : 0)];
  }
  const Eigen::Vector3f albedo = EvaluateTexture(*texture, p_local, n_local);

  // Offset shadow rays off the surface by an amount relative to the scene scale.
  const double eps = 1e-6 * std::max(1.0, hit.point.cwiseAbs().maxCoeff()) + 1e-7;
  const Eigen::Vector3d origin = hit.point + hit.normal * (eps * 10);
  Eigen::Vector3f irradiance = scene_.ambient;
  Eigen::Vector3f highlight = Eigen::Vector3f::Zero();
  const bool glossy = p.specular > 0;
  // Blinn-Phong half vector between the light and the direction back to the viewer.
  auto add_highlight = [&](const Eigen::Vector3d& l, const Eigen::Vector3f& radiance) {
    const double nh = hit.normal.dot((l - hit.view).normalized());
    if (nh > 0) highlight += radiance * static_cast<float>(std::pow(nh, p.shininess));
  };
  for (const DirectionalLight& light : scene_.directional_lights) {
    const Eigen::Vector3d l = light.direction_to_light.normalized();
    const double cos_theta = hit.normal.dot(l);
    if (cos_theta <= 0) continue;
    if (shadows && light.casts_shadows && Occluded(origin, l, 1e300)) continue;
    irradiance += light.radiance * static_cast<float>(cos_theta);
    if (glossy) add_highlight(l, light.radiance);
  }
  for (const PointLight& light : scene_.point_lights) {
    const Eigen::Vector3d to_light = light.position - hit.point;
    const double dist2 = to_light.squaredNorm();
    if (dist2 < 1e-12) continue;
    const double cos_theta = hit.normal.dot(to_light) / std::sqrt(dist2);
    if (cos_theta <= 0) continue;
    // t in units of to_light: the light sits at t = 1.
    if (shadows && light.casts_shadows && Occluded(origin, to_light, 1.0 - 1e-6)) continue;
    irradiance += light.intensity * static_cast<float>(cos_theta / dist2);
    if (glossy) add_highlight(to_light / std::sqrt(dist2), light.intensity / dist2);
  }
  Eigen::Vector3f radiance = albedo.cwiseProduct(irradiance) + p.specular * highlight;
  if (reflections && p.reflectivity > 0) {
    const Eigen::Vector3d r = hit.view - 2 * hit.view.dot(hit.normal) * hit.normal;
    const std::optional<RayHit> mirrored = Intersect(origin, r);
    const Eigen::Vector3f seen =
        mirrored ? ShadeSurface(*mirrored, shadows, false) : scene_.background;
    radiance = (1.f - p.reflectivity) * radiance + p.reflectivity * seen;
  }
  return radiance;
}

RenderedView SceneRenderer::Render(const PinholeCamera& camera,
                                   const Eigen::Isometry3d& T_world_cam,
                                   const RenderOptions& options) const {
  ValidateOptions(options);
  const int width = camera.width(), height = camera.height();
  RenderedView view;
  view.image.create(height, width, CV_32FC3);
  view.depth.create(height, width, CV_32FC1);

  const Eigen::Matrix3d R = T_world_cam.linear();
  const Eigen::Vector3d origin = T_world_cam.translation();
  const double fx = camera.fx(), fy = camera.fy(), cx = camera.cx(), cy = camera.cy();
  const int ss = options.supersampling;
  const double corner2 = CornerRadius2(camera);
  const float inv_gamma = static_cast<float>(1.0 / options.gamma);

  auto ray_direction = [&](double u, double v) {
    return Eigen::Vector3d(R * Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0));
  };
  auto radiance = [&](const std::optional<RayHit>& hit) -> Eigen::Vector3f {
    return hit ? Shade(*hit, options.shadows) : scene_.background;
  };
  // Motion blur: one camera pose per colour sample.
  const int num_samples = ss * ss;
  std::vector<Eigen::Matrix3d> sample_R;
  std::vector<Eigen::Vector3d> sample_origin;
  if (options.motion_blur) ShutterPoses(options, num_samples, &sample_R, &sample_origin);

  auto render_row = [&](int v) {
    float* depth_row = view.depth.ptr<float>(v);
    cv::Vec3f* image_row = view.image.ptr<cv::Vec3f>(v);
    for (int u = 0; u < width; ++u) {
      const std::optional<RayHit> centre = Intersect(origin, ray_direction(u, v));
      depth_row[u] = centre ? static_cast<float>(centre->t) : 0.f;
      Eigen::Vector3f sum = Eigen::Vector3f::Zero();
      if (ss == 1) {
        sum = radiance(centre);
      } else {
        for (int sy = 0; sy < ss; ++sy) {
          for (int sx = 0; sx < ss; ++sx) {
            const double du = (sx + 0.5) / ss - 0.5, dv = (sy + 0.5) / ss - 0.5;
            if (options.motion_blur) {
              // The time of a sample is decorrelated from its position in the pixel (a
              // per-pixel rotation of the order), so the blur shows no pattern.
              const int k = (sy * ss + sx + 3 * u + 5 * v) % num_samples;
              const Eigen::Vector3d d =
                  sample_R[k] * Eigen::Vector3d((u + du - cx) / fx, (v + dv - cy) / fy, 1.0);
              sum += radiance(Intersect(sample_origin[k], d));
            } else {
              sum += radiance(Intersect(origin, ray_direction(u + du, v + dv)));
            }
          }
        }
        sum /= static_cast<float>(ss * ss);
      }
      const double r2 = ((u - cx) * (u - cx) + (v - cy) * (v - cy)) / corner2;
      const float gain = static_cast<float>(options.exposure * (1.0 - options.vignetting * r2));
      image_row[u] =
          SensorPixel(sum, gain, inv_gamma, options, (static_cast<uint64_t>(v) * width + u) * 3);
    }
  };

  ForEachRow(config_.num_threads, height, render_row);
  return view;
}

std::pair<double, double> SceneRenderer::EstimateDepthRange(
    const PinholeCamera& camera, const std::vector<Eigen::Isometry3d>& T_world_cams,
    int grid) const {
  double lo = std::numeric_limits<double>::infinity(), hi = 0;
  const int n = std::max(2, grid);
  for (const Eigen::Isometry3d& T : T_world_cams) {
    for (int iy = 0; iy < n; ++iy) {
      for (int ix = 0; ix < n; ++ix) {
        const double u = ix * (camera.width() - 1.0) / (n - 1);
        const double v = iy * (camera.height() - 1.0) / (n - 1);
        const Eigen::Vector3d d = T.linear() * Eigen::Vector3d((u - camera.cx()) / camera.fx(),
                                                               (v - camera.cy()) / camera.fy(), 1);
        const auto hit = Intersect(T.translation(), d);
        if (!hit) continue;
        lo = std::min(lo, hit->t);
        hi = std::max(hi, hit->t);
      }
    }
  }
  if (!(hi > 0)) return {0.0, 0.0};
  return {lo, hi};
}

}  // namespace adaptive_mvs
