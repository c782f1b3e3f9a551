// Filling a sparse depth map's gaps with planes that its own points support.
//
// The map's consistent pixels (CheckConsistency's fused depth) sit on texture: edges, objects.
// Between them lie floors and walls without texture, where no photometric loss can tell depths
// apart and where the map has no point. Where a tile's consistent pixels lie on one plane, the
// tile's other pixels very likely lie on it too: a plane is the one surface that a spread of
// points on every side of a textureless patch all agree with.
//
// For a pinhole camera the inverse depth of a plane is affine in the pixel coordinates
// (1 / z = a u + b v + c), so a plane needs no intrinsics. The fill goes down a quadtree:
// a tile whose points all lie within max_residual (relative depth) of their least-squares
// plane, with enough points spread over it in every direction, has its empty pixels filled with
// the plane's depth; a tile that fails is split into four, down to min_tile (a sliver at the
// map's border narrower than min_tile is never filled).
#pragma once

#include <cstdint>
#include <opencv2/core/mat.hpp>

namespace adaptive_mvs {

struct PlaneFillConfig {
  int max_tile = 32;  // side of the largest tile tried, in depth pixels
  int min_tile = 8;   // smallest side a failing tile is split down to
  // Of a tile's pixels, the share that must carry a point for a fit.
  double min_share = 0.1;
  // Every point of the tile within this relative depth of the plane (0.02 = 2 %).
  double max_residual = 0.02;
  // The points' spread (standard deviation, in coordinates scaled by the tile's sides) in the
  // direction where it is least: a line of points (one edge, of any direction) does not fix a
  // plane. Points spread uniformly over the tile give 0.29.
  double min_spread = 0.15;

  void Validate() const;  // throws InputError naming the field
};

struct PlaneFillResult {
  cv::Mat depth;   // CV_32FC1: the input's points, and the planes' depth where filled; 0 = none
  cv::Mat filled;  // CV_8UC1: 255 where the depth came from a plane
  int64_t filled_pixels = 0;
  int64_t planes = 0;  // tiles filled
};

// `depth`: CV_32FC1, a pixel > 0 and finite is a point. Pure function of its arguments.
PlaneFillResult FillPlanes(const cv::Mat& depth, const PlaneFillConfig& config);

}  // namespace adaptive_mvs
