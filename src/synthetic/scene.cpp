#include "adaptive_mvs/synthetic/scene.h"

#include <algorithm>
#include <cmath>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/synthetic/photo_textures.h"

namespace adaptive_mvs {
namespace {

uint64_t Mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// One finalizer round over a combined key: enough mixing for texture noise, and the lattice
// hash dominates the cost of a textured sample.
uint64_t HashLattice(int64_t x, int64_t y, int64_t z, uint32_t seed) {
  return Mix64(static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ULL ^
               static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4FULL ^
               static_cast<uint64_t>(z) * 0x165667B19E3779F9ULL ^
               (static_cast<uint64_t>(seed) << 32 | seed));
}

// In [-1, 1].
double LatticeValue(int64_t x, int64_t y, int64_t z, uint32_t seed) {
  return static_cast<double>(HashLattice(x, y, z, seed) >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

// Quintic fade: C2-continuous, so shading of the noise has no lattice creases.
double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }

double Lerp(double a, double b, double t) { return a + (b - a) * t; }

Eigen::Vector3f Mix(const Eigen::Vector3f& a, const Eigen::Vector3f& b, double t) {
  const float w = static_cast<float>(std::clamp(t, 0.0, 1.0));
  return a * (1.f - w) + b * w;
}

// The two coordinates of p spanning the plane most orthogonal to n, the second one "up"
// (z for walls, y for floors), so bricks lie in rows along the floor.
Eigen::Vector2d PlanarCoordinates(const Eigen::Vector3d& p, const Eigen::Vector3d& n) {
  const Eigen::Vector3d a = n.cwiseAbs();
  if (a.z() >= a.x() && a.z() >= a.y()) return {p.x(), p.y()};
  if (a.x() >= a.y()) return {p.y(), p.z()};
  return {p.x(), p.z()};
}

// Per-cell brightness factor around 1.
double CellJitter(int64_t i, int64_t j, uint32_t seed, double variation) {
  return 1.0 + variation * LatticeValue(i, j, 7, seed ^ 0xA5A5u);
}

double Detail(const Texture& t, const Eigen::Vector3d& p) {
  if (t.detail <= 0) return 1.0;
  // A finer scale than the pattern so that large cells still carry matchable texture.
  return 1.0 + t.detail * Fbm(p * (4.0 / t.scale), std::clamp(t.octaves, 1, 3), t.roughness,
                              t.seed ^ 0x51u, false);
}

}  // namespace

uint64_t Rng::Next() {
  state_ += 0x9E3779B97F4A7C15ULL;
  return Mix64(state_);
}

double Rng::Uniform() { return static_cast<double>(Next() >> 11) / 9007199254740992.0; }

int Rng::UniformInt(int lo, int hi) {
  if (hi <= lo) return lo;
  const uint64_t span = static_cast<uint64_t>(hi - lo) + 1;
  return lo + static_cast<int>(Next() % span);
}

double Rng::Normal() {
  // Box-Muller; one value per call keeps the state sequence simple to reason about.
  const double u1 = std::max(Uniform(), 1e-300), u2 = Uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

uint64_t HashSeed(uint64_t seed, uint64_t index) {
  return Mix64(Mix64(seed ^ 0x6A09E667F3BCC909ULL) + index * 0x9E3779B97F4A7C15ULL);
}

double ValueNoise(const Eigen::Vector3d& p, uint32_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int64_t x = static_cast<int64_t>(fx), y = static_cast<int64_t>(fy),
                z = static_cast<int64_t>(fz);
  const double tx = Fade(p.x() - fx), ty = Fade(p.y() - fy), tz = Fade(p.z() - fz);
  double c[2][2];
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      c[dz][dy] = Lerp(LatticeValue(x, y + dy, z + dz, seed),
                       LatticeValue(x + 1, y + dy, z + dz, seed), tx);
    }
  }
  return Lerp(Lerp(c[0][0], c[0][1], ty), Lerp(c[1][0], c[1][1], ty), tz);
}

double GradientNoise(const Eigen::Vector3d& p, uint32_t seed) {
  // The 12 edge directions of a cube: no axis is preferred and no normalisation is needed.
  static const double kGrad[12][3] = {{1, 1, 0}, {-1, 1, 0}, {1, -1, 0}, {-1, -1, 0},
                                      {1, 0, 1}, {-1, 0, 1}, {1, 0, -1}, {-1, 0, -1},
                                      {0, 1, 1}, {0, -1, 1}, {0, 1, -1}, {0, -1, -1}};
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int64_t x = static_cast<int64_t>(fx), y = static_cast<int64_t>(fy),
                z = static_cast<int64_t>(fz);
  const double rx = p.x() - fx, ry = p.y() - fy, rz = p.z() - fz;
  double c[2][2][2];
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const double* g = kGrad[HashLattice(x + dx, y + dy, z + dz, seed) % 12];
        c[dz][dy][dx] = g[0] * (rx - dx) + g[1] * (ry - dy) + g[2] * (rz - dz);
      }
    }
  }
  const double tx = Fade(rx), ty = Fade(ry), tz = Fade(rz);
  const double v0 = Lerp(Lerp(c[0][0][0], c[0][0][1], tx), Lerp(c[0][1][0], c[0][1][1], tx), ty);
  const double v1 = Lerp(Lerp(c[1][0][0], c[1][0][1], tx), Lerp(c[1][1][0], c[1][1][1], tx), ty);
  // The raw range is about [-1, 1] already; clamp the rare excursions.
  return std::clamp(Lerp(v0, v1, tz), -1.0, 1.0);
}

