// Ray caster for analytic scenes: colour images with Lambertian + ambient shading and a simple
// camera model (exposure, vignetting, gamma, sensor noise), plus exact ground-truth z-depth.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <optional>

#include "adaptive_mvs/geometry/pinhole_camera.h"
#include "adaptive_mvs/synthetic/scene.h"

namespace adaptive_mvs {

// Per-frame camera settings. The camera model is applied in this order: scene radiance ->
// vignetting -> exposure gain -> gamma encoding -> sensor noise -> clamp to [0, 1].
struct RenderOptions {
  int supersampling = 2;     // n x n colour samples per pixel (1 = none)
  bool shadows = true;       // cast shadows from lights that have casts_shadows
  double exposure = 1.0;     // gain on the radiance
  double vignetting = 0.0;   // radiance x (1 - vignetting * r^2), r = 1 at the image corners
  double gamma = 2.2;        // encoded = linear^(1/gamma)
  double noise_sigma = 0.0;  // Gaussian read noise (std) on the encoded [0, 1] values
  double shot_noise = 0.0;   // signal-dependent noise: std += shot_noise * sqrt(value)
  uint64_t noise_seed = 0;   // noise is a function of (seed, pixel, channel) only
  // Motion blur: with it, the colour samples of a pixel are spread over the exposure, the
  // camera moving from shutter_open to shutter_close (translation interpolated, rotation
  // slerped), while the depth stays that of the frame's own pose. supersampling sets the
  // number of samples (n x n), so use 2 or more.
  bool motion_blur = false;
  Eigen::Isometry3d shutter_open = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d shutter_close = Eigen::Isometry3d::Identity();
};

struct RenderedView {
  cv::Mat image;  // CV_32FC3, RGB, [0, 1]
  cv::Mat depth;  // CV_32FC1, z-depth in metres of the ray through the pixel centre; 0 = nothing
};

struct RayHit {
  double t = 0;  // ray parameter: point = origin + t * direction (direction need not be unit)
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    // world
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // world, unit, facing the ray origin
  int primitive = -1;                                 // index into Scene::primitives
  Eigen::Vector3d view = Eigen::Vector3d::UnitZ();    // world, unit, from the origin to point
};

struct SceneRendererConfig {
  int num_threads = 0;  // 0 = hardware concurrency; the output does not depend on it
};

class SceneRenderer {
 public:
  using Config = SceneRendererConfig;

  // Validates the scene (ValidateScene) and precomputes per-primitive data.
  explicit SceneRenderer(Scene scene, Config config = {});

  // Renders one view. The ray through pixel (u, v) is ((u - cx) / fx, (v - cy) / fy, 1) in the
  // camera frame, so its hit parameter is the z-depth. Thread-safe (const, no shared state).
  RenderedView Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_world_cam,
                      const RenderOptions& options = {}) const;

  // Closest surface along origin + t * direction with t in (t_min, t_max). Thread-safe.
  std::optional<RayHit> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                  double t_min = 1e-9, double t_max = 1e300) const;

  // Linear radiance leaving `hit` towards the ray's origin (albedo x (ambient + lights), plus
  // highlights and reflections of shiny primitives), before the camera model.
  Eigen::Vector3f Shade(const RayHit& hit, bool shadows = true) const;

  // z-depth range seen from these cameras, from a sparse grid of `grid` x `grid` rays per view;
  // {0, 0} when no ray hits anything.
  std::pair<double, double> EstimateDepthRange(const PinholeCamera& camera,
                                               const std::vector<Eigen::Isometry3d>& T_world_cams,
                                               int grid = 24) const;

  const Scene& scene() const { return scene_; }

 private:
  struct Prepared {
    Eigen::Matrix3d R_object_world;
    Eigen::Vector3d t_object_world;
    Eigen::Vector3d bound_center;  // world bounding sphere, for a cheap early reject
    double bound_radius2 = 0;
  };

  bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                double t_max) const;
  Eigen::Vector3f ShadeSurface(const RayHit& hit, bool shadows, bool reflections) const;

  Scene scene_;
  Config config_;
  std::vector<Prepared> prepared_;
};

}  // namespace adaptive_mvs
