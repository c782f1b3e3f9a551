// L_self = L_recon + gamma_smooth * L_smooth (DESIGN.md section 1) over the views that an
// AdaptiveMvsNet forward pass synthesised (ForwardOptions::synthesize_views).
#pragma once

#include <ATen/core/Tensor.h>

#include <string>

namespace adaptive_mvs {

struct MvsOutput;

struct SelfSupervisedLossConfig {
  double gamma_photo = 5.0;
  double gamma_ssim = 1.0;
  double gamma_smooth = 0.01;
  // Use C_tau (when the forward pass produced it) to weight the photometric term.
  bool use_confidence_mask = true;
};

struct LossTerms {
  at::Tensor total;  // differentiable scalar
  // Components for logging (already weighted, summed over views).
  double photometric = 0, ssim = 0, smoothness = 0;
  double valid_fraction = 0;  // mean C_proj over views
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
