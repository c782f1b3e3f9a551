// L_self = L_recon + gamma_smooth * L_smooth (docs/TRAINING.md) over the views that an
// AdaptiveMvsNet forward pass synthesised (ForwardOptions::synthesize_views). With the
// refinement (MvsNetConfig::refine), the same terms of the refined depth on its half-resolution
// grid are added to those of the coarse depth.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>

#include "adaptive_mvs/loss/self_supervised_loss_config.h"

namespace adaptive_mvs {

struct MvsOutput;

struct LossTerms {
  at::Tensor total;  // differentiable scalar
  // Components for logging (already weighted, summed over views).
  double photometric = 0, ssim = 0, smoothness = 0, mask = 0;
  double valid_fraction = 0;   // mean C_proj over views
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
