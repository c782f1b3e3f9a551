// Differentiable warping between views (LibTorch). Tensors stay on the device of their inputs,
// which must share one device. Geometry is computed in the cameras' dtype; features and images
// may be of lower precision (fp16 on CUDA) and are sampled in their own dtype. Sampling follows
// grid_sample with align_corners=true: pixel centre u maps to u / ((W - 1) / 2) - 1.
#pragma once

#include <ATen/core/Tensor.h>

#include <Eigen/Geometry>
#include <vector>

#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

// Plane-sweep warp of source feature maps into the reference view, one fronto-parallel plane
// (in the reference camera) per depth hypothesis. Differentiable in the features.
//   src_features [B,C,Hs,Ws], K_ref [B,3,3] (at the reference map size HxW), K_src [B,3,3]
//   (at Hs x Ws), T_src_ref [B,4,4], depths [B,D] or per-pixel [B,D,H,W]
//   -> [B,C,D,H,W]; samples outside the source map are 0.
// H and W are given by `ref_height`, `ref_width` (usually Hs, Ws).
at::Tensor PlaneSweepWarp(const at::Tensor& src_features, const at::Tensor& K_ref,
                          const at::Tensor& K_src, const at::Tensor& T_src_ref,
                          const at::Tensor& depths, int64_t ref_height, int64_t ref_width);

struct InverseWarpResult {
  at::Tensor warped;    // [B,C,H,W] source image sampled at the reference pixels' projections
  at::Tensor in_image;  // [B,1,H,W] 1 where the projection is in front of the source camera and
                        // inside the source image, else 0 (C_proj of docs/TRAINING.md)
};

// Inverse warping of a source image into the reference view with a per-pixel reference depth.
// Differentiable in the depth (through the sampling grid) and in the source image.
//   src_image [B,C,Hs,Ws], depth_ref [B,1,H,W] (z-depth), K_ref [B,3,3], K_src [B,3,3],
//   T_src_ref [B,4,4].
InverseWarpResult InverseWarp(const at::Tensor& src_image, const at::Tensor& depth_ref,
                              const at::Tensor& K_ref, const at::Tensor& K_src,
                              const at::Tensor& T_src_ref);

// Intrinsics [...,3,3] for a grid `factor` times the size of theirs (1/4: the stride-4 feature
// grid, whose pixel j sits on input pixel 4j): fx, fy, cx and cy scaled, a new tensor.
at::Tensor ScaledIntrinsics(const at::Tensor& K, double factor);

// Conversions to batch-of-one tensors ([1,3,3], [1,4,4]) in the given dtype, on the CPU; move
// them with .to(device).
at::Tensor IntrinsicsTensor(const PinholeCamera& camera, at::ScalarType dtype);
at::Tensor PoseTensor(const Eigen::Isometry3d& T, at::ScalarType dtype);
// Depth hypotheses as [1,D].
at::Tensor DepthsTensor(const std::vector<double>& depths, at::ScalarType dtype);

}  // namespace adaptive_mvs
