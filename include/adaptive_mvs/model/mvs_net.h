// MVSNet without its refinement branch (docs/TRAINING.md), and AdaptiveMvsNet = MVSNet plus
// the confidence-mask network used by the self-supervised loss. Optionally (MvsNetConfig::
// refine) a learned refinement on the half-resolution grid follows the cost volume
// (model/refine_net.h): depth at 1/2 of the input size instead of 1/4.
//
// Parameter names mirror the MVSNet reference implementation's state dict ("feature.conv0.conv.
// weight", "cost_regularization.conv7.0.weight", ...) so that its weights load name by name; the
// confidence net lives under "confidence.", the refinement under "refine.".
#pragma once

#include <vector>

#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/model/confidence_net.h"
#include "adaptive_mvs/model/cost_reg_net.h"
#include "adaptive_mvs/model/feature_net.h"
#include "adaptive_mvs/model/refine_net.h"

namespace adaptive_mvs {

// What a checkpoint records so that the model can be rebuilt and used as it was trained.
struct MvsNetConfig {
  int num_depths = 192;  // D: a multiple of 8
  DepthSampling depth_sampling = DepthSampling::kUniformDepth;
  // Default range when the data gives none (metres); 0..0 = trained on each sample's own range.
  double depth_min = 0.3;
  double depth_max = 20.0;
  int input_width = 640;  // the size the weights were trained at: multiples of 32
  int input_height = 512;
  int confidence_hidden_channels = 16;
  // The half-resolution refinement (model/refine_net.h). Checkpoints without the entry (written
  // before it existed) load with false.
  bool refine = false;
  // Trained with all D planes over each sample's own range, depth_min..depth_max being only the
  // outer limit (amvs train --per-sample-range): scene-fitted inference then spreads all D
  // planes over the fitted range (DepthRangeConfig::planes auto). False in checkpoints without
  // the entry.
  bool per_sample_range = false;
};

struct MvsInput {
  torch::Tensor images;        // [B,V,3,H,W] in [0,1]; view 0 is the reference, V >= 2
  torch::Tensor intrinsics;    // [B,V,3,3] at image resolution H x W
  torch::Tensor T_world_cam;   // [B,V,4,4]
  torch::Tensor depth_values;  // [B,D] increasing
  // Views [0, cost_volume_views) feed the cost volume; the views after them are loss views:
  // only warped into the reference for the self-supervised loss (SynthesizeViews), never seen
  // by the network, so that its depth cannot fit their pose errors. 0 = every view feeds both.
  int64_t cost_volume_views = 0;
};

// The views that feed the cost volume (all of them without loss views).
MvsInput CostVolumeInput(const MvsInput& input);

// One source view inverse-warped into the reference at depth resolution (H/4 x W/4).
struct ViewSynthesis {
  torch::Tensor warped;  // [B,3,h,w]
  torch::Tensor c_proj;  // [B,1,h,w] in-image mask
  torch::Tensor c_tau;   // [B,1,h,w] learned confidence mask (undefined without the net)
};

struct MvsOutput {
  torch::Tensor depth;                   // [B,h,w], h = H/4, w = W/4
  torch::Tensor photometric_confidence;  // [B,h,w] in [0,1]: probability mass of 4 bins
  torch::Tensor prob_volume;             // [B,D,h,w] when requested
  torch::Tensor reference_small;         // [B,3,h,w] when views are synthesised
  std::vector<ViewSynthesis> views;      // one per source when views are synthesised
  // With the refinement (undefined / empty without): depth and its confidence on the stride-2
  // grid, [B,2h,2w] (pixel i on input pixel 2 i: PinholeCamera::ScaledForStride(2)), and, when
  // views are synthesised, the sources warped with the refined depth on that grid.
  torch::Tensor depth_refined;
  torch::Tensor confidence_refined;  // RefinedConfidence (model/refine_net.h)
  torch::Tensor reference_half;      // [B,3,2h,2w]
  std::vector<ViewSynthesis> views_refined;

