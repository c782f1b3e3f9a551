// The trainer's optimiser steps: the draws of a step, the supervised / self-supervised step
// and the first-order meta-learning step.
#include <ATen/ATen.h>
#include <torch/autograd.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/optimizer.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/distributed.h"
#include "adaptive_mvs/learn/trainer.h"

namespace adaptive_mvs {
namespace {

constexpr int kMaxConsecutiveSkips = 20;

void CopyState(AdaptiveMvsNetImpl& from, AdaptiveMvsNetImpl& to, bool buffers_only) {
  torch::NoGradGuard no_grad;
  auto src = NamedTensors(from);
  auto dst = NamedTensors(to);
  if (!buffers_only) {
    for (const auto& p : to.named_parameters(true)) p.value().copy_(src.at(p.key()));
  }
  for (const auto& b : to.named_buffers(true)) b.value().copy_(src.at(b.key()));
}

// The BatchNorm running statistics (and every other buffer), to put back after a skipped step.
std::vector<torch::Tensor> SnapshotBuffers(AdaptiveMvsNetImpl& model) {
  std::vector<torch::Tensor> saved;
  for (const auto& b : model.buffers(true)) saved.push_back(b.detach().clone());
  return saved;
}

void RestoreBuffers(const std::vector<torch::Tensor>& saved, AdaptiveMvsNetImpl& model) {
  torch::NoGradGuard no_grad;
  size_t i = 0;
  for (auto& b : model.buffers(true)) b.copy_(saved[i++]);
}

}  // namespace

size_t Trainer::Uniform(size_t n) {
  // Not std::uniform_int_distribution: its algorithm differs between standard libraries, and a
  // run must draw the same samples wherever it is repeated or resumed.
  return static_cast<size_t>(rng_() % static_cast<uint64_t>(n));
}

Trainer::Pick Trainer::PickSample(size_t n) {
  Pick p;
  p.index = Uniform(n);
  p.seed = rng_();
  return p;
}

Trainer::Pick Trainer::PickTrainSample() {
  if (!train_->weighted()) return PickSample(train_->size());
  Pick p;
  p.index = train_->WeightedSample(static_cast<double>(rng_() >> 11) * 0x1.0p-53);
  p.seed = rng_();
  return p;
}

size_t Trainer::PickTask() {
  if (task_cumulative_weight_.empty()) return Uniform(tasks_.size());
  const double target =
      static_cast<double>(rng_() >> 11) * 0x1.0p-53 * task_cumulative_weight_.back();
  const auto it =
      std::upper_bound(task_cumulative_weight_.begin(), task_cumulative_weight_.end(), target);
  return std::min(static_cast<size_t>(it - task_cumulative_weight_.begin()), tasks_.size() - 1);
}

TrainingExample Trainer::Draw(const Pick& pick) {
  TrainingExample ex = train_->Get(pick.index);
  std::mt19937_64 rng(pick.seed);
  if (config_.crop_width > 0) {
    const int64_t H = ex.input.images.size(3), W = ex.input.images.size(4);
    const int cw = static_cast<int>(std::min<int64_t>(config_.crop_width, W));
    const int ch = static_cast<int>(std::min<int64_t>(config_.crop_height, H));
    const int x = 8 * static_cast<int>(rng() % static_cast<uint64_t>((W - cw) / 8 + 1));
    const int y = 8 * static_cast<int>(rng() % static_cast<uint64_t>((H - ch) / 8 + 1));
    CropExample(&ex, x, y, cw, ch);
  }
  if (config_.range_jitter > 1) {
    const double log_max = std::log(config_.range_jitter);
    // 53 random bits as a double in [0, 1): the same on every standard library.
    auto unit = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
    const double near = std::exp(unit() * log_max), far = std::exp(unit() * log_max);
    const bool outer = config_.per_sample_range;
    WidenDepthRange(&ex, near, far, config_.depth_sampling_enum(), outer ? config_.depth_min : 0,
                    outer ? config_.depth_max : 0);
  }
  AugmentImages(&ex, config_, rng);
  return ex;
}

double Trainer::LearningRate(int64_t step) const {
  const double lr = config_.effective_lr();
  if (config_.lr_schedule == "step") {
    return lr * std::pow(config_.lr_decay, static_cast<double>(step / config_.lr_decay_every));
  }
  if (config_.lr_schedule == "cosine" && config_.iterations > 0) {
    const double t = std::min(1.0, static_cast<double>(step) / config_.iterations);
    return lr * 0.5 * (1.0 + std::cos(M_PI * t));
  }
  return lr;
}

void Trainer::SetLearningRate(double lr) {
  for (auto& group : optimizer_->param_groups()) group.options().set_lr(lr);
}

void Trainer::ApplyTrainMode(AdaptiveMvsNetImpl& model) const {
  model.train(true);
  // A frozen part is frozen entirely: its BatchNorm statistics stay as they are too.
  if (config_.confidence_only) {
    model.eval();
    model.confidence->train(true);
  }
  if (!train_tau_) model.confidence->eval();
  if (!config_.freeze_bn) return;
  for (const auto& m : model.modules(/*include_self=*/false)) {
    if (m->as<torch::nn::BatchNorm2d>() || m->as<torch::nn::BatchNorm3d>()) m->eval();
  }
}

StepStats Trainer::Step() {
  const auto t0 = std::chrono::steady_clock::now();
  StepStats s = config_.mode == TrainMode::kMeta ? MetaStep() : SupervisedOrSelfStep();
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (s.skipped) {
    if (++consecutive_skips_ >= kMaxConsecutiveSkips) {
      throw NonFiniteLossError(
          "training diverged: " + std::to_string(consecutive_skips_) +
          " consecutive steps gave non-finite losses or gradients (last: " + s.message +
          "). The last checkpoint in " + out_dir_ +
          " is intact; resume from it with a lower lr (or stronger grad_clip)");
    }
  } else {
    consecutive_skips_ = 0;
  }
  return s;
}

bool Trainer::ReduceStep(bool skipped, const std::vector<torch::Tensor>& params,
                         std::vector<double>* values) {
  if (!dist_) return !skipped;
  // One small collective: the skip flag, the statistics and which gradients exist anywhere
  // (a gradient that exists on one process only counts as zero on the others, as a pass that
  // did not use a weight adds nothing in one process).
  std::vector<double> v = {skipped ? 1.0 : 0.0};
  v.insert(v.end(), values->begin(), values->end());
  for (const torch::Tensor& p : params) v.push_back(p.grad().defined() ? 1.0 : 0.0);
  v = dist_->AllReduceSum(v);
  std::copy(v.begin() + 1, v.begin() + 1 + values->size(), values->begin());
  if (v[0] > 0) return false;
  std::vector<torch::Tensor> grads;
  for (size_t i = 0; i < params.size(); ++i) {
    if (v[1 + values->size() + i] == 0) continue;
    torch::Tensor p = params[i];
    if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad());
  }
  if (!grads.empty()) {
    dist_->AllReduceSum(grads);
    torch::NoGradGuard no_grad;
    for (torch::Tensor& g : grads) g.div_(static_cast<double>(world_));
  }
  return true;
}

