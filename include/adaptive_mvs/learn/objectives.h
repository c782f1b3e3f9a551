// The training objectives on prepared examples, and depth-error metrics on tensors for
// validation during training. Shared by the trainer and the online adapter.
#pragma once

#include <torch/types.h>

#include <string>
#include <vector>

#include "adaptive_mvs/learn/training_data.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"

namespace adaptive_mvs {

struct TrainConfig;

SelfSupervisedLossConfig SelfLossConfigFor(const TrainConfig& config);

// L_sup = mean |D - D_gt| over valid ground truth; with the refinement, plus the same of the
// refined depth against the ground truth on its half-resolution grid (MVSNet's loss0 + loss1).
// An example without the fine ground truth scores the refined depth on the coarse grid's pixels
// (its even pixels, which sit on them). `example` must have depth_gt. relative: each term
// |D - D_gt| / D_gt instead (TrainConfig::sup_loss relative_l1).
torch::Tensor SupervisedLoss(const MvsOutput& output, const TrainingExample& example,
                             bool relative = false);

// The self-training term of online adaptation: mean relative L1 |D - T| / T over the pixels with
// a target (example.depth_target / mask_target), each weighted by the output's photometric
// confidence (detached: the weight is not learned); with the refinement, plus the same of the
// refined depth on the coarse grid's pixels. Undefined when the example has no target pixel.
torch::Tensor TargetLoss(const MvsOutput& output, const TrainingExample& example);

// OnlineAdapterConfig::keep_weight: the relative L1 error of output's depth (both grids) against
// the depth `initial` infers on the same window, weighted by initial's confidence, over the
// pixels without a self-training target. Undefined when no pixel counts, or when the target
// mask is not on output's depth grid.
torch::Tensor KeepLoss(const MvsOutput& output, const TrainingExample& example,
                       AdaptiveMvsNetImpl& initial);

// SupervisedLoss of a forward pass without view synthesis.
// Throws InputError if the example has no ground truth, NonFiniteLossError for NaN/Inf.
torch::Tensor SupervisedObjective(AdaptiveMvsNetImpl& model, const TrainingExample& example,
                                  MvsOutput* output = nullptr, bool relative = false);

// L_self of docs/TRAINING.md (plus the mask regulariser) on a forward pass with views
// synthesised.
LossTerms SelfSupervisedObjective(AdaptiveMvsNetImpl& model, const TrainingExample& example,
                                  const SelfSupervisedLossConfig& config,
                                  MvsOutput* output = nullptr);

// Depth errors over valid ground-truth pixels, accumulated over examples (pixel-weighted).
class DepthErrorAccumulator {
 public:
  explicit DepthErrorAccumulator(std::vector<double> abs_thresholds = {});
  // depth, depth_gt [B,h,w]; mask [B,h,w] bool. Pixels with gt <= 0 or non-finite are ignored.
  void Add(const torch::Tensor& depth, const torch::Tensor& depth_gt, const torch::Tensor& mask);
  int64_t count() const { return count_; }
  double abs_rel() const;  // mean |d - g| / g
  double mae() const;      // mean |d - g|
  double rmse() const;
  double delta_125() const;  // fraction with max(d/g, g/d) < 1.25
  // Fraction with |d - g| < abs_thresholds[i].
  double within(size_t i) const;
  const std::vector<double>& thresholds() const { return thresholds_; }
  // The running sums (count first), and adding another accumulator's: accumulators filled
  // apart (one per process) combine into the one that saw all the pixels.
  std::vector<double> Sums() const;
  void AddSums(const std::vector<double>& sums);

 private:
  std::vector<double> thresholds_;
  int64_t count_ = 0;
  double sum_abs_rel_ = 0, sum_abs_ = 0, sum_sq_ = 0, sum_delta_ = 0;
  std::vector<double> sum_within_;
};

// Names of the model's parameters that belong to the confidence net (tau).
bool IsConfidenceParameter(const std::string& name);

}  // namespace adaptive_mvs
