#include "adaptive_mvs/model/refine_net.h"

#include <ATen/ATen.h>

#include "adaptive_mvs/model/feature_net.h"

namespace adaptive_mvs {
namespace {

// 1 / d_max and 1 / d_min per batch element, [B,1,1,1].
std::pair<torch::Tensor, torch::Tensor> InverseRange(const torch::Tensor& depth_values) {
  const int64_t D = depth_values.size(1);
  const torch::Tensor inv_far = depth_values.narrow(1, D - 1, 1).reciprocal().view({-1, 1, 1, 1});
  const torch::Tensor inv_near = depth_values.narrow(1, 0, 1).reciprocal().view({-1, 1, 1, 1});
  return {inv_far, inv_near};
}

}  // namespace

torch::Tensor UpsampleToHalfGrid(const torch::Tensor& x) {
  TORCH_CHECK(x.dim() == 4, "UpsampleToHalfGrid expects [N,C,h,w], got ", x.sizes());
  const int64_t h = x.size(2), w = x.size(3);
  // Aligned corners over h + 1 samples put output pixel i at input i * h / (2 h) = i / 2.
  const torch::Tensor padded = at::replication_pad2d(x, {0, 1, 0, 1});  // [N,C,h+1,w+1]
  return at::upsample_bilinear2d(padded, {2 * h + 1, 2 * w + 1}, /*align_corners=*/true)
      .narrow(2, 0, 2 * h)
      .narrow(3, 0, 2 * w);  // [N,C,2h,2w]
}

RefineInputs PrepareRefineInputs(const torch::Tensor& depth, const torch::Tensor& confidence,
                                 const torch::Tensor& depth_values, const torch::Tensor& image,
                                 const torch::Tensor& guide) {
  TORCH_CHECK(depth.dim() == 3 && confidence.sizes() == depth.sizes(),
              "refinement: depth and confidence must be [B,h,w] of one size, got ", depth.sizes(),
              " and ", confidence.sizes());
  const int64_t B = depth.size(0), h = depth.size(1), w = depth.size(2);
  TORCH_CHECK(depth_values.dim() == 2 && depth_values.size(0) == B && depth_values.size(1) >= 2,
              "refinement: depth_values must be [B,D] with D >= 2, got ", depth_values.sizes());
  TORCH_CHECK(image.dim() == 4 && image.size(0) == B && image.size(1) == 3 &&
                  image.size(2) == 2 * h && image.size(3) == 2 * w,
              "refinement: the image must be [B,3,2h,2w] = [", B, ",3,", 2 * h, ",", 2 * w,
              "], got ", image.sizes());
  TORCH_CHECK(guide.dim() == 4 && guide.size(0) == B &&
                  guide.size(1) == FeatureNetImpl::kHalfChannels && guide.size(2) == 2 * h &&
                  guide.size(3) == 2 * w,
              "refinement: the guide features must be [B,16,2h,2w], got ", guide.sizes());
  const auto [inv_far, inv_near] = InverseRange(depth_values);
  RefineInputs r;
  r.depth_up = UpsampleToHalfGrid(depth.unsqueeze(1));  // [B,1,2h,2w]
  const torch::Tensor normalised = (r.depth_up.reciprocal() - inv_far) / (inv_near - inv_far);
  const torch::Tensor confidence_up = UpsampleToHalfGrid(confidence.unsqueeze(1));
  r.features = at::cat({normalised, image, guide, confidence_up}, 1);  // [B,21,2h,2w]
  return r;
}

torch::Tensor ApplyRefineResidual(const torch::Tensor& depth_up, const torch::Tensor& residual,
                                  const torch::Tensor& depth_values) {
  TORCH_CHECK(residual.sizes() == depth_up.sizes() && depth_up.dim() == 4 && depth_up.size(1) == 1,
              "refinement: residual ", residual.sizes(), " and depth ", depth_up.sizes(),
              " must both be [B,1,H,W]");
  const auto [inv_far, inv_near] = InverseRange(depth_values);
  // In inverse depth: n + r with n = (1/d - 1/d_max) / (1/d_min - 1/d_max) is 1/d + r (1/d_min -
  // 1/d_max); a zero residual returns depth_up itself.
  torch::Tensor inv = depth_up.reciprocal() + residual * (inv_near - inv_far);
  inv = at::max(at::min(inv, inv_near), inv_far);
  return inv.reciprocal().squeeze(1);  // [B,2h,2w]
}

torch::Tensor RefinedConfidence(const torch::Tensor& prob, const torch::Tensor& depth_values,
                                const torch::Tensor& refined, double relative_band) {
  TORCH_CHECK(prob.dim() == 4 && refined.dim() == 3 && refined.size(0) == prob.size(0) &&
                  refined.size(1) == 2 * prob.size(2) && refined.size(2) == 2 * prob.size(3),
              "RefinedConfidence: prob [B,D,h,w] and refined depth [B,2h,2w] expected, got ",
              prob.sizes(), " and ", refined.sizes());
  TORCH_CHECK(relative_band >= 0, "RefinedConfidence: relative_band must be >= 0, got ",
              relative_band);
  at::NoGradGuard no_grad;
  const int64_t B = prob.size(0), D = prob.size(1), h = prob.size(2), w = prob.size(3);
  const int64_t H2 = 2 * h, W2 = 2 * w;
  const auto opts = prob.options();
  const auto lopts = opts.dtype(at::kLong);
  // The coarse distributions at the half-grid pixels: half-grid pixel i lies at quarter-grid
  // coordinate i / 2, between samples i / 2 and i / 2 + 1 with weight 1/2 for odd i, on sample
  // i / 2 for even i.
  const torch::Tensor ys = at::arange(H2, lopts), xs = at::arange(W2, lopts);
  const torch::Tensor y0 = at::floor_divide(ys, 2), x0 = at::floor_divide(xs, 2);
  const torch::Tensor y1 = (y0 + 1).clamp_max(h - 1), x1 = (x0 + 1).clamp_max(w - 1);
  const torch::Tensor fy = (ys % 2).to(opts.dtype()) * 0.5, fx = (xs % 2).to(opts.dtype()) * 0.5;
  const torch::Tensor rows = at::index_select(prob, 2, y0) * (1.0 - fy).view({1, 1, H2, 1}) +
                             at::index_select(prob, 2, y1) * fy.view({1, 1, H2, 1});
  const torch::Tensor up = at::index_select(rows, 3, x0) * (1.0 - fx).view({1, 1, 1, W2}) +
                           at::index_select(rows, 3, x1) * fx.view({1, 1, 1, W2});  // [B,D,H2,W2]
  // The refined depth's bin k (d_k <= d < d_{k+1}): bins k-1 .. k+2 always count.
  const torch::Tensor values = depth_values.contiguous();
  const torch::Tensor bins =
      (at::searchsorted(values, refined.reshape({B, -1}).contiguous(), /*out_int32=*/false,
                        /*right=*/true) -
       1)
          .clamp(0, D - 1)
          .view({B, 1, H2, W2});
  const torch::Tensor k = at::arange(D, lopts).view({1, D, 1, 1});
  torch::Tensor inside = (k >= bins - 1).logical_and_(k <= bins + 2);
  if (relative_band > 0) {
    // ... and every bin whose inverse depth is within relative_band of the refined depth's.
    const torch::Tensor inv = refined.reciprocal().unsqueeze(1);            // [B,1,H2,W2]
    const torch::Tensor inv_bins = values.reciprocal().view({B, D, 1, 1});  // [B,D,1,1]
    inside.logical_or_((inv_bins - inv).abs() <= inv * relative_band);
  }
  return (up * inside.to(opts.dtype())).sum(1).clamp_(0.0, 1.0);
}

RefineNetImpl::RefineNetImpl() {
  conv0 = register_module("conv0", ConvBnRelu2d(kInputChannels, kHidden, 3, 1, 1));
  conv1 = register_module("conv1", ConvBnRelu2d(kHidden, kHidden, 3, 1, 2, /*dilation=*/2));
  conv2 = register_module("conv2", ConvBnRelu2d(kHidden, kHidden, 3, 1, 1));
  residual = register_module("residual",
                             torch::nn::Conv2d(torch::nn::Conv2dOptions(kHidden, 1, 3).padding(1)));
  at::NoGradGuard no_grad;
  residual->weight.zero_();
  residual->bias.zero_();
}

torch::Tensor RefineNetImpl::forward(const torch::Tensor& depth, const torch::Tensor& confidence,
                                     const torch::Tensor& depth_values, const torch::Tensor& image,
                                     const torch::Tensor& guide) {
  // [B,h,w] x2, [B,D], [B,3,2h,2w], [B,16,2h,2w] -> [B,2h,2w]
  const RefineInputs in = PrepareRefineInputs(depth, confidence, depth_values, image, guide);
  const torch::Tensor x = conv2->forward(conv1->forward(conv0->forward(in.features)));
  return ApplyRefineResidual(in.depth_up, residual->forward(x), depth_values);
}

}  // namespace adaptive_mvs