StepStats Trainer::SupervisedOrSelfStep() {
  StepStats s;
  const SelfSupervisedLossConfig loss_config = SelfLossConfigFor(config_);
  ApplyTrainMode(*model_);
  optimizer_->zero_grad();
  // A non-finite forward pass in train mode writes NaN into the BatchNorm running statistics;
  // a skipped step must leave them as they were.
  const std::vector<torch::Tensor> saved_buffers = SnapshotBuffers(*model_);
  auto restore_buffers = [&] { RestoreBuffers(saved_buffers, *model_); };
  // The whole step's draws (all processes' passes), of which this process runs its own.
  std::vector<std::vector<Pick>> passes(static_cast<size_t>(world_ * config_.accumulate));
  for (auto& pass : passes) {
    for (int b = 0; b < config_.batch_size; ++b) pass.push_back(PickTrainSample());
  }
  double loss_sum = 0, sup_sum = 0;
  bool skipped = false;
  try {
    for (int a = 0; a < config_.accumulate; ++a) {
      std::vector<TrainingExample> batch;
      for (const Pick& pick : passes[static_cast<size_t>(rank_ * config_.accumulate + a)]) {
        batch.push_back(Draw(pick));
      }
      const TrainingExample ex = StackExamples(batch);
      torch::Tensor loss;
      if (config_.mode == TrainMode::kSupervised) {
        loss = SupervisedObjective(*model_, ex, nullptr, config_.relative_sup_loss());
        sup_sum += loss.item<double>();
      } else {
        s.self = SelfSupervisedObjective(*model_, ex, loss_config);
        loss = s.self.total;
      }
      loss_sum += loss.item<double>();
      (loss / static_cast<double>(config_.accumulate)).backward();
    }
  } catch (const NonFiniteLossError& e) {
    skipped = true;
    s.message = e.what();
  }
  std::vector<double> sums = {loss_sum, sup_sum};
  if (!ReduceStep(skipped, trained_params_, &sums)) {
    optimizer_->zero_grad();
    restore_buffers();
    s.skipped = true;
    if (s.message.empty()) s.message = "a non-finite loss on another process";
    return s;
  }
  const double passes_done = static_cast<double>(world_ * config_.accumulate);
  s.loss = sums[0] / passes_done;
  if (config_.mode == TrainMode::kSupervised) s.sup = sums[1] / passes_done;
  s.grad_norm = torch::nn::utils::clip_grad_norm_(
      trained_params_, config_.grad_clip > 0 ? config_.grad_clip : INFINITY);
  if (!std::isfinite(s.grad_norm)) {
    optimizer_->zero_grad();
    restore_buffers();
    s.skipped = true;
    s.message = "non-finite gradient norm";
    return s;
  }
  s.lr = LearningRate(step_);
  SetLearningRate(s.lr);
  optimizer_->step();
  ++step_;
  return s;
}

