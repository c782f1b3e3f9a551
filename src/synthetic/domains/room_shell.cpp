#include <string>
#include <vector>

#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {

RoomShell DrawRoomShell(Rng& rng, Interval hx, Interval hy, Interval height) {
  RoomShell room;
  room.hx = rng.Uniform(hx.lo, hx.hi);
  room.hy = rng.Uniform(hy.lo, hy.hi);
  room.height = rng.Uniform(height.lo, height.hi);
  return room;
}

Primitive& AddRoomShell(const RoomShell& room, const RoomShellTextures& textures,
                        const std::string& name, Scene* scene) {
  std::vector<Texture> faces;
  for (int i = 0; i < 4; ++i) faces.push_back(textures.wall());
  faces.push_back(textures.floor());
  faces.push_back(textures.ceiling());
  scene->primitives.push_back(
      MakeRoom(Pose({0, 0, room.height / 2}), {room.hx, room.hy, room.height / 2}, faces, name));
  return scene->primitives.back();
}

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
