// L_self = L_recon + gamma_smooth * L_smooth (docs/TRAINING.md) over the views that an
// AdaptiveMvsNet forward pass synthesised (ForwardOptions::synthesize_views). With the
// refinement (MvsNetConfig::refine), the same terms of the refined depth on its half-resolution
// grid are added to those of the coarse depth.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>

namespace adaptive_mvs {

struct MvsOutput;

struct SelfSupervisedLossConfig {
  double gamma_photo = 5.0;
  double gamma_ssim = 1.0;
  double gamma_smooth = 0.01;
  // Weight of mean(-log C_tau) over in-image pixels. Without it the photometric term alone is
  // minimised by C_tau = 0 everywhere; with it a pixel's mask drops below 1 only where its
  // photometric error exceeds gamma_mask / gamma_photo (0.1 by default), i.e. where the
  // reference is not seen consistently (occlusion, specularity, moving objects).
  double gamma_mask = 0.5;
  // Use C_tau (when the forward pass produced it) to weight the photometric term.
  bool use_confidence_mask = true;
  // How the source views combine per pixel: "sum" adds each view's mean error (docs/TRAINING.md);
  // "min" takes, per pixel, the view with the lowest weighted photometric + SSIM error among
  // those that see it, so a pixel occluded in one view is judged by the view that sees it.
  std::string view_reduction = "sum";
  // Each warped source is first scaled per channel to the reference's mean over the pixels it
  // covers (the gain is not differentiated): auto-exposure and white balance changes between
  // frames then cost nothing, and depth is not bent to explain them.
  bool normalize_exposure = false;
};

struct LossTerms {
  at::Tensor total;  // differentiable scalar
  // Components for logging (already weighted, summed over views).
  double photometric = 0, ssim = 0, smoothness = 0, mask = 0;
  double valid_fraction = 0;  // mean C_proj over views
  double mean_confidence = 0;  // mean C_tau over in-image pixels (1 when there is no mask)
  std::string ToString() const;
};

// Throws NonFiniteLossError if the depth, a synthesised view or a loss term is NaN/Inf; the
// message says which.
LossTerms SelfSupervisedLoss(const MvsOutput& output, const SelfSupervisedLossConfig& config = {});

class NonFiniteLossError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace adaptive_mvs
