// L_self = L_recon + gamma_smooth * L_smooth (docs/TRAINING.md) over the views that an
// AdaptiveMvsNet forward pass synthesised (ForwardOptions::synthesize_views). With the
// refinement (MvsNetConfig::refine), the same terms of the refined depth on its half-resolution
// grid are added to those of the coarse depth.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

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

// The reconstruction error of L_self per pixel, one map per depth grid (the coarse one, then
// the refined one when the forward pass has it): error [B,1,h,w] is gamma_photo * L1 +
// gamma_ssim * (1 - SSIM) of the views that see the pixel (their mean with view_reduction
// "sum", their minimum with "min"; the L1 weighted by C_tau as in L_self when the config uses
// the mask), 0 where none does; seen [B,1,h,w] (bool) where at least one does.
struct ReconstructionErrorMap {
  at::Tensor error, seen;
};
std::vector<ReconstructionErrorMap> ReconstructionErrorMaps(
    const MvsOutput& output, const SelfSupervisedLossConfig& config = {});

// How consistently `after` reconstructs better than `before` (maps of the same windows and
// grids): per tile of tile x tile pixels that both see over at least half its area, the mean of
// (before - after); returns the mean of those tile gains over their standard error (a paired t
// statistic over the tiles; +-inf when all are equal and nonzero, NaN with fewer than 2 tiles).
// A gain that every part of the image shares scores high; the same mean gain made of large
// gains and losses of either sign (views dominated by noise) scores low.
double PairedTileGain(const std::vector<ReconstructionErrorMap>& before,
                      const std::vector<ReconstructionErrorMap>& after, int tile = 8);

class NonFiniteLossError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace adaptive_mvs
