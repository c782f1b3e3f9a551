// The elementary losses of docs/TRAINING.md. Every one is a mean over valid pixels (so it
// does not grow with resolution) and returns 0 when no pixel is valid.
#pragma once

#include <ATen/core/Tensor.h>

namespace adaptive_mvs {

// sum(weight * |a - b|) / (number of valid pixels * C). a, b [B,C,H,W]; weight [B,1,H,W] (may
// be soft, e.g. C_tau * C_proj); valid [B,1,H,W] in {0,1} defines the normaliser.
at::Tensor MaskedPhotometricL1(const at::Tensor& a, const at::Tensor& b, const at::Tensor& weight,
                               const at::Tensor& valid);

// Mean over valid pixels of (1 - SSIM(valid * a, valid * b)).
at::Tensor MaskedSsimLoss(const at::Tensor& a, const at::Tensor& b, const at::Tensor& valid);

// Edge-aware smoothness |dx D| exp(-|dx I|) + |dy D| exp(-|dy I|) (colour gradient averaged
// over channels). depth [B,1,H,W] or [B,H,W]; image [B,3,H,W]. The depth is divided by its
// mean first, so the weight means the same in metres and millimetres.
at::Tensor EdgeAwareSmoothness(const at::Tensor& depth, const at::Tensor& image);

// Supervised L1 over valid ground truth: depth, depth_gt [B,H,W]; mask [B,H,W] (bool or 0/1).
// relative: |D - D_gt| / D_gt (scale-free: a street and a kitchen weigh alike, as in AbsRel);
// masked pixels must then have D_gt > 0.
at::Tensor SupervisedL1(const at::Tensor& depth, const at::Tensor& depth_gt, const at::Tensor& mask,
                        bool relative = false);

}  // namespace adaptive_mvs
