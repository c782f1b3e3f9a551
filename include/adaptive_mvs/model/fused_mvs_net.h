// The fast inference path: an inference-only copy of an AdaptiveMvsNet's depth network that
// computes the same depth and confidence several times faster on CPU (docs/PERFORMANCE.md, "The
// two paths"). What makes it fast:
//   - the cost volume is fused: one CPU kernel samples every source straight into the variance
//     (FusedVarianceCostVolume, model/cost_volume.h), and the volume and the first 3D layer are
//     computed together in slices of a few hypotheses, so that the 32-channel volume is never
//     held whole;
//   - every 3D convolution runs through oneDNN directly, the transposed ones as the 8 ordinary
//     convolutions of their output parities (model/conv3d_kernels.h), where LibTorch would pick
//     its slow im2col kernels.
// Each BatchNorm is folded into the convolution before it (running statistics, as in eval mode),
// so that each layer is one convolution with bias plus an in-place ReLU; the skip connections
// of the regularisation are added in place. Same depth regression and refinement code as the
// reference path (MvsNetImpl::forward in eval mode), which stays the reference: tests hold the
// two to the same depth (coarse and refined) within 1e-4 of the depth range.
//
// A FusedMvsNet is a snapshot: after the model's weights change (online adaptation), build it
// again (cheap: a pass over about 0.3 M weights).
#pragma once

#include <string>
#include <vector>

#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

struct FoldedConv {
  torch::Tensor weight, bias;                     // BatchNorm folded in
  int64_t stride = 1, padding = 1, dilation = 1;  // dilation: 2D only
  bool transposed = false;  // ConvTranspose3d (kernel 3, stride 2, padding 1, output padding 1)
  bool relu = true;
  int dims = 2;
  // Transposed only, when set: the 8 ordinary convolutions (kernels 1 or 2 taps per axis) of
  // its output parities, in the order (d, h, w) = 000, 001, ..., 111 (see SplitTransposed).
  std::vector<torch::Tensor> parity_weights;
  bool onednn = false;  // 3D: call oneDNN directly (model/conv3d_kernels.h) where it can run
  torch::Tensor operator()(const torch::Tensor& x) const;
};

// Rewrites a transposed 3D convolution (kernel 3, stride 2, padding 1, output padding 1) as the
// 8 ordinary convolutions of its output parities (ParityWeights, model/conv3d_kernels.h): the
// transposed convolution's arithmetic without its zero-inserted taps, and ordinary
// convolutions run in oneDNN where LibTorch's transposed one does not. Fills
// `conv.parity_weights`.
void SplitTransposed(FoldedConv& conv);

// The fast path with one of its techniques turned off, for `amvs bench` (what each one gives)
// and the equality tests; everything else uses the defaults, the fast path whole.
struct FusedMvsNetVariant {
  // Build the variance cost volume with FusedVarianceCostVolume (CPU fp32; other devices and
  // types use the reference VarianceCostVolume); false: the reference volume, BatchNorm folded
  // alone.
  bool fused_cost_volume = true;
  // Run the transposed convolutions of the 3D regularisation as 8 ordinary convolutions each
  // (SplitTransposed).
  bool split_transposed = true;
  // Call oneDNN for every 3D convolution rather than LibTorch's heuristic, which sends small
  // single volumes to its slow im2col kernel (model/conv3d_kernels.h).
  bool onednn_3d = true;
  // With the fused cost volume: build the variance volume and run the first 3D layer on it in
  // slices of this many hypotheses (plus one on either side for the 3x3x3 kernel), so that the
  // 32-channel volume is never held whole: at 320x256/D=64 it is 42 MB, and both the kernel and
  // oneDNN run several times slower once it no longer fits the caches. 0: the whole volume;
  // -1: automatic, 8 hypotheses per slice at a 80x64 feature grid (320x256 input), fewer for
  // larger grids, so that a slice stays near 5 MB.
  int64_t depth_chunk = -1;
  // Run the model's refinement when it has one (MvsNetConfig::refine); false: the coarse depth
  // only, as a model without it (for timing the refinement's cost).
  bool refine = true;
};

// Seconds spent per stage of the last forward pass (CPU; for `amvs bench`'s profile).
struct FusedMvsNetProfile {
  double cost_volume_s = 0;  // features of all views + warping + variance
  double features_s = 0;     // of which the 2D feature network (all views)
  double regularization_s = 0;
  double regression_s = 0;
  double refinement_s = 0;  // the half-resolution refinement and its confidence (0 without)
  // Per layer: conv0..conv6, conv7, conv9, conv11, prob.
  std::vector<double> regularization_layer_s;
};

class FusedMvsNet {
 public:
  // Folds `model`'s current weights (not modified; its train/eval mode does not matter).
  explicit FusedMvsNet(MvsNetImpl& model, const FusedMvsNetVariant& variant = {});
  // Depth and photometric confidence, and with the refinement depth_refined and
  // confidence_refined (no prob volume, no view synthesis). Runs without gradients; inputs as
  // MvsNetImpl::forward.
  MvsOutput forward(const MvsInput& input, FusedMvsNetProfile* profile = nullptr) const;
  // Whether forward refines (the model has a refinement and variant.refine).
  bool refines() const { return !refine_.empty(); }
  // The 3D regularisation's layers, in FusedMvsNetProfile::regularization_layer_s's order.
  const std::vector<FoldedConv>& regularization_layers() const { return cost_; }

 private:
  // With `half`, also the half-resolution features (conv4) the refinement takes as guide.
  torch::Tensor Features(const torch::Tensor& images, torch::Tensor* half = nullptr) const;
  torch::Tensor Regularize(const torch::Tensor& variance, FusedMvsNetProfile* profile) const;
  // Layers 1.. of the regularisation from the first layer's output.
  torch::Tensor RegularizeFrom(const torch::Tensor& c0, FusedMvsNetProfile* profile) const;
  torch::Tensor Layer(size_t i, const torch::Tensor& x, FusedMvsNetProfile* profile) const;
  // The fused cost volume and the first 3D layer, slice by slice (FusedMvsNetVariant::depth_chunk);
  // sets *guide to the reference's half-resolution features when refining.
  torch::Tensor ChunkedFirstLayer(const MvsInput& input, FusedMvsNetProfile* profile,
                                  torch::Tensor* guide) const;

  std::vector<FoldedConv> feature_;  // conv0..conv6, then the final conv (bias, no ReLU)
  std::vector<FoldedConv> cost_;     // conv0..conv6, conv7, conv9, conv11, prob
  std::vector<FoldedConv> refine_;   // conv0..conv2, residual (no ReLU); empty: no refinement
  FusedMvsNetVariant variant_;
};

}  // namespace adaptive_mvs