  // The finest depth available (refined, else coarse), its confidence, and the stride of their
  // grid relative to the input (2 or 4).
  bool refined() const { return depth_refined.defined(); }
  const torch::Tensor& finest_depth() const { return refined() ? depth_refined : depth; }
  const torch::Tensor& finest_confidence() const {
    return refined() ? confidence_refined : photometric_confidence;
  }
  int finest_stride() const { return refined() ? 2 : 4; }
};

// The kernels of a forward pass while gradients are recorded (training, online adaptation) on
// CPU fp32. The defaults are the fast ones; `amvs bench` and the equality tests turn them off to
// measure and check them against LibTorch's. Without gradients (the reference inference path)
// the forward always uses LibTorch's kernels and the reference cost volume.
struct TrainingKernels {
  // 3D convolutions through oneDNN directly, the transposed ones as the 8 convolutions of their
  // output parities (model/conv3d_kernels.h); false: LibTorch's own choice of kernel.
  bool onednn_3d = true;
  // FusedVarianceCostVolume with its own backward (model/cost_volume.h); false: autograd through
  // VarianceCostVolume.
  bool fused_cost_volume = true;
};

struct ForwardOptions {
  bool return_prob_volume = false;
  bool synthesize_views = false;  // warp the sources with the predicted depth (for L_self)
  TrainingKernels training_kernels;
};

// Images pooled to the depth-map grid: a 5x5 box centred on every 4th pixel, which is where
// the stride-4 feature net puts its outputs (intrinsics: PinholeCamera::ScaledForStride(4)).
torch::Tensor DownsampleToDepthGrid(const torch::Tensor& images);  // [N,C,H,W] -> [N,C,H/4,W/4]
// The same on the grid of stride 2 or 4: a (stride + 1)^2 box centred on every stride-th pixel.
// [N,C,H,W] -> [N,C,H/stride,W/stride]
torch::Tensor DownsampleToGrid(const torch::Tensor& images, int64_t stride);

// Inverse-warps every source of `input` (only its loss views, when it has them:
// MvsInput::cost_volume_views) into the reference with `depth` [B,h,w] on the grid of
// `stride` (4: the depth grid; 2: the refined depth's); sets *reference_small to the pooled
// reference image [B,3,h,w]. c_tau stays undefined.
std::vector<ViewSynthesis> SynthesizeViews(const MvsInput& input, const torch::Tensor& depth,
                                           torch::Tensor* reference_small, int64_t stride = 4);

class MvsNetImpl : public torch::nn::Module {
 public:
  explicit MvsNetImpl(const MvsNetConfig& config = {});
  // Plane-sweep cost volume over the sources, accumulated one source at a time (never all N
  // warped volumes at once), regularised, soft-argmin depth and photometric confidence; with
  // the refinement, also depth_refined and confidence_refined.
  MvsOutput forward(const MvsInput& input, const ForwardOptions& options = {});
  const MvsNetConfig& config() const { return config_; }

  FeatureNet feature{nullptr};
  CostRegNet cost_regularization{nullptr};
  RefineNet refine{nullptr};  // registered only with config.refine

 protected:
  MvsNetConfig config_;
};
TORCH_MODULE(MvsNet);

class AdaptiveMvsNetImpl : public MvsNetImpl {
 public:
  explicit AdaptiveMvsNetImpl(const MvsNetConfig& config = {});
  // As MvsNet; with synthesize_views, each view (refined views too) also gets its C_tau mask.
  MvsOutput forward(const MvsInput& input, const ForwardOptions& options = {});

  ConfidenceNet confidence{nullptr};
};
TORCH_MODULE(AdaptiveMvsNet);

// The pieces of MvsNet's forward pass that the reference network and the fast inference
// network (model/fused_mvs_net.h) share, besides the cost volume (model/cost_volume.h):
// soft-argmin depth and the photometric confidence (4-bin probability mass) of a regularised
// cost [B,D,h,w] over depth_values [B,D]; keeps the probability volume when asked.
void RegressDepth(const torch::Tensor& cost, const torch::Tensor& depth_values,
                  bool keep_prob_volume, MvsOutput* out);

// Checks an input against the network's constraints and says what to change. Throws
// c10::Error (TORCH_CHECK) with the message.
void CheckMvsInput(const MvsInput& input);

}  // namespace adaptive_mvs
