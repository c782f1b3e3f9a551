#include "adaptive_mvs/loss/image_losses.h"

#include <ATen/ATen.h>

#include "adaptive_mvs/loss/ssim.h"

namespace adaptive_mvs {
namespace {

at::Tensor SafeCount(const at::Tensor& count) { return count.clamp_min(1.0); }

}  // namespace

at::Tensor MaskedPhotometricL1(const at::Tensor& a, const at::Tensor& b, const at::Tensor& weight,
                               const at::Tensor& valid) {
  TORCH_CHECK(a.dim() == 4 && a.sizes() == b.sizes(), "photometric L1 needs equal [B,C,H,W]");
  TORCH_CHECK(weight.dim() == 4 && weight.size(1) == 1 && valid.dim() == 4 && valid.size(1) == 1,
              "weight and valid must be [B,1,H,W]");
  const at::Tensor error = ((a - b).abs() * weight).sum();
  return error / (SafeCount(valid.sum()) * a.size(1));
}

at::Tensor MaskedSsimLoss(const at::Tensor& a, const at::Tensor& b, const at::Tensor& valid) {
  TORCH_CHECK(valid.dim() == 4 && valid.size(1) == 1, "valid must be [B,1,H,W]");
  const at::Tensor dissimilarity = 1.0 - Ssim(a * valid, b * valid);  // [B,C,H,W]
  return (dissimilarity * valid).sum() / (SafeCount(valid.sum()) * a.size(1));
}

at::Tensor EdgeAwareSmoothness(const at::Tensor& depth_in, const at::Tensor& image) {
  const at::Tensor depth = depth_in.dim() == 3 ? depth_in.unsqueeze(1) : depth_in;
  TORCH_CHECK(depth.dim() == 4 && depth.size(1) == 1, "depth must be [B,1,H,W] or [B,H,W]");
  TORCH_CHECK(image.dim() == 4 && image.size(2) == depth.size(2) && image.size(3) == depth.size(3),
              "image must be [B,C,H,W] at the depth's size, got ", image.sizes(), " vs ",
              depth.sizes());
  const at::Tensor d = depth / depth.mean({2, 3}, true).clamp_min(1e-7);
  const at::Tensor d_dx = (d.narrow(3, 1, d.size(3) - 1) - d.narrow(3, 0, d.size(3) - 1)).abs();
  const at::Tensor d_dy = (d.narrow(2, 1, d.size(2) - 1) - d.narrow(2, 0, d.size(2) - 1)).abs();
  const at::Tensor i_dx =
      (image.narrow(3, 1, image.size(3) - 1) - image.narrow(3, 0, image.size(3) - 1))
          .abs()
          .mean(1, true);
  const at::Tensor i_dy =
      (image.narrow(2, 1, image.size(2) - 1) - image.narrow(2, 0, image.size(2) - 1))
          .abs()
          .mean(1, true);
  return (d_dx * at::exp(-i_dx)).mean() + (d_dy * at::exp(-i_dy)).mean();
}

at::Tensor SupervisedL1(const at::Tensor& depth, const at::Tensor& depth_gt, const at::Tensor& mask,
                        bool relative) {
  TORCH_CHECK(depth.sizes() == depth_gt.sizes() && depth.sizes() == mask.sizes(),
              "depth, ground truth and mask must have the same size, got ", depth.sizes(), ", ",
              depth_gt.sizes(), ", ", mask.sizes());
  const at::Tensor m = mask.to(depth.scalar_type());
  at::Tensor err = (depth - depth_gt).abs();
  if (relative) err = err / depth_gt.clamp_min(1e-6);
  return (err * m).sum() / SafeCount(m.sum());
}

}  // namespace adaptive_mvs
