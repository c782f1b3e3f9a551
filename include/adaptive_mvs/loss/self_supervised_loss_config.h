// The weights and options of L_self (docs/TRAINING.md), without LibTorch: the one definition
// that training (TrainConfig::loss), online adaptation (OnlineAdapterConfig::loss) and pose
// refinement share, defaults included.
#pragma once

#include <string>

namespace adaptive_mvs {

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

}  // namespace adaptive_mvs
