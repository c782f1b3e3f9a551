#include "adaptive_mvs/learn/objectives.h"

#include <ATen/ATen.h>

#include <cmath>
#include <stdexcept>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/train_config.h"
#include "adaptive_mvs/loss/image_losses.h"

namespace adaptive_mvs {
namespace {

// The refined depth ([B,2h,2w]) on the depth grid: every second pixel.
torch::Tensor OnDepthGrid(const torch::Tensor& refined) {
  return refined.slice(1, 0, c10::nullopt, 2).slice(2, 0, c10::nullopt, 2);
}

}  // namespace

SelfSupervisedLossConfig SelfLossConfigFor(const TrainConfig& config) {
  SelfSupervisedLossConfig c = config.loss;
  if (!config.use_confidence_mask) c.gamma_mask = 0.0;
  c.use_confidence_mask = config.use_confidence_mask;
  return c;
}

torch::Tensor SupervisedLoss(const MvsOutput& out, const TrainingExample& example, bool relative) {
  TORCH_CHECK(example.depth_gt.defined(), "SupervisedLoss: the example has no ground truth");
  torch::Tensor loss = SupervisedL1(out.depth, example.depth_gt, example.mask_gt, relative);
  if (out.refined()) {
    if (example.depth_gt_fine.defined()) {
      loss = loss +
             SupervisedL1(out.depth_refined, example.depth_gt_fine, example.mask_gt_fine, relative);
    } else {
      const torch::Tensor on_coarse = OnDepthGrid(out.depth_refined);  // [B,h,w]
      loss = loss + SupervisedL1(on_coarse, example.depth_gt, example.mask_gt, relative);
    }
  }
  return loss;
}

torch::Tensor TargetLoss(const MvsOutput& out, const TrainingExample& example) {
  if (!example.depth_target.defined() || !example.mask_target.defined()) return {};
  const torch::Tensor& target = example.depth_target;
  if (!out.depth.sizes().equals(target.sizes())) return {};
  const torch::Tensor weight =
      example.mask_target.to(out.depth.dtype()) * out.photometric_confidence.detach();
  const torch::Tensor total = weight.sum();
  if (total.item<double>() <= 0) return {};
  const torch::Tensor safe = target.clamp_min(1e-6);
  auto term = [&](const torch::Tensor& depth) {
    return ((depth - target).abs() / safe * weight).sum() / total;
  };
  torch::Tensor loss = term(out.depth);
  if (out.refined()) {
    loss = loss + term(OnDepthGrid(out.depth_refined));
  }
  return loss;
}

torch::Tensor KeepLoss(const MvsOutput& out, const TrainingExample& example,
                       AdaptiveMvsNetImpl& initial) {
  MvsOutput prior;
  {
    torch::NoGradGuard no_grad;
    prior = initial.forward(example.input);
  }
  if (!out.depth.sizes().equals(prior.depth.sizes())) return {};
  torch::Tensor mask = torch::isfinite(prior.depth) & (prior.depth > 0);
  if (example.mask_target.defined()) {
    if (!example.mask_target.sizes().equals(mask.sizes())) return {};  // not this depth grid
    mask = mask & ~example.mask_target;
  }
  const torch::Tensor weight =
      mask.to(out.depth.dtype()) * torch::nan_to_num(prior.photometric_confidence, 0.0);
  const torch::Tensor total = weight.sum();
  if (total.item<double>() <= 0) return {};
  // On the depth grid; the refined depth as TargetLoss takes it (every second pixel).
  auto term = [&](const torch::Tensor& depth, const torch::Tensor& reference) {
    const torch::Tensor ok = mask & torch::isfinite(reference) & (reference > 0);
    const torch::Tensor safe = torch::where(ok, reference, torch::ones_like(reference));
    const torch::Tensor error =
        torch::where(ok, (depth - safe).abs() / safe, torch::zeros_like(safe));
    return (error * weight).sum() / total;
  };
  torch::Tensor loss = term(out.depth, prior.depth);
  if (out.refined() && prior.refined() &&
      OnDepthGrid(out.depth_refined).sizes().equals(out.depth.sizes())) {
    loss = loss + term(OnDepthGrid(out.depth_refined), OnDepthGrid(prior.depth_refined));
  }
  return loss;
}

torch::Tensor SupervisedObjective(AdaptiveMvsNetImpl& model, const TrainingExample& example,
                                  MvsOutput* output, bool relative) {
  if (!example.depth_gt.defined()) {
    throw InputError(example.name,
                     "supervised training needs ground-truth depth, and this "
                     "sample has none (use mode self, or data with depth)");
  }
  MvsOutput out = model.forward(example.input);
  const torch::Tensor loss = SupervisedLoss(out, example, relative);
  if (!torch::isfinite(loss).item<bool>()) {
    throw NonFiniteLossError(example.name +
                             ": supervised loss is NaN or Inf (check the depth "
                             "range and ground truth, or lower the rate)");
  }
  if (output) *output = std::move(out);
  return loss;
}

LossTerms SelfSupervisedObjective(AdaptiveMvsNetImpl& model, const TrainingExample& example,
                                  const SelfSupervisedLossConfig& config, MvsOutput* output) {
  ForwardOptions options;
  options.synthesize_views = true;
  MvsOutput out = model.forward(example.input, options);
  LossTerms terms;
  try {
    terms = SelfSupervisedLoss(out, config);
  } catch (const NonFiniteLossError& e) {
    throw NonFiniteLossError(example.name + ": " + e.what());
  }
  if (output) *output = std::move(out);
  return terms;
}

DepthErrorAccumulator::DepthErrorAccumulator(std::vector<double> abs_thresholds)
    : thresholds_(std::move(abs_thresholds)), sum_within_(thresholds_.size(), 0.0) {}

void DepthErrorAccumulator::Add(const torch::Tensor& depth, const torch::Tensor& depth_gt,
                                const torch::Tensor& mask) {
  const torch::Tensor d = depth.detach().to(torch::kCPU, torch::kDouble);
  const torch::Tensor g = depth_gt.detach().to(torch::kCPU, torch::kDouble);
  torch::Tensor valid =
      mask.to(torch::kCPU).to(torch::kBool) & (g > 0) & torch::isfinite(g) & torch::isfinite(d);
  const torch::Tensor dv = d.masked_select(valid), gv = g.masked_select(valid);
  const int64_t n = dv.numel();
  if (n == 0) return;
  const torch::Tensor err = (dv - gv).abs();
  count_ += n;
  sum_abs_ += err.sum().item<double>();
  sum_abs_rel_ += (err / gv).sum().item<double>();
  sum_sq_ += (err * err).sum().item<double>();
  const torch::Tensor ratio = torch::max(dv / gv, gv / dv.clamp_min(1e-12));
  sum_delta_ += (ratio < 1.25).sum().item<double>();
  for (size_t i = 0; i < thresholds_.size(); ++i) {
    sum_within_[i] += (err < thresholds_[i]).sum().item<double>();
  }
}

double DepthErrorAccumulator::abs_rel() const { return count_ ? sum_abs_rel_ / count_ : NAN; }
double DepthErrorAccumulator::mae() const { return count_ ? sum_abs_ / count_ : NAN; }
double DepthErrorAccumulator::rmse() const { return count_ ? std::sqrt(sum_sq_ / count_) : NAN; }
double DepthErrorAccumulator::delta_125() const { return count_ ? sum_delta_ / count_ : NAN; }
double DepthErrorAccumulator::within(size_t i) const {
  return count_ ? sum_within_.at(i) / count_ : NAN;
}

std::vector<double> DepthErrorAccumulator::Sums() const {
  std::vector<double> s = {static_cast<double>(count_), sum_abs_rel_, sum_abs_, sum_sq_,
                           sum_delta_};
  s.insert(s.end(), sum_within_.begin(), sum_within_.end());
  return s;
}

void DepthErrorAccumulator::AddSums(const std::vector<double>& s) {
  if (s.size() != 5 + sum_within_.size()) {
    throw std::invalid_argument("DepthErrorAccumulator::AddSums: " + std::to_string(s.size()) +
                                " sums for " + std::to_string(sum_within_.size()) + " thresholds");
  }
  count_ += static_cast<int64_t>(std::llround(s[0]));
  sum_abs_rel_ += s[1];
  sum_abs_ += s[2];
  sum_sq_ += s[3];
  sum_delta_ += s[4];
  for (size_t i = 0; i < sum_within_.size(); ++i) sum_within_[i] += s[5 + i];
}

bool IsConfidenceParameter(const std::string& name) { return name.rfind("confidence.", 0) == 0; }

}  // namespace adaptive_mvs
