#include "adaptive_mvs/model/mvs_net.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>

#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/model/cost_volume.h"

namespace adaptive_mvs {

MvsInput CostVolumeInput(const MvsInput& input) {
  const int64_t n = input.cost_volume_views;
  if (n <= 0 || !input.images.defined() || n >= input.images.size(1)) {
    MvsInput all = input;
    all.cost_volume_views = 0;
    return all;
  }
  TORCH_CHECK(n >= 2, "cost_volume_views must leave the reference and a source, got ", n);
  MvsInput out;
  out.images = input.images.narrow(1, 0, n);
  out.intrinsics = input.intrinsics.narrow(1, 0, n);
  out.T_world_cam = input.T_world_cam.narrow(1, 0, n);
  out.depth_values = input.depth_values;
  return out;
}

void CheckMvsInput(const MvsInput& in) {
  TORCH_CHECK(in.images.defined() && in.images.dim() == 5 && in.images.size(2) == 3,
              "images must be [B,V,3,H,W]");
  const int64_t B = in.images.size(0), V = in.images.size(1);
  const int64_t H = in.images.size(3), W = in.images.size(4);
  TORCH_CHECK(V >= 2, "need a reference and at least one source view, got V=", V);
  TORCH_CHECK(H % 32 == 0 && W % 32 == 0, "image size ", W, "x", H,
              " is not a multiple of 32: resize or crop the sample (FitSampleForNetwork) first");
  TORCH_CHECK(in.intrinsics.defined() && in.intrinsics.sizes() == at::IntArrayRef({B, V, 3, 3}),
              "intrinsics must be [B,V,3,3] = [", B, ",", V, ",3,3]");
  TORCH_CHECK(in.T_world_cam.defined() && in.T_world_cam.sizes() == at::IntArrayRef({B, V, 4, 4}),
              "T_world_cam must be [B,V,4,4] = [", B, ",", V, ",4,4]");
  TORCH_CHECK(
      in.depth_values.defined() && in.depth_values.dim() == 2 && in.depth_values.size(0) == B,
      "depth_values must be [B,D]");
  TORCH_CHECK(in.depth_values.size(1) % 8 == 0 && in.depth_values.size(1) >= 8,
              "the number of depth hypotheses D=", in.depth_values.size(1),
              " must be a positive multiple of 8 (the 3D U-Net halves D three times)");
}

torch::Tensor DownsampleToGrid(const torch::Tensor& images, int64_t stride) {
  TORCH_CHECK(stride == 2 || stride == 4, "DownsampleToGrid: stride 2 or 4, not ", stride);
  // [N,C,H,W] -> [N,C,H/stride,W/stride]
  return at::avg_pool2d(images, {stride + 1, stride + 1}, {stride, stride},
                        {stride / 2, stride / 2}, /*ceil_mode=*/false,
                        /*count_include_pad=*/false);
}

torch::Tensor DownsampleToDepthGrid(const torch::Tensor& images) {
  return DownsampleToGrid(images, 4);  // [N,C,H,W] -> [N,C,H/4,W/4]
}

MvsNetImpl::MvsNetImpl(const MvsNetConfig& config) : config_(config) {
  feature = register_module("feature", FeatureNet());
  cost_regularization = register_module("cost_regularization", CostRegNet());
  if (config_.refine) refine = register_module("refine", RefineNet());
}

void RegressDepth(const torch::Tensor& cost, const torch::Tensor& depth_values_bd,
                  bool keep_prob_volume, MvsOutput* out) {
  const torch::Tensor prob = at::softmax(cost, 1);  // [B,D,h,w]
  const int64_t D = prob.size(1);
  const torch::Tensor depth_values = depth_values_bd.view({-1, D, 1, 1});
  out->depth = (prob * depth_values).sum(1);  // [B,h,w] soft argmin
  {
    at::NoGradGuard no_grad;
    // Probability of the 4 bins idx-1 .. idx+2 around the expected bin index.
    const torch::Tensor padded = at::constant_pad_nd(prob.unsqueeze(1), {0, 0, 0, 0, 1, 2});
    const torch::Tensor sum4 =
        (at::avg_pool3d(padded, {4, 1, 1}, {1, 1, 1}) * 4.0).squeeze(1);  // [B,D,h,w]
    const torch::Tensor bins = at::arange(D, prob.options()).view({1, D, 1, 1});
    const torch::Tensor index =
        (prob * bins).sum(1, true).to(at::kLong).clamp(0, D - 1);  // [B,1,h,w]
    out->photometric_confidence = sum4.gather(1, index).squeeze(1).clamp(0.0, 1.0);
  }
  if (keep_prob_volume) out->prob_volume = prob;
}

MvsOutput MvsNetImpl::forward(const MvsInput& all_views, const ForwardOptions& options) {
  const MvsInput in = CostVolumeInput(all_views);  // the loss views only go to SynthesizeViews
  CheckMvsInput(in);
  TORCH_CHECK(in.images.scalar_type() == feature->feature->weight.scalar_type(), "images are ",
              in.images.scalar_type(), " but the network weights are ",
              feature->feature->weight.scalar_type(),
              ": convert both (half precision: "
              "model->to(torch::kHalf) and images.to(torch::kHalf), on CUDA)");
  // Training on CPU: the fused volume with its own backward (model/cost_volume.h).
  const bool fused = c10::GradMode::is_enabled() && options.training_kernels.fused_cost_volume &&
                     in.images.device().is_cpu() && in.images.scalar_type() == at::kFloat;
  // The refinement's guide: the reference's half-resolution features, kept from the pass that
  // the cost volume makes anyway.
  const torch::Tensor reference = in.images.select(1, 0);
  torch::Tensor guide;
  const FeatureFunction features = [&](const torch::Tensor& x) {
    if (refine && x.data_ptr() == reference.data_ptr()) return feature->forward(x, &guide);
    return feature->forward(x);
  };
  const torch::Tensor variance =
      (fused ? FusedVarianceCostVolume : VarianceCostVolume)(in, features);
  const torch::Tensor cost =
      cost_regularization->forward(variance, options.training_kernels.onednn_3d)
          .squeeze(1);  // [B,D,h,w]
  MvsOutput out;
  RegressDepth(cost, in.depth_values, options.return_prob_volume || refine, &out);
  if (refine) {
    TORCH_CHECK(guide.defined(), "the refinement's guide features were not computed");
    out.depth_refined = refine->forward(out.depth, out.photometric_confidence, in.depth_values,
                                        DownsampleToGrid(reference, 2), guide);  // [B,2h,2w]
    out.confidence_refined = RefinedConfidence(out.prob_volume, in.depth_values, out.depth_refined);
    if (!options.return_prob_volume) out.prob_volume = torch::Tensor();
  }
  if (options.synthesize_views) {
    out.views = SynthesizeViews(all_views, out.depth, &out.reference_small);
    if (refine) {
      out.views_refined = SynthesizeViews(all_views, out.depth_refined, &out.reference_half, 2);
    }
  }
  return out;
}

std::vector<ViewSynthesis> SynthesizeViews(const MvsInput& in, const torch::Tensor& depth,
                                           torch::Tensor* reference_small, int64_t stride) {
  const int64_t V = in.images.size(1);
  // With loss views only they are warped: the cost volume's sources are fitted by the depth.
  const int64_t first =
      in.cost_volume_views > 0 && in.cost_volume_views < V ? in.cost_volume_views : 1;
  const torch::Tensor K_small = ScaledIntrinsics(in.intrinsics, 1.0 / static_cast<double>(stride));
  *reference_small = DownsampleToGrid(in.images.select(1, 0), stride);
  std::vector<ViewSynthesis> views;
  for (int64_t v = first; v < V; ++v) {
    const torch::Tensor T_src_ref =
        at::matmul(at::inverse(in.T_world_cam.select(1, v)), in.T_world_cam.select(1, 0));
    const InverseWarpResult r =
        InverseWarp(DownsampleToGrid(in.images.select(1, v), stride), depth.unsqueeze(1),
                    K_small.select(1, 0), K_small.select(1, v), T_src_ref);
    views.push_back({r.warped, r.in_image, torch::Tensor()});
  }
  return views;
}

AdaptiveMvsNetImpl::AdaptiveMvsNetImpl(const MvsNetConfig& config) : MvsNetImpl(config) {
  confidence = register_module("confidence", ConfidenceNet(config.confidence_hidden_channels));
}

MvsOutput AdaptiveMvsNetImpl::forward(const MvsInput& in, const ForwardOptions& options) {
  MvsOutput out = MvsNetImpl::forward(in, options);
  for (ViewSynthesis& view : out.views) {
    // The mask sees the error but does not pass gradient back into the depth through it:
    // depth should improve by lowering the error, not by moving the mask.
    const torch::Tensor error = (out.reference_small - view.warped).abs().detach();
    view.c_tau = confidence->forward(error, view.c_proj);
  }
  // The same (fully convolutional) mask net on the refined depth's grid.
  for (ViewSynthesis& view : out.views_refined) {
    const torch::Tensor error = (out.reference_half - view.warped).abs().detach();
    view.c_tau = confidence->forward(error, view.c_proj);
  }
  return out;
}

}  // namespace adaptive_mvs
