// Multi-view geometric consistency of depth maps (MVSNet's fusion test), shared by the offline
// fusion and the incremental map.
//
// A reference pixel (u, v) with depth d is lifted to the world, projected into a neighbour,
// the neighbour's depth is sampled there (bilinear when the four surrounding depths are valid,
// else the nearest one), that point is projected back into the reference. The neighbour agrees
// when the reprojection lands within `max_reprojection_px` of (u, v) (pixels of the reference
// depth map) and the reprojected depth differs from d by less than `max_relative_depth` * d.
// The fused depth is the mean of d and the agreeing reprojected depths.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/fusion/point_cloud.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

// One depth map with everything the consistency test and the back-projection need.
struct DepthView {
  int id = -1;
  cv::Mat depth;         // CV_32FC1 z-depth; <= 0 or non-finite = invalid
  cv::Mat confidence;    // CV_32FC1 in [0, 1], same size as depth; empty = 1 everywhere
  cv::Mat colors;        // CV_8UC3 RGB at the depth map's resolution; empty = no colour
  PinholeCamera camera;  // intrinsics AT THE DEPTH MAP'S RESOLUTION (see CameraForDepthMap)
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  int image_width = 0, image_height = 0;  // of the image `colors` came from; 0 = none (info)

  // Throws InputError(source, ...) for a wrong type, empty depth, or a confidence / colour /
  // camera size that differs from the depth map's.
  void Check(const std::string& source) const;
};

struct ConsistencyConfig {
  double max_reprojection_px = 1.0;  // --reproj-px
  double max_relative_depth = 0.01;  // --rel-depth
  int min_consistent_views = 3;      // --min-views (agreeing neighbours; 0 = no test)
  double min_confidence = 0.8;       // --conf: keep confidence > this (strictly)
  int num_threads = 0;               // 0 = hardware concurrency

  // Throws InputError naming the bad field: as `names` call it where they do (a tool's flags,
  // an outer config's fields), else as ConsistencyConfigFields() does.
  void Validate(const ConfigFieldNamer& names = {}) const;
};

// The fields of ConsistencyConfig under its members' names.
const std::vector<ConfigField<ConsistencyConfig>>& ConsistencyConfigFields();

struct ConsistencyResult {
  cv::Mat fused_depth;         // CV_32FC1, 0 where the pixel was rejected
  cv::Mat num_consistent;      // CV_32SC1, agreeing neighbours per pixel (before the min_views cut)
  long long valid_pixels = 0;  // valid depth in the reference
  long long confident_pixels = 0;  // ... and confidence > min_confidence
  long long kept_pixels = 0;       // ... and >= min_consistent_views agreeing neighbours
};

// Thread-safe (pure function of its arguments). Neighbours must pass DepthView::Check.
ConsistencyResult CheckConsistency(const DepthView& reference,
                                   const std::vector<const DepthView*>& neighbours,
                                   const ConsistencyConfig& config);

// How a camera given at image resolution becomes the camera of a smaller depth map.
enum class CameraScaling {
  kAuto,    // kStride when image size = k * depth size for an integer k, else kResize
  kStride,  // PinholeCamera::ScaledForStride(k): depth pixel j sits on image pixel k * j
            // (MVSNet and `amvs infer`, which predict at 1/4 with strided convolutions)
  kResize,  // PinholeCamera::Resized: pixel centres scale as in cv::resize
};
// Parses "auto" / "stride" / "resize"; throws InputError(option, ...) otherwise.
CameraScaling ParseCameraScaling(const std::string& text, const std::string& option);

// The intrinsics of a depth_width x depth_height map computed from an image whose camera is
// `image_camera`. Throws InputError(source, ...) when kStride is asked for a non-integer ratio
// or when the depth map is larger than the image.
PinholeCamera CameraForDepthMap(const PinholeCamera& image_camera, int depth_width,
                                int depth_height, CameraScaling scaling, const std::string& source);

// Back-projects every pixel with fused_depth > 0 to world points with the view's colour and
// confidence and the number of agreeing views; appends to `cloud`.
void AppendFusedPoints(const DepthView& view, const ConsistencyResult& result, PointCloud* cloud);

}  // namespace adaptive_mvs
