// The fast inference path: an inference-only copy of an AdaptiveMvsNet's depth network with
// every BatchNorm folded into the convolution before it (running statistics, as in eval mode),
// so that each layer is one convolution with bias plus an in-place ReLU, and the skip
// connections of the cost regularisation are added in place. Same cost volume and depth
// regression code as the reference path (MvsNetImpl::forward in eval mode), which stays the
// reference: tests hold the two to the same depth within 1e-4 of the depth range.
//
// A FoldedMvsNet is a snapshot: after the model's weights change (online adaptation), fold
// again (cheap: a pass over about 0.3 M weights).
#pragma once

#include <string>
#include <vector>

#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

struct FoldedConv {
  torch::Tensor weight, bias;  // BatchNorm folded in
  int64_t stride = 1, padding = 1;
  bool transposed = false;  // ConvTranspose3d (stride 2, output padding 1)
  bool relu = true;
  int dims = 2;
  torch::Tensor operator()(const torch::Tensor& x) const;
};

struct FoldedInferenceOptions {
  // Run the 3D regularisation on channels-last (NDHWC) volumes; oneDNN's preferred layout.
  bool channels_last = true;
  // Build the variance cost volume with FusedVarianceCostVolume (CPU fp32; other devices and
  // types use the reference VarianceCostVolume).
  bool fused_cost_volume = true;
};

// The variance cost volume of VarianceCostVolume (model/mvs_net.h) without a warped volume per
// source: one CPU kernel samples every source feature bilinearly per hypothesis and pixel and
// adds it straight into the running sum and sum of squares (zero padding, align-corners
// sampling, points behind the source camera skipped: the reference's semantics). CPU fp32
// only (the result has channels-last strides); anything else falls back to VarianceCostVolume.
torch::Tensor FusedVarianceCostVolume(const MvsInput& input, const FeatureFunction& features);

// Seconds spent per stage of the last forward pass (CPU; for `amvs bench`'s profile).
struct FoldedProfile {
  double cost_volume_s = 0;  // features of all views + warping + variance
  double features_s = 0;     // of which the 2D feature network (all views)
  double regularization_s = 0;
  double regression_s = 0;
};

class FoldedMvsNet {
 public:
  // Folds `model`'s current weights (not modified; its train/eval mode does not matter).
  explicit FoldedMvsNet(MvsNetImpl& model, FoldedInferenceOptions options = {});
  // Depth and photometric confidence (no prob volume, no view synthesis). Runs without
  // gradients; inputs as MvsNetImpl::forward.
  MvsOutput forward(const MvsInput& input, FoldedProfile* profile = nullptr) const;

 private:
  torch::Tensor Features(const torch::Tensor& images) const;
  torch::Tensor Regularize(const torch::Tensor& variance) const;

  std::vector<FoldedConv> feature_;  // conv0..conv6, then the final conv (bias, no ReLU)
  std::vector<FoldedConv> cost_;     // conv0..conv6, conv7, conv9, conv11, prob
  FoldedInferenceOptions options_;
};

}  // namespace adaptive_mvs