double Fbm(const Eigen::Vector3d& p, int octaves, double gain, uint32_t seed, bool gradient) {
  double sum = 0, amplitude = 1, norm = 0, frequency = 1;
  for (int i = 0; i < std::max(1, octaves); ++i) {
    // A per-octave offset keeps the lattices of the octaves from lining up at the origin.
    const Eigen::Vector3d q = p * frequency + Eigen::Vector3d(17.3, 41.9, 5.7) * i;
    const uint32_t s = seed + 1013u * static_cast<uint32_t>(i);
    sum += amplitude * (gradient ? 1.6 * GradientNoise(q, s) : ValueNoise(q, s));
    norm += amplitude;
    amplitude *= gain;
    frequency *= 2.0;
  }
  return std::clamp(sum / norm, -1.0, 1.0);
}

Eigen::Vector3f EvaluateTexture(const Texture& t, const Eigen::Vector3d& p,
                                const Eigen::Vector3d& n) {
  const double scale = t.scale > 0 ? t.scale : 1.0;
  Eigen::Vector3f albedo = t.color_a;
  switch (t.kind) {
    case TextureKind::kSolid:
      albedo = t.color_a;
      break;
    case TextureKind::kChecker: {
      const Eigen::Vector2d q = PlanarCoordinates(p, n) / scale;
      const int64_t i = static_cast<int64_t>(std::floor(q.x()));
      const int64_t j = static_cast<int64_t>(std::floor(q.y()));
      albedo = ((i + j) & 1) ? t.color_b : t.color_a;
      albedo *= static_cast<float>(CellJitter(i, j, t.seed, t.cell_variation));
      break;
    }
    case TextureKind::kStripes: {
      const double s = p.dot(t.axis.normalized()) / scale;
      albedo = (s - std::floor(s)) < 0.5 ? t.color_a : t.color_b;
      break;
    }
    case TextureKind::kValueNoise:
    case TextureKind::kGradientNoise: {
      const bool gradient = t.kind == TextureKind::kGradientNoise;
      const double v = Fbm(p / scale, t.octaves, t.roughness, t.seed, gradient);
      albedo = Mix(t.color_a, t.color_b, 0.5 + 0.5 * v);
      break;
    }
    case TextureKind::kBricks: {
      const Eigen::Vector2d q = PlanarCoordinates(p, n);
      const double length = scale, height = scale / 2.5;
      const double row_f = q.y() / height;
      const int64_t row = static_cast<int64_t>(std::floor(row_f));
      const double col_f = q.x() / length + ((row & 1) ? 0.5 : 0.0);
      const int64_t col = static_cast<int64_t>(std::floor(col_f));
      const double fy = (row_f - std::floor(row_f)) * height;
      const double fx = (col_f - std::floor(col_f)) * length;
      const double m = t.mortar * height;
      const bool mortar = fy < m || fx < m;
      albedo = mortar ? t.color_b
                      : Eigen::Vector3f(t.color_a * static_cast<float>(CellJitter(
                                                        col, row, t.seed, t.cell_variation)));
      break;
    }
    case TextureKind::kMarble: {
      const double turbulence = Fbm(p / scale, std::max(2, t.octaves), t.roughness, t.seed, true);
      const double s = p.dot(t.axis.normalized()) / scale + 2.5 * turbulence;
      const double v = std::pow(0.5 + 0.5 * std::sin(2 * M_PI * s), 3.0);
      albedo = Mix(t.color_a, t.color_b, v);
      break;
    }
    case TextureKind::kWindows: {
      const Eigen::Vector2d q = PlanarCoordinates(p, n) / scale;
      const int64_t i = static_cast<int64_t>(std::floor(q.x()));
      const int64_t j = static_cast<int64_t>(std::floor(q.y()));
      const double fx = q.x() - std::floor(q.x()), fy = q.y() - std::floor(q.y());
      const double m = std::clamp(t.mortar, 0.02, 0.45);
      const bool pane = fx > m && fx < 1 - m && fy > m * 1.4 && fy < 1 - m * 0.6;
      if (pane) {
        // Glass reflects the sky and the street differently per pane.
        albedo = t.color_b * static_cast<float>(CellJitter(i, j, t.seed, 2.5 * t.cell_variation));
        albedo *= static_cast<float>(0.8 + 0.4 * fy);
      } else {
        albedo = t.color_a;
      }
      break;
    }
    case TextureKind::kPhoto: {
      if (!t.photo) break;
      const Eigen::Vector2d q = Eigen::Rotation2Dd(t.photo_rotation) * PlanarCoordinates(p, n);
      // v grows downwards in the picture and "up" is the second planar axis.
      const Eigen::Vector2d uv(q.x() / scale + t.photo_offset.x(),
                               -q.y() / scale + t.photo_offset.y());
      albedo = t.photo->Sample(uv.x(), uv.y()).cwiseProduct(t.color_a);
      break;
    }
  }
  albedo *= static_cast<float>(Detail(t, p));
  return albedo.cwiseMax(0.f).cwiseMin(1.f);
}

