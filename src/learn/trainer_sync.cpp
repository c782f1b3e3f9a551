// The trainer's processes kept in step (learn/distributed.h): the same start, rank 0's weights
// for all, the BatchNorm running averages averaged, the weights compared.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/distributed.h"
#include "adaptive_mvs/learn/trainer.h"
#include "trainer_internal.h"

namespace adaptive_mvs {

using trainer_internal::Num;

void Trainer::CheckSameStart() {
  // Every process must run the same step on the same data: compare what they start from.
  const std::vector<double> mine = {static_cast<double>(step_), static_cast<double>(train_->size()),
                                    static_cast<double>(val_ ? val_->size() : 0),
                                    static_cast<double>(tasks_.size()),
                                    static_cast<double>(config_.seed)};
  std::vector<double> both = mine;
  for (double v : mine) both.push_back(-v);
  const std::vector<double> extremes = dist_->AllReduceMax(both);
  const char* what[] = {
      "resumed at different steps (each reads train_state.pt from its --out: "
      "it must be the same folder, shared)",
      "see different training data (every process needs the same --train)",
      "see different validation data (every process needs the same --val)",
      "see different meta-learning tasks (every process needs the same "
      "--train)",
      "have different seeds (every process needs the same --seed)"};
  for (size_t i = 0; i < mine.size(); ++i) {
    if (extremes[i] != -extremes[mine.size() + i]) {
      throw DistributedError("rank " + std::to_string(rank_) + " of " + std::to_string(world_) +
                             ": the processes " + what[i] + " (" + Num(-extremes[mine.size() + i]) +
                             " to " + Num(extremes[i]) + ")");
    }
  }
}

void Trainer::BroadcastFromRoot() {
  if (!dist_) return;
  std::vector<torch::Tensor> all;
  for (const auto& p : model_->parameters(true)) all.push_back(p);
  for (const auto& b : model_->buffers(true)) all.push_back(b);
  if (log_rates_.defined()) all.push_back(log_rates_);  // Broadcast groups by dtype
  dist_->Broadcast(all, 0);
}

void Trainer::AverageBuffers() {
  if (!dist_) return;
  std::vector<torch::Tensor> floating;
  for (const auto& b : model_->buffers(true)) {
    if (b.is_floating_point()) floating.push_back(b);
  }
  dist_->AllReduceSum(floating);
  torch::NoGradGuard no_grad;
  for (auto& b : floating) b.div_(static_cast<double>(world_));
}

void Trainer::CheckInSync() {
  if (!dist_) return;
  // Per tensor its sum and its sum of squares (double), their maximum and minimum over the
  // processes. The processes apply the same averaged gradient and should hold the same bits;
  // the tolerance leaves room for optimisers whose reductions run on other thread counts.
  std::vector<std::string> names;
  std::vector<double> sums;
  for (const auto& p : model_->named_parameters(true)) {
    const torch::Tensor d = p.value().detach().to(torch::kDouble);
    names.push_back(p.key());
    sums.push_back(d.sum().item<double>());
    sums.push_back(d.square().sum().item<double>());
  }
  if (log_rates_.defined()) {
    const torch::Tensor d = log_rates_.detach();
    names.push_back("the learned inner rates");
    sums.push_back(d.sum().item<double>());
    sums.push_back(d.square().sum().item<double>());
  }
  std::vector<double> both = sums;
  for (double v : sums) both.push_back(-v);
  const std::vector<double> extremes = dist_->AllReduceMax(both);
  for (size_t i = 0; i < sums.size(); ++i) {
    const double hi = extremes[i], lo = -extremes[sums.size() + i];
    const bool finite = std::isfinite(hi) && std::isfinite(lo);
    if (!finite || hi - lo > 1e-6 * std::max({1.0, std::abs(hi), std::abs(lo)})) {
      throw DistributedError("rank " + std::to_string(rank_) + " of " + std::to_string(world_) +
                             ": the processes' weights differ after step " + std::to_string(step_) +
                             " (" + names[i / 2] + ": " + (i % 2 ? "sum of squares" : "sum") +
                             " from " + Num(lo) + " to " + Num(hi) +
                             " across them). Every process must run the same amvs, config and "
                             "data; restart all of them from the last checkpoint with --resume");
    }
  }
  // Equal within the tolerance: rank 0's bits for all, so that rounding cannot accumulate.
  BroadcastFromRoot();
}

}  // namespace adaptive_mvs
