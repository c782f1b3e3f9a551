// Named synthetic domains: families of random scenes that differ in texture statistics,
// lighting, geometry and camera motion, so that adaptation from one domain to another can be
// measured with exact ground truth. A domain + seed fixes the scene layout, the camera path and
// the per-frame camera settings completely.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "adaptive_mvs/geometry/pinhole_camera.h"
#include "adaptive_mvs/synthetic/scene.h"
#include "adaptive_mvs/synthetic/scene_renderer.h"

namespace adaptive_mvs {

class PhotoLibrary;  // photo_textures.h

struct SyntheticDomainInfo {
  std::string name;
  std::string description;  // one line
};

// The domains, in a fixed order: object-turntable, indoor-room, outdoor-facades, low-light-noisy,
// warehouse-aisle, kitchen-clutter (low-light-noisy and warehouse-aisle are held out of the
// default weights' training).
const std::vector<SyntheticDomainInfo>& SyntheticDomains();

struct SyntheticSequenceRequest {
  std::string domain = "object-turntable";
  uint64_t seed = 0;
  int num_views = 49;
  int width = 640;
  int height = 480;
  // Handheld and robot paths are simulated at 30 Hz; keep every frame_stride-th frame (wider
  // baselines for multi-view stereo). The orbit path ignores it.
  int frame_stride = 1;
  // >= 0 replaces the domain's sensor noise by Gaussian noise of this std (0 = noise-free).
  double noise_sigma = -1;
  int supersampling = 2;
  // Realism for training corpora, off by default so that every domain renders as it always
  // has: photographs on a share of the surfaces (photo_share), some surfaces left untextured,
  // some glossy or mirror-like, auto-exposure drift, per-sequence sensor noise, motion blur
  // (paths simulated at 30 Hz) and, on handheld and robot paths, pauses and pure rotations.
  bool realism = false;
  // Share of the textures replaced by photographs; < 0 = 0.55 with realism and 0 without.
  // Throws InputError when > 0 and the library is empty.
  double photo_share = -1;
  const PhotoLibrary* photo_library = nullptr;  // nullptr = PhotoLibrary::Installed()
};

struct SyntheticSequence {
  std::string domain;
  uint64_t seed = 0;
  std::string name;  // "<domain>_<seed>"
  Scene scene;
  PinholeCamera camera;                        // the same for every view
  std::vector<Eigen::Isometry3d> T_world_cam;  // one per view
  std::vector<RenderOptions> render_options;   // one per view
  // Paths simulated at 30 Hz: the poses one frame before and after each view, for motion blur
  // (empty for orbits, which have no time).
  std::vector<Eigen::Isometry3d> T_world_cam_prev, T_world_cam_next;
  // z-depth range the cameras see (sparse rays per view, 5 % margin); the exporters refine it
  // from the rendered depth.
  double depth_min = 0, depth_max = 0;
};

// Throws InputError for an unknown domain (listing the valid names) and for sizes out of range
// (width / height 16..8192, num_views 1..100000, frame_stride 1..1000, supersampling 1..8).
// Deterministic: the same request gives the same sequence.
SyntheticSequence BuildSyntheticSequence(const SyntheticSequenceRequest& request);

}  // namespace adaptive_mvs
