// Named synthetic domains: families of random scenes that differ in texture statistics,
// lighting, geometry and camera motion, so that adaptation from one domain to another can be
// measured with exact ground truth. A domain + seed fixes the scene layout, the camera path and
// the per-frame camera settings completely.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "adaptive_mvs/data/scene.h"
#include "adaptive_mvs/data/scene_renderer.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

struct SyntheticDomainInfo {
  std::string name;
  std::string description;  // one line
};

// The domains, in a fixed order: object-turntable, indoor-room, outdoor-facades, low-light-noisy,
// warehouse-aisle (the last two are held out of the default weights' training).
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
};

struct SyntheticSequence {
  std::string domain;
  uint64_t seed = 0;
  std::string name;  // "<domain>_<seed>"
  Scene scene;
  PinholeCamera camera;                        // the same for every view
  std::vector<Eigen::Isometry3d> T_world_cam;  // one per view
  std::vector<RenderOptions> render_options;   // one per view
  // z-depth range the cameras see (sparse rays per view, 5 % margin); the exporters refine it
  // from the rendered depth.
  double depth_min = 0, depth_max = 0;
};

// Throws InputError for an unknown domain (listing the valid names) and for sizes out of range
// (width / height 16..8192, num_views 1..100000, frame_stride 1..1000, supersampling 1..8).
// Deterministic: the same request gives the same sequence.
SyntheticSequence BuildSyntheticSequence(const SyntheticSequenceRequest& request);

}  // namespace adaptive_mvs