Primitive MakeQuad(const Eigen::Isometry3d& T_world_object, double half_width, double half_height,
                   const Texture& texture, const std::string& name) {
  Primitive p;
  p.kind = PrimitiveKind::kQuad;
  p.T_world_object = T_world_object;
  p.half_extents = {half_width, half_height, 0};
  p.texture = texture;
  p.name = name;
  return p;
}

Primitive MakeBox(const Eigen::Isometry3d& T_world_object, const Eigen::Vector3d& half_extents,
                  const Texture& texture, const std::string& name) {
  Primitive p;
  p.kind = PrimitiveKind::kBox;
  p.T_world_object = T_world_object;
  p.half_extents = half_extents;
  p.texture = texture;
  p.name = name;
  return p;
}

Primitive MakeRoom(const Eigen::Isometry3d& T_world_object, const Eigen::Vector3d& half_extents,
                   const std::vector<Texture>& face_textures, const std::string& name) {
  Primitive p = MakeBox(T_world_object, half_extents,
                        face_textures.empty() ? Texture{} : face_textures.front(), name);
  p.inside_out = true;
  p.casts_shadows = false;
  p.face_textures = face_textures;
  return p;
}

Primitive MakeSphere(const Eigen::Vector3d& center, double radius, const Texture& texture,
                     const std::string& name) {
  Primitive p;
  p.kind = PrimitiveKind::kSphere;
  p.T_world_object = Eigen::Isometry3d::Identity();
  p.T_world_object.translation() = center;
  p.half_extents = {radius, radius, radius};
  p.texture = texture;
  p.name = name;
  return p;
}

Primitive MakeCylinder(const Eigen::Isometry3d& T_world_object, double radius, double half_height,
                       const Texture& texture, const std::string& name) {
  Primitive p;
  p.kind = PrimitiveKind::kCylinder;
  p.T_world_object = T_world_object;
  p.half_extents = {radius, radius, half_height};
  p.texture = texture;
  p.name = name;
  return p;
}

void ValidateScene(const Scene& scene) {
  for (size_t i = 0; i < scene.primitives.size(); ++i) {
    const Primitive& p = scene.primitives[i];
    const std::string who = "primitive " + std::to_string(i) + " ('" + p.name + "')";
    const Eigen::Vector3d& h = p.half_extents;
    const bool flat = p.kind == PrimitiveKind::kQuad;
    const bool round = p.kind == PrimitiveKind::kSphere;
    if (!h.allFinite() || !(h.x() > 0) || (!round && !(h.y() > 0)) ||
        (!flat && !round && !(h.z() > 0))) {
      throw InputError("scene", who + " has a non-positive or non-finite size");
    }
    const Eigen::Matrix3d R = p.T_world_object.linear();
    if (!p.T_world_object.matrix().allFinite() ||
        (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
        R.determinant() < 0) {
      throw InputError("scene", who + " has a pose that is not a rigid transform");
    }
    if (!p.face_textures.empty() && p.face_textures.size() != 6) {
      throw InputError("scene", who + " has " + std::to_string(p.face_textures.size()) +
                                    " face textures; give none or six (-x +x -y +y -z +z)");
    }
  }
}

}  // namespace adaptive_mvs
