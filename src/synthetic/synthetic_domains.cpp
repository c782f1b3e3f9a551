#include "adaptive_mvs/synthetic/synthetic_domains.h"

#include <cmath>
#include <functional>

#include "adaptive_mvs/common/error.h"
#include "domains/domain_recipes.h"

namespace adaptive_mvs {
namespace {

struct DomainEntry {
  SyntheticDomainInfo info;
  std::function<void(const SyntheticSequenceRequest&, Rng&, SyntheticSequence*)> build;
};

const std::vector<DomainEntry>& Registry() {
  static const std::vector<DomainEntry> entries = {
      {{"object-turntable",
        "objects with busy colourful textures on a textured table, one key light with shadows, "
        "orbit rings at 4 elevations looking at the centre (DTU-like)"},
       synthetic_recipes::BuildObjectTurntable},
      {{"indoor-room",
        "room with brick / wallpaper / plaster walls, tiled floor, furniture and a table, lamp "
        "+ window light, handheld camera at 30 Hz (7-Scenes-like)"},
       synthetic_recipes::BuildIndoorRoom},
      {{"outdoor-facades",
        "street of building facades (windows, bricks), road, cars, trees, bright sun with hard "
        "shadows, sky = no depth, robot driving down the street"},
       synthetic_recipes::BuildOutdoorFacades},
      {{"low-light-noisy",
        "dim room with low-contrast fine textures, one weak lamp, strong sensor noise, "
        "vignetting and auto-exposure changes, low ground-robot camera"},
       synthetic_recipes::BuildLowLightNoisy},
      {{"warehouse-aisle",
        "storage hall aisle between shelves of cardboard boxes, concrete floor, corrugated "
        "walls, bright overhead lamps, shelf-scanning robot driving down the aisle and back "
        "with its camera turned to the shelves"},
       synthetic_recipes::BuildWarehouseAisle},
      {{"kitchen-clutter",
        "kitchen seen from close up by a handheld camera: counters with clutter, cabinets and "
        "shelves, table and chairs (thin legs), shiny fridge and kettle, plain walls"},
       synthetic_recipes::BuildKitchenClutter},
  };
  return entries;
}

void CheckRange(int value, int lo, int hi, const std::string& what) {
  if (value < lo || value > hi) {
    throw InputError("synthetic sequence", what + " must be between " + std::to_string(lo) +
                                               " and " + std::to_string(hi) + ", got " +
                                               std::to_string(value));
  }
}

}  // namespace

const std::vector<SyntheticDomainInfo>& SyntheticDomains() {
  static const std::vector<SyntheticDomainInfo> infos = [] {
    std::vector<SyntheticDomainInfo> v;
    for (const auto& e : Registry()) v.push_back(e.info);
    return v;
  }();
  return infos;
}

SyntheticSequence BuildSyntheticSequence(const SyntheticSequenceRequest& r) {
  const DomainEntry* entry = nullptr;
  for (const auto& e : Registry()) {
    if (e.info.name == r.domain) entry = &e;
  }
  if (!entry) {
    std::string names;
    for (const auto& e : Registry()) names += (names.empty() ? "" : ", ") + e.info.name;
    throw InputError("synthetic sequence",
                     "unknown domain '" + r.domain + "'; valid domains are: " + names);
  }
  CheckRange(r.width, 16, 8192, "image width");
  CheckRange(r.height, 16, 8192, "image height");
  CheckRange(r.num_views, 1, 100000, "the number of views");
  CheckRange(r.frame_stride, 1, 1000, "the frame stride");
  CheckRange(r.supersampling, 1, 8, "supersampling");
  if (!(r.photo_share <= 1) || std::isnan(r.photo_share)) {
    throw InputError("synthetic sequence", "the photo share must be at most 1 (< 0 = default)");
  }
  if (!std::isfinite(r.noise_sigma) || r.noise_sigma > 1) {
    throw InputError("synthetic sequence", "noise sigma must be at most 1 (values are in [0, 1])");
  }

  SyntheticSequence s;
  s.domain = r.domain;
  s.seed = r.seed;
  s.name = r.domain + "_" + std::to_string(r.seed);
  // The layout generator's stream depends on the domain too, so that seed 0 of two domains
  // does not share its random choices.
  uint64_t domain_hash = 0;
  for (const char ch : r.domain) domain_hash = HashSeed(domain_hash, static_cast<uint8_t>(ch));
  Rng rng(HashSeed(r.seed, domain_hash));
  entry->build(r, rng, &s);
  const double photo_share = r.photo_share >= 0 ? r.photo_share : (r.realism ? 0.55 : 0.0);
  if (r.realism || photo_share > 0) {
    synthetic_recipes::ApplyRealism(r, photo_share, HashSeed(r.seed ^ domain_hash, 0x5245414C), &s);
  }
  ValidateScene(s.scene);

  for (size_t i = 0; i < s.render_options.size(); ++i) {
    RenderOptions& o = s.render_options[i];
    o.noise_seed = HashSeed(r.seed ^ domain_hash, 1000003 + i);
    if (r.noise_sigma >= 0) {
      o.noise_sigma = r.noise_sigma;
      o.shot_noise = 0;
    }
  }
  const SceneRenderer renderer(s.scene, {1});
  const auto [lo, hi] = renderer.EstimateDepthRange(s.camera, s.T_world_cam, 24);
  s.depth_min = lo * 0.95;
  s.depth_max = hi * 1.05;
  return s;
}

}  // namespace adaptive_mvs