std::vector<Trainer::TaskDraw> Trainer::DrawMetaBatch() {
  std::vector<TaskDraw> draws(static_cast<size_t>(world_ * config_.meta_batch));
  for (TaskDraw& d : draws) {
    d.task = PickTask();
    const auto& [inner, outer] = tasks_[d.task];
    for (int i = 0; i < config_.meta_k; ++i) d.inner.push_back(PickSample(inner.size()));
    d.outer = PickSample(outer.size());
    for (Pick& p : d.inner) p.index = inner[p.index];
    d.outer.index = outer[d.outer.index];
  }
  return draws;
}

void Trainer::InnerStep(const Pick& pick, const std::vector<torch::Tensor>& fast_params,
                        const std::vector<double>& rates,
                        const SelfSupervisedLossConfig& loss_config, StepStats* s,
                        std::vector<torch::Tensor>* stepped) {
  fast_->zero_grad();
  s->self = SelfSupervisedObjective(*fast_, Draw(pick), loss_config);
  s->self.total.backward();
  if (config_.grad_clip > 0) {
    torch::nn::utils::clip_grad_norm_(fast_params, config_.grad_clip);
  }
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < fast_params.size(); ++i) {
    const torch::Tensor& g = fast_params[i].grad();
    if (!g.defined()) continue;
    fast_params[i].sub_(g, rates[i]);
    if (!log_rates_.defined()) continue;
    torch::Tensor& sum = (*stepped)[i];
    sum = sum.defined() ? sum + g : g.clone();
  }
}

double Trainer::OuterGradient(const Pick& outer, const std::vector<torch::Tensor>& tau_params,
                              const SelfSupervisedLossConfig& loss_config) {
  fast_->zero_grad();
  const TrainingExample ex = Draw(outer);
  if (!ex.depth_gt.defined()) {
    throw InputError(ex.name, "meta-learning's outer example needs ground-truth depth");
  }
  if (tau_params.empty()) {
    const torch::Tensor sup = SupervisedObjective(*fast_, ex, nullptr, config_.relative_sup_loss());
    const double value = sup.item<double>();
    sup.backward();
    return value;
  }
  MvsOutput out;
  const LossTerms self = SelfSupervisedObjective(*fast_, ex, loss_config, &out);
  const torch::Tensor sup = SupervisedLoss(out, ex, config_.relative_sup_loss());
  if (!torch::isfinite(sup).item<bool>()) {
    throw NonFiniteLossError(ex.name + ": L_sup non-finite");
  }
  const double value = sup.item<double>();
  // Depth weights from L_sup (tau gets none from it), tau from L_self.
  const auto tau_grads = torch::autograd::grad({self.total}, tau_params,
                                               /*grad_outputs=*/{}, /*retain_graph=*/true);
  sup.backward();
  for (size_t i = 0; i < tau_params.size(); ++i) {
    tau_params[i].mutable_grad() = tau_grads[i].detach().clone();
  }
  return value;
}

