// Learned depth refinement on the half-resolution grid (optional: MvsNetConfig::refine).
//
// The cost volume predicts depth at a quarter of the input size, where an object edge smears
// over a pixel of the grid (4 input pixels) and the upsampled map blurs a box into the wall
// behind it. The refinement predicts, on the stride-2 grid (pixel i on input pixel 2 i), a
// residual to the bilinearly upsampled coarse depth from the reference image, the reference's
// half-resolution features (FeatureNet conv4, 16 channels: image context at no extra cost) and
// the upsampled photometric confidence (where the coarse depth is unsure).
//
// Scale: the depth enters and the residual leaves in inverse depth normalised to the sweep's
// range, n = (1/d - 1/d_max) / (1/d_min - 1/d_max) in [0, 1], so the same weights serve a
// kitchen at 0.5..5 m and a street at 2..50 m; the refined depth is clamped to the range.
// The last convolution starts at zero: a freshly added refinement outputs exactly the
// upsampled coarse depth, so adding it to trained weights changes nothing until it is trained.
#pragma once

#include "adaptive_mvs/model/layers.h"

namespace adaptive_mvs {

// Bilinear resampling from the stride-4 grid to the stride-2 grid: [N,C,h,w] -> [N,C,2h,2w],
// half-grid pixel i sampling the quarter grid at i / 2 (the last row and column, half a pixel
// beyond the last sample, repeat it). Differentiable.
torch::Tensor UpsampleToHalfGrid(const torch::Tensor& quarter);

// The refinement's input on the half grid.
struct RefineInputs {
  torch::Tensor depth_up;  // [B,1,2h,2w] the coarse depth upsampled (metres)
  torch::Tensor features;  // [B,21,2h,2w]: n(depth_up), image (3), guide (16), confidence (1)
};
// depth, confidence [B,h,w] on the stride-4 grid; depth_values [B,D] increasing; image
// [B,3,2h,2w] and guide [B,16,2h,2w] on the stride-2 grid.
RefineInputs PrepareRefineInputs(const torch::Tensor& depth, const torch::Tensor& confidence,
                                 const torch::Tensor& depth_values, const torch::Tensor& image,
                                 const torch::Tensor& guide);
// depth_up [B,1,2h,2w] plus residual [B,1,2h,2w] (normalised inverse depth) -> [B,2h,2w] in
// [d_0, d_{D-1}].
torch::Tensor ApplyRefineResidual(const torch::Tensor& depth_up, const torch::Tensor& residual,
                                  const torch::Tensor& depth_values);

// The confidence of the refined depth, MVSNet's photometric confidence taken at it: the coarse
// probability mass of the 4 bins around the refined depth's bin (k-1 .. k+2 for
// d_k <= d < d_{k+1}), interpolated bilinearly between the 4 coarse pixels around the
// half-grid pixel. Where the refinement snaps an edge pixel to the foreground or background
// mode it keeps the mass of that mode; a depth left between two modes (a flying pixel) gets
// little. With relative_band > 0 every bin whose inverse depth lies within relative_band of
// the refined depth's also counts, so that the confidence says the same on a narrow range with
// densely packed planes (a scene-fitted range) as on a wide one: 4 bins of 64 over 0.9..4.5 m
// span +-6 % of the depth, over 0.25..80 m +-25 % at 2 m. prob [B,D,h,w], depth_values [B,D],
// refined [B,2h,2w] -> [B,2h,2w] in [0,1]. No gradient.
constexpr double kConfidenceRelativeBand = 0.1;
torch::Tensor RefinedConfidence(const torch::Tensor& prob, const torch::Tensor& depth_values,
                                const torch::Tensor& refined,
                                double relative_band = kConfidenceRelativeBand);

class RefineNetImpl : public torch::nn::Module {
 public:
  static constexpr int64_t kInputChannels = 21;  // RefineInputs::features
  static constexpr int64_t kHidden = 32;

  RefineNetImpl();
  // Coarse depth and photometric confidence [B,h,w] (stride 4), depth_values [B,D], reference
  // image [B,3,2h,2w] and guide features [B,16,2h,2w] (stride 2) -> refined depth [B,2h,2w].
  torch::Tensor forward(const torch::Tensor& depth, const torch::Tensor& confidence,
                        const torch::Tensor& depth_values, const torch::Tensor& image,
                        const torch::Tensor& guide);

  // conv1 is dilated (2): the four layers see 11 x 11 half-grid pixels (5 coarse pixels), wider
  // than the blur the coarse depth leaves at an edge.
  ConvBnRelu2d conv0{nullptr}, conv1{nullptr}, conv2{nullptr};
  torch::nn::Conv2d residual{nullptr};  // 32 -> 1, with bias, zero-initialised
};
TORCH_MODULE(RefineNet);

}  // namespace adaptive_mvs
