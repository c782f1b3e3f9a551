// The recipes of the synthetic domains (synthetic_domains.h), one file each, and the building
// blocks they share: colours, textures, footprints, the room shell and the camera-path helpers.
// Private to src/synthetic/: the registry in synthetic_domains.cpp is the public entry.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "adaptive_mvs/synthetic/scene.h"
#include "adaptive_mvs/synthetic/scene_renderer.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"

namespace adaptive_mvs {
namespace synthetic_recipes {

// Each recipe fills the scene, the camera, the poses and the per-view render options of `s`
// from the request and the layout stream `rng`.
void BuildObjectTurntable(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s);
void BuildIndoorRoom(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s);
void BuildOutdoorFacades(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s);
void BuildLowLightNoisy(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s);
void BuildWarehouseAisle(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s);
void BuildKitchenClutter(const SyntheticSequenceRequest& r, Rng& rng, SyntheticSequence* s);

// Realism for training corpora (SyntheticSequenceRequest::realism, photo_share). It runs after
// the domain's recipe on its own random stream (seeded by `seed`), so the layout and the path
// of a seed are the same with and without it.
void ApplyRealism(const SyntheticSequenceRequest& r, double photo_share, uint64_t seed,
                  SyntheticSequence* s);

constexpr double kDegToRad = M_PI / 180.0;

// Linear RGB from hue (degrees), saturation and value.
Eigen::Vector3f Hsv(double h, double s, double v);
Eigen::Vector3f Mix3(const Eigen::Vector3f& a, const Eigen::Vector3f& b, double t);
// A translation with a turn of yaw_rad about +z.
Eigen::Isometry3d Pose(const Eigen::Vector3d& t, double yaw_rad = 0);
// A texture of the given kind, colours and scale; its seed is drawn from `rng`.
Texture MakeTexture(TextureKind kind, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                    double scale, Rng& rng);
// Busy, colourful, fine-scale textures: the object-centric case (DTU-like).
Texture ObjectTexture(Rng& rng);
// Wood, painted, checked or striped furniture.
Texture FurnitureTexture(Rng& rng);

// A disc on the floor plan that an object takes.
struct Footprint {
  Eigen::Vector2d center;
  double radius;
};
// Whether `f` comes closer than `gap` to one of `taken`.
bool Overlaps(const std::vector<Footprint>& taken, const Footprint& f, double gap);

// Furniture against the walls of a room with half extents (hx, hy) centred at the origin:
// boxes whose back touches a wall, kept apart by footprints.
void AddWallFurniture(Rng& rng, double hx, double hy, int count, double max_depth,
                      double max_height, const std::function<Texture(Rng&)>& texture,
                      std::vector<Footprint>* taken, Scene* scene);

// A closed room seen from inside, centred above the origin with its floor at z = 0.
struct RoomShell {
  double hx = 0, hy = 0;  // half extents along x and y
  double height = 0;
};
struct Interval {
  double lo, hi;
};
// Draws the half extents along x, then along y, then the height, each uniform in its interval.
RoomShell DrawRoomShell(Rng& rng, Interval hx, Interval hy, Interval height);
// The textures of the room's faces, asked for in the order of Primitive::face_textures: the
// four walls (-x, +x, -y, +y), the floor, the ceiling.
struct RoomShellTextures {
  std::function<Texture()> wall, floor, ceiling;
};
// Adds the room as one inside-out box named `name` and returns it, as it lies in the scene.
Primitive& AddRoomShell(const RoomShell& room, const RoomShellTextures& textures,
                        const std::string& name, Scene* scene);

// Frames of a 30 Hz path that give the request's views at its frame stride.
double SequenceFrames(const SyntheticSequenceRequest& r);
// Keeps every k-th pose of a 30 Hz path as the views, with their neighbouring frames (the
// shutter interval of motion blur).
void KeepEveryKth(const std::vector<Eigen::Isometry3d>& poses, int k, SyntheticSequence* s);
// Render options with the request's supersampling, the rest at their defaults.
RenderOptions BaseOptions(const SyntheticSequenceRequest& r);

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
