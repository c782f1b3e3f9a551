#include <cmath>

#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

uint32_t TextureSeed(Rng& rng) { return static_cast<uint32_t>(rng.Next() >> 32); }

}  // namespace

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

Eigen::Isometry3d Pose(const Eigen::Vector3d& t, double yaw_rad) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = t;
  return T;
}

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

bool Overlaps(const std::vector<Footprint>& taken, const Footprint& f, double gap) {
  for (const Footprint& o : taken) {
    if ((o.center - f.center).norm() < o.radius + f.radius + gap) return true;
  }
  return false;
}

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

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