void Trainer::AddMetaGradient(const std::vector<torch::Tensor>& fast_params,
                              const std::vector<torch::Tensor>& stepped,
                              const std::vector<double>& rates, std::vector<double>* rate_grads) {
  torch::NoGradGuard no_grad;
  const double task_weight = 1.0 / config_.meta_batch;
  if (log_rates_.defined()) {  // d L / d log a = a * dL/da = -a * <sum of inner gradients, G>
    std::vector<size_t> index;
    std::vector<torch::Tensor> dots;
    for (size_t i = 0; i < fast_params.size(); ++i) {
      const torch::Tensor& g = fast_params[i].grad();
      if (!g.defined() || !stepped[i].defined()) continue;
      index.push_back(i);
      dots.push_back((stepped[i].to(torch::kDouble) * g.to(torch::kDouble)).sum());
    }
    if (!dots.empty()) {  // one transfer from the device for all of them
      const torch::Tensor d = torch::stack(dots).to(torch::kCPU).contiguous();
      for (size_t j = 0; j < index.size(); ++j) {
        (*rate_grads)[index[j]] -= task_weight * rates[index[j]] * d.data_ptr<double>()[j];
      }
    }
  }
  std::map<std::string, torch::Tensor> fast_by_name;
  for (const auto& p : fast_->named_parameters(true)) fast_by_name[p.key()] = p.value();
  for (const auto& p : model_->named_parameters(true)) {
    if (!p.value().requires_grad()) continue;
    const torch::Tensor& g = fast_by_name.at(p.key()).grad();
    if (!g.defined()) continue;
    torch::Tensor& mine = p.value().mutable_grad();
    if (mine.defined()) {
      mine.add_(g, task_weight);
    } else {
      mine = config_.meta_batch == 1 ? g.detach().clone() : g.detach() * task_weight;
    }
  }
}

double Trainer::AdaptTask(const TaskDraw& d, const SelfSupervisedLossConfig& loss_config,
                          StepStats* s, std::vector<double>* rate_grads) {
  CopyState(*model_, *fast_, /*buffers_only=*/false);  // theta'_0 = theta
  ApplyTrainMode(*fast_);
  std::vector<torch::Tensor> fast_params, tau_params;
  for (const auto& p : fast_->named_parameters(true)) {
    if (!p.value().requires_grad()) continue;
    fast_params.push_back(p.value());
    if (IsConfidenceParameter(p.key())) tau_params.push_back(p.value());
  }
  // Learned rates: each tensor's own, and the sum of the gradients it stepped along (the
  // first-order meta-gradient of a rate is minus that sum dotted with the outer gradient).
  const bool learn_rates = log_rates_.defined();
  std::vector<double> rates(fast_params.size(), config_.meta_alpha);
  std::vector<torch::Tensor> stepped(learn_rates ? fast_params.size() : 0);
  if (learn_rates) {
    const torch::Tensor r = log_rates_.detach().exp().contiguous();
    std::copy(r.data_ptr<double>(), r.data_ptr<double>() + r.numel(), rates.begin());
  }
  for (const Pick& pick : d.inner) {  // theta'_i = theta'_{i-1} - alpha grad L_self
    InnerStep(pick, fast_params, rates, loss_config, s, &stepped);
  }
  const double sup = OuterGradient(d.outer, tau_params, loss_config);
  // The first-order meta-gradient of this task, taken at theta'_k, into theta's.
  AddMetaGradient(fast_params, stepped, rates, rate_grads);
  CopyState(*fast_, *model_, /*buffers_only=*/true);  // BN running statistics
  return sup;
}

