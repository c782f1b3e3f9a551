// Analytic scene description for the synthetic renderer: textured primitives with rigid poses,
// procedural solid textures, lights and a background. World frame: z up, metres.
//
// Textures are functions of the surface point in the primitive's own frame, not of the image,
// so every view sees the same surface pattern (what multi-view stereo needs), and a texture
// moves with its object when the object is posed differently.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace adaptive_mvs {

// Platform-independent pseudo random numbers (SplitMix64). The std:: distributions are
// implementation-defined, which would make "same seed => same dataset" depend on the library.
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t Next();
  double Uniform();  // [0, 1)
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  int UniformInt(int lo, int hi);  // inclusive
  double Normal();                 // standard normal
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  uint64_t state_;
};

// Stateless 64-bit mixing, for seeds derived from (seed, index) pairs.
uint64_t HashSeed(uint64_t seed, uint64_t index);

enum class TextureKind {
  kSolid,          // color_a, modulated by `detail` noise
  kChecker,        // squares of side `scale`, color_a / color_b
  kStripes,        // period `scale` along `axis`
  kValueNoise,     // fbm of value noise, wavelength `scale`, blend color_a -> color_b
  kGradientNoise,  // fbm of gradient noise, wavelength `scale`
  kBricks,         // bricks of length `scale`, height scale / 2.5, mortar = color_b
  kMarble,         // veins along `axis`, turbulence from gradient-noise fbm
  kWindows,        // facade: wall color_a with a grid of window panes color_b, spacing `scale`
  kPhoto,          // a photograph (`photo`) `scale` metres wide, tinted by color_a, mirror-tiled
};

struct PhotoImage;  // photo_textures.h

struct Texture {
  TextureKind kind = TextureKind::kSolid;
  Eigen::Vector3f color_a{0.7f, 0.7f, 0.7f};  // albedo in [0, 1], linear RGB
  Eigen::Vector3f color_b{0.3f, 0.3f, 0.3f};
  double scale = 0.1;           // characteristic size in metres (see TextureKind)
  int octaves = 4;              // fbm octaves
  double roughness = 0.5;       // fbm amplitude gain per octave
  double detail = 0.15;         // fine fbm modulation of the patterns (keeps flat cells textured)
  double mortar = 0.1;          // bricks: mortar fraction of a brick height; windows: wall margin
  double cell_variation = 0.1;  // random brightness per brick / pane / checker cell
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();  // stripes / marble direction (object frame)
  uint32_t seed = 0;                                // decorrelates textures of the same kind
  // kPhoto: the picture, laid out in the planar coordinates of the face (see EvaluateTexture),
  // rotated by photo_rotation (radians) and shifted by photo_offset (in picture widths). A
  // kPhoto texture without a picture renders as color_a.
  std::shared_ptr<const PhotoImage> photo;
  double photo_rotation = 0;
  Eigen::Vector2d photo_offset = Eigen::Vector2d::Zero();
};

// Albedo of `texture` at p (object frame) on a surface with normal n (object frame). Planar
// patterns (checker, bricks, windows) are laid out in the two object axes most orthogonal to n,
// so a pattern never flickers with the rounding of the coordinate along the normal.
Eigen::Vector3f EvaluateTexture(const Texture& texture, const Eigen::Vector3d& p,
                                const Eigen::Vector3d& n);

// Noise primitives in [-1, 1] (exposed for tests and for procedural layouts).
double ValueNoise(const Eigen::Vector3d& p, uint32_t seed);
double GradientNoise(const Eigen::Vector3d& p, uint32_t seed);
// Sum over octaves of amplitude gain^i at frequency 2^i, normalised to about [-1, 1].
double Fbm(const Eigen::Vector3d& p, int octaves, double gain, uint32_t seed, bool gradient);

enum class PrimitiveKind {
  kQuad,      // rectangle in the object's z = 0 plane, |x| <= hx, |y| <= hy; two-sided
  kBox,       // |x| <= hx, |y| <= hy, |z| <= hz
  kSphere,    // radius = half_extents.x(), centred at the object origin
  kCylinder,  // axis = object z, radius = half_extents.x(), |z| <= half_extents.z(), capped
};

struct Primitive {
  PrimitiveKind kind = PrimitiveKind::kBox;
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  Eigen::Vector3d half_extents{0.5, 0.5, 0.5};
  // Box only: the surfaces face inwards (a room seen from inside); faces towards a viewer
  // outside are not drawn, like a doll's house.
  bool inside_out = false;
  // Rooms do not cast shadows, otherwise their walls would block every light outside them.
  bool casts_shadows = true;
  Texture texture;
  // Box only: empty, or six textures for the faces -x, +x, -y, +y, -z, +z (object frame).
  std::vector<Texture> face_textures;
  // View-dependent light, which breaks the photo-consistency multi-view stereo relies on, as
  // glossy and shiny surfaces do: a Blinn-Phong highlight of the lights (weight `specular`,
  // exponent `shininess`) and a mirror reflection of the scene (weight `reflectivity`, one
  // bounce, the reflected surface shaded without further reflections).
  float specular = 0.f;
  double shininess = 40;
  float reflectivity = 0.f;
  std::string name;
};

Primitive MakeQuad(const Eigen::Isometry3d& T_world_object, double half_width, double half_height,
                   const Texture& texture, const std::string& name = "quad");
Primitive MakeBox(const Eigen::Isometry3d& T_world_object, const Eigen::Vector3d& half_extents,
                  const Texture& texture, const std::string& name = "box");
// An inside-out box that casts no shadows; `face_textures` as Primitive::face_textures.
Primitive MakeRoom(const Eigen::Isometry3d& T_world_object, const Eigen::Vector3d& half_extents,
                   const std::vector<Texture>& face_textures, const std::string& name = "room");
Primitive MakeSphere(const Eigen::Vector3d& center, double radius, const Texture& texture,
                     const std::string& name = "sphere");
Primitive MakeCylinder(const Eigen::Isometry3d& T_world_object, double radius, double half_height,
                       const Texture& texture, const std::string& name = "cylinder");

struct DirectionalLight {
  Eigen::Vector3d direction_to_light{0, 0, 1};  // world, need not be normalised
  Eigen::Vector3f radiance{1.f, 1.f, 1.f};
  bool casts_shadows = true;
};

struct PointLight {
  Eigen::Vector3d position{0, 0, 2};
  Eigen::Vector3f intensity{1.f, 1.f, 1.f};  // irradiance at 1 m; falls off with 1 / distance^2
  bool casts_shadows = true;
};

struct Scene {
  std::vector<Primitive> primitives;
  Eigen::Vector3f ambient{0.2f, 0.2f, 0.2f};
  std::vector<DirectionalLight> directional_lights;
  std::vector<PointLight> point_lights;
  Eigen::Vector3f background{0.f, 0.f, 0.f};  // colour of rays that hit nothing (depth 0)
};

// Throws InputError (source "scene") naming the primitive for non-positive or non-finite sizes,
// a non-rigid pose, or a face_textures list that is neither empty nor six long.
void ValidateScene(const Scene& scene);

}  // namespace adaptive_mvs
