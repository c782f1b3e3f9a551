// The variance cost volume of MVSNet, in its two implementations: the reference, which warps
// every source's features into a [B,32,D,h,w] volume with grid_sampler (PlaneSweepWarp) and
// lets autograd differentiate it, and the fused CPU kernel, which samples every source straight
// into the variance and has its own backward. The reference network (model/mvs_net.h) uses the
// reference without gradients and the fused kernel while gradients are recorded (unless
// TrainingKernels::fused_cost_volume is off); the fast inference network
// (model/fused_mvs_net.h) uses the fused kernel in depth slices. Tests hold the two to each
// other (forward and gradient): test/model/fused_mvs_net_test.cpp.
#pragma once

#include <functional>

#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

// The 2D features of one view: [B,3,H,W] -> [B,C,H/4,W/4] (C = 32 for the network).
using FeatureFunction = std::function<torch::Tensor(const torch::Tensor&)>;

// The variance over views [B,C,D,h,w] of every view's features (`features`) warped onto the
// reference's fronto-parallel planes at input.depth_values, accumulated one source at a time
// (in place without gradients: never N warped volumes at once). Any device and type.
torch::Tensor VarianceCostVolume(const MvsInput& input, const FeatureFunction& features);

// The same volume without a warped volume per source: one CPU kernel samples every source
// feature bilinearly per hypothesis and pixel and adds it straight into the running sum and sum
// of squares (zero padding, align-corners sampling, points behind the source camera skipped:
// the reference's semantics). CPU fp32 only; anything else falls back to VarianceCostVolume.
// Without gradients the result has channels-last strides (the fast path's layout); while
// gradients are recorded it is contiguous and an autograd node with its own backward: the
// gradient of the variance scattered straight into the features through the same bilinear
// taps, so that training holds neither a warped volume per source nor the products of their
// backward. It is first-order only (its backward is not differentiable again).
torch::Tensor FusedVarianceCostVolume(const MvsInput& input, const FeatureFunction& features);

}  // namespace adaptive_mvs