double Trainer::ClipMetaGradients() {
  const double clip = config_.grad_clip > 0 ? config_.grad_clip : INFINITY;
  std::vector<torch::Tensor> depth_params, tau_params;
  for (const auto& p : model_->named_parameters(true)) {
    if (!p.value().requires_grad()) continue;
    (IsConfidenceParameter(p.key()) ? tau_params : depth_params).push_back(p.value());
  }
  const double depth_norm = torch::nn::utils::clip_grad_norm_(depth_params, clip);
  const double tau_norm =
      tau_params.empty() ? 0.0 : torch::nn::utils::clip_grad_norm_(tau_params, clip);
  return std::sqrt(depth_norm * depth_norm + tau_norm * tau_norm);
}

StepStats Trainer::MetaStep() {
  StepStats s;
  const SelfSupervisedLossConfig loss_config = SelfLossConfigFor(config_);
  // The whole meta-batch's draws (all processes' tasks), of which this process adapts its own.
  const std::vector<TaskDraw> draws = DrawMetaBatch();

  // theta's gradients collect the mean of the tasks' outer gradients; its BatchNorm running
  // statistics those of each adapted copy in turn (restored if the step is skipped).
  optimizer_->zero_grad();
  const std::vector<torch::Tensor> saved_buffers = SnapshotBuffers(*model_);
  auto restore_buffers = [&] { RestoreBuffers(saved_buffers, *model_); };
  const bool learn_rates = log_rates_.defined();
  std::vector<double> rate_grads(rate_names_.size(), 0.0);
  double sup_sum = 0;
  bool skipped = false;
  try {
    for (int t = 0; t < config_.meta_batch; ++t) {
      const TaskDraw& d = draws[static_cast<size_t>(rank_ * config_.meta_batch + t)];
      sup_sum += AdaptTask(d, loss_config, &s, &rate_grads);
    }
  } catch (const NonFiniteLossError& e) {
    skipped = true;
    s.message = e.what();
  }
  fast_->zero_grad();
  // The rates' gradients travel with the statistics (doubles), not with the weights' (one
  // dtype and device per collective): summed over the processes, then averaged.
  std::vector<double> sums = {sup_sum};
  sums.insert(sums.end(), rate_grads.begin(), rate_grads.end());
  const bool reduced = ReduceStep(skipped, trained_params_, &sums);
  if (learn_rates) {
    rate_optimizer_->zero_grad();
    std::vector<double> mean(sums.begin() + 1, sums.end());
    for (double& g : mean) g /= static_cast<double>(world_);
    log_rates_.mutable_grad() = torch::tensor(mean, torch::kDouble);
  }
  if (!reduced) {
    optimizer_->zero_grad();
    if (learn_rates) rate_optimizer_->zero_grad();
    restore_buffers();
    s.skipped = true;
    if (s.message.empty()) s.message = "a non-finite loss on another process";
    return s;
  }
  s.sup = sums[0] / static_cast<double>(world_ * config_.meta_batch);
  s.loss = s.sup;
  // The depth weights' gradient comes from L_sup, tau's from L_self: two losses of different
  // scale, so each group is clipped on its own (one joint norm would let the larger one decide
  // how much the other may move).
  s.grad_norm = ClipMetaGradients();
  if (!std::isfinite(s.grad_norm)) {
    optimizer_->zero_grad();
    restore_buffers();
    s.skipped = true;
    s.message = "non-finite meta-gradient norm";
    return s;
  }
  if (learn_rates && !at::isfinite(log_rates_.grad()).all().item<bool>()) {
    optimizer_->zero_grad();
    rate_optimizer_->zero_grad();
    restore_buffers();
    s.skipped = true;
    s.message = "non-finite gradient of the inner rates";
    return s;
  }
  s.lr = LearningRate(step_);
  SetLearningRate(s.lr);
  optimizer_->step();
  if (learn_rates) {
    rate_optimizer_->step();
    ClampInnerRates();
  }
  ++step_;
  return s;
}

}  // namespace adaptive_mvs
