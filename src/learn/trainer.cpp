#include "adaptive_mvs/learn/trainer.h"

#include <ATen/ATen.h>
#include <torch/autograd.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adam.h>
#include <torch/optim/sgd.h>
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/distributed.h"
#include "adaptive_mvs/loss/image_losses.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

constexpr int kMaxConsecutiveSkips = 20;

std::string ArchiveKey(const std::string& name) {
  std::string key;
  for (char c : name) key += (c == '.') ? std::string("__") : std::string(1, c);
  return key;
}

std::string Duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const int64_t s = static_cast<int64_t>(seconds + 0.5);
  char buffer[32];
  if (s >= 3600) {
    std::snprintf(buffer, sizeof(buffer), "%lldh%02lldm", static_cast<long long>(s / 3600),
                  static_cast<long long>(s / 60 % 60));
  } else {
    std::snprintf(buffer, sizeof(buffer), "%lldm%02llds", static_cast<long long>(s / 60),
                  static_cast<long long>(s % 60));
  }
  return buffer;
}

// A resumed run repeats the steps after its last checkpoint: their rows (and a row a kill cut
// off) are dropped from a CSV log, so that its steps keep increasing. Rewritten atomically.
void TrimLogAfter(const std::string& path, int64_t step) {
  std::ifstream in(path);
  if (!in) return;
  std::string header, line;
  if (!std::getline(in, header)) return;
  const auto columns = [](const std::string& l) { return std::count(l.begin(), l.end(), ','); };
  std::vector<std::string> kept;
  bool changed = false;
  while (std::getline(in, line)) {
    char* end = nullptr;
    const long long row_step = std::strtoll(line.c_str(), &end, 10);
    const bool whole = end != line.c_str() && *end == ',' && columns(line) == columns(header);
    if (whole && row_step <= step) {
      kept.push_back(line);
    } else {
      changed = true;
    }
  }
  in.close();
  if (!changed) return;
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << header << "\n";
        for (const std::string& l : kept) out << l << "\n";
      },
      false);
}

std::string Num(double v) {
  if (!std::isfinite(v)) return "";
  std::ostringstream s;
  s << std::setprecision(6) << v;
  return s.str();
}

nlohmann::json ValidationJson(const ValidationResult& v) {
  nlohmann::json j;
  auto put = [&](const char* k, double x) {
    j[k] = std::isfinite(x) ? nlohmann::json(x) : nullptr;
  };
  j["step"] = v.step;
  j["samples"] = v.samples;
  put("sup", v.sup);
  put("self", v.self);
  put("abs_rel", v.abs_rel);
  put("mae", v.mae);
  put("rmse", v.rmse);
  put("delta_1.25", v.delta_125);
  for (size_t i = 0; i < v.thresholds.size() && i < v.within.size(); ++i) {
    put(("within_" + Num(v.thresholds[i])).c_str(), v.within[i]);
  }
  if (std::isfinite(v.coarse_abs_rel)) {
    put("coarse_abs_rel", v.coarse_abs_rel);
    put("coarse_mae", v.coarse_mae);
  }
  for (const auto& src : v.sources) {
    nlohmann::json one;
    one["samples"] = src.samples;
    one["abs_rel"] = std::isfinite(src.abs_rel) ? nlohmann::json(src.abs_rel) : nullptr;
    one["delta_1.25"] = std::isfinite(src.delta_125) ? nlohmann::json(src.delta_125) : nullptr;
    j["sources"][src.name] = one;
  }
  return j;
}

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

std::string FormatValidation(const ValidationResult& v) {
  std::ostringstream s;
  s << std::setprecision(4) << "AbsRel " << v.abs_rel << "  MAE " << v.mae << "  RMSE " << v.rmse
    << "  d<1.25 " << 100 * v.delta_125 << "%";
  for (size_t i = 0; i < v.thresholds.size() && i < v.within.size(); ++i) {
    s << "  <" << v.thresholds[i] << " " << 100 * v.within[i] << "%";
  }
  if (std::isfinite(v.coarse_abs_rel)) {
    s << "  (coarse AbsRel " << v.coarse_abs_rel << "  MAE " << v.coarse_mae << ")";
  }
  s << "  L_sup " << v.sup << "  L_self " << v.self << "  (" << v.samples << " samples)";
  for (const auto& src : v.sources) {
    s << "\n    " << src.name << ": AbsRel " << src.abs_rel << "  d<1.25 " << 100 * src.delta_125
      << "%  (" << src.samples << ")";
  }
  return s.str();
}

Trainer::Trainer(const TrainConfig& config, AdaptiveMvsNet model, TrainingData* train,
                 TrainingData* val, const std::string& out_dir, const std::string& description,
                 Distributed* dist)
    : config_(config),
      model_(std::move(model)),
      train_(train),
      val_(val),
      dist_(dist),
      out_dir_(out_dir),
      description_(description),
      rng_(config.seed) {
  config_.Validate();
  if (dist_) {
    world_ = dist_->world_size();
    rank_ = dist_->rank();
  }
  if (!train_ || train_->size() == 0) throw InputError("training data", "no training samples");
  const bool needs_gt = config_.mode == TrainMode::kSupervised || config_.mode == TrainMode::kMeta;
  if (needs_gt) {  // one sample per scene: a dataset without depth fails here, not mid-run
    for (const auto& [scene, indices] : train_->scenes()) {
      if (!train_->has_ground_truth(indices.front())) {
        throw InputError(train_->name(indices.front()),
                         "mode " + TrainModeName(config_.mode) +
                             " needs ground-truth depth and this training sample has none "
                             "(use mode self or finetune, or leave this dataset out)");
      }
    }
  }
  CreateDirectories(out_dir_);

  // tau takes part where L_self trains it: self and meta with the mask, never in finetune.
  train_tau_ = config_.use_confidence_mask && !config_.freeze_confidence &&
               (config_.mode == TrainMode::kSelfSupervised || config_.mode == TrainMode::kMeta);
  const bool train_tau = train_tau_;
  for (auto& p : model_->named_parameters(true)) {
    const bool tau = IsConfidenceParameter(p.key());
    const bool trained = config_.confidence_only ? tau : (train_tau || !tau);
    p.value().set_requires_grad(trained);
    if (trained) trained_params_.push_back(p.value());
  }
  const double lr = config_.effective_lr();
  if (config_.optimizer == "adam") {
    optimizer_ = std::make_unique<torch::optim::Adam>(
        trained_params_, torch::optim::AdamOptions(lr).weight_decay(config_.weight_decay));
  } else {
    optimizer_ = std::make_unique<torch::optim::SGD>(
        trained_params_,
        torch::optim::SGDOptions(lr).momentum(0.9).weight_decay(config_.weight_decay));
  }
  if (config_.mode == TrainMode::kMeta) {
    fast_ = AdaptiveMvsNet(model_->config());
    fast_->to(model_->parameters().front().device());
    for (auto& p : fast_->named_parameters(true)) {
      p.value().set_requires_grad(train_tau || !IsConfidenceParameter(p.key()));
      if (p.value().requires_grad()) rate_names_.push_back(p.key());
    }
    if (config_.meta_learn_rates) {
      log_rates_ = torch::full({static_cast<int64_t>(rate_names_.size())},
                               std::log(config_.meta_alpha), torch::kDouble)
                       .requires_grad_(true);
      rate_optimizer_ = std::make_unique<torch::optim::Adam>(
          std::vector<torch::Tensor>{log_rates_}, torch::optim::AdamOptions(config_.meta_rate_lr));
    } else {
      rate_names_.clear();
    }
    for (const auto& [scene, indices] : train_->scenes()) {
      // Split by reference view, not by sample: DTU training data has one sample per light of
      // the same reference, and those must all fall on the same side.
      std::map<std::string, size_t> reference_number;
      std::vector<size_t> inner, outer;
      for (size_t index : indices) {
        std::string reference = train_->name(index);
        const size_t light = reference.find(" light ");
        if (light != std::string::npos) reference.resize(light);
        const size_t number =
            reference_number.emplace(reference, reference_number.size()).first->second;
        const bool is_outer =
            number % config_.meta_outer_every == static_cast<size_t>(config_.meta_outer_every - 1);
        (is_outer ? outer : inner).push_back(index);
      }
      if (!inner.empty() && !outer.empty()) tasks_.emplace_back(inner, outer);
    }
    if (train_->weighted()) {
      double total = 0;
      for (const auto& task : tasks_) {
        total += train_->dataset_weight(train_->dataset_of(task.first.front()));
        task_cumulative_weight_.push_back(total);
      }
    }
    if (tasks_.empty()) {
      throw InputError("training data",
                       "meta-learning needs scenes with at least " +
                           std::to_string(config_.meta_outer_every) +
                           " references (inner and outer examples); none has that many");
    }
  }
}

Trainer::~Trainer() = default;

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

StepStats Trainer::MetaStep() {
  StepStats s;
  const SelfSupervisedLossConfig loss_config = SelfLossConfigFor(config_);
  // The whole meta-batch's draws (all processes' tasks), of which this process adapts its own.
  struct TaskDraw {
    size_t task = 0;
    std::vector<Pick> inner;
    Pick outer;
  };
  std::vector<TaskDraw> draws(static_cast<size_t>(world_ * config_.meta_batch));
  for (TaskDraw& d : draws) {
    d.task = PickTask();
    const auto& [inner, outer] = tasks_[d.task];
    for (int i = 0; i < config_.meta_k; ++i) d.inner.push_back(PickSample(inner.size()));
    d.outer = PickSample(outer.size());
    for (Pick& p : d.inner) p.index = inner[p.index];
    d.outer.index = outer[d.outer.index];
  }

  // theta's gradients collect the mean of the tasks' outer gradients; its BatchNorm running
  // statistics those of each adapted copy in turn (restored if the step is skipped).
  optimizer_->zero_grad();
  const std::vector<torch::Tensor> saved_buffers = SnapshotBuffers(*model_);
  auto restore_buffers = [&] { RestoreBuffers(saved_buffers, *model_); };
  const double task_weight = 1.0 / config_.meta_batch;
  const bool learn_rates = log_rates_.defined();
  std::vector<double> rate_grads(rate_names_.size(), 0.0);
  double sup_sum = 0;
  bool skipped = false;
  try {
    for (int t = 0; t < config_.meta_batch; ++t) {
      const TaskDraw& d = draws[static_cast<size_t>(rank_ * config_.meta_batch + t)];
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
      std::vector<double> rates(fast_params.size(), config_.meta_alpha);
      std::vector<torch::Tensor> stepped(learn_rates ? fast_params.size() : 0);
      if (learn_rates) {
        const torch::Tensor r = log_rates_.detach().exp().contiguous();
        std::copy(r.data_ptr<double>(), r.data_ptr<double>() + r.numel(), rates.begin());
      }
      for (const Pick& pick : d.inner) {  // theta'_i = theta'_{i-1} - alpha grad L_self
        fast_->zero_grad();
        s.self = SelfSupervisedObjective(*fast_, Draw(pick), loss_config);
        s.self.total.backward();
        if (config_.grad_clip > 0) {
          torch::nn::utils::clip_grad_norm_(fast_params, config_.grad_clip);
        }
        torch::NoGradGuard no_grad;
        for (size_t i = 0; i < fast_params.size(); ++i) {
          const torch::Tensor& g = fast_params[i].grad();
          if (!g.defined()) continue;
          fast_params[i].sub_(g, rates[i]);
          if (learn_rates) stepped[i] = stepped[i].defined() ? stepped[i] + g : g.clone();
        }
      }
      fast_->zero_grad();
      const TrainingExample ex = Draw(d.outer);
      if (!ex.depth_gt.defined()) {
        throw InputError(ex.name, "meta-learning's outer example needs ground-truth depth");
      }
      if (tau_params.empty()) {
        const torch::Tensor sup =
            SupervisedObjective(*fast_, ex, nullptr, config_.relative_sup_loss());
        sup_sum += sup.item<double>();
        sup.backward();
      } else {
        MvsOutput out;
        const LossTerms self = SelfSupervisedObjective(*fast_, ex, loss_config, &out);
        const torch::Tensor sup = SupervisedLoss(out, ex, config_.relative_sup_loss());
        if (!torch::isfinite(sup).item<bool>()) {
          throw NonFiniteLossError(ex.name + ": L_sup non-finite");
        }
        sup_sum += sup.item<double>();
        // Depth weights from L_sup (tau gets none from it), tau from L_self.
        const auto tau_grads = torch::autograd::grad({self.total}, tau_params,
                                                     /*grad_outputs=*/{}, /*retain_graph=*/true);
        sup.backward();
        for (size_t i = 0; i < tau_params.size(); ++i) {
          tau_params[i].mutable_grad() = tau_grads[i].detach().clone();
        }
      }
      // The first-order meta-gradient of this task, taken at theta'_k, into theta's.
      {
        torch::NoGradGuard no_grad;
        if (learn_rates) {  // d L / d log a = a * dL/da = -a * <sum of inner gradients, G>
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
              rate_grads[index[j]] -= task_weight * rates[index[j]] * d.data_ptr<double>()[j];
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
      CopyState(*fast_, *model_, /*buffers_only=*/true);  // BN running statistics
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
  {
    const double clip = config_.grad_clip > 0 ? config_.grad_clip : INFINITY;
    std::vector<torch::Tensor> depth_params, tau_params;
    for (const auto& p : model_->named_parameters(true)) {
      if (!p.value().requires_grad()) continue;
      (IsConfidenceParameter(p.key()) ? tau_params : depth_params).push_back(p.value());
    }
    const double depth_norm = torch::nn::utils::clip_grad_norm_(depth_params, clip);
    const double tau_norm =
        tau_params.empty() ? 0.0 : torch::nn::utils::clip_grad_norm_(tau_params, clip);
    s.grad_norm = std::sqrt(depth_norm * depth_norm + tau_norm * tau_norm);
  }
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

ValidationResult Trainer::Validate() {
  ValidationResult v;
  v.step = step_;
  v.thresholds = config_.abs_thresholds;
  if (!val_ || val_->size() == 0) return v;
  model_->eval();
  const SelfSupervisedLossConfig loss_config = SelfLossConfigFor(config_);
  DepthErrorAccumulator acc(config_.abs_thresholds), coarse;
  const size_t n = val_->size();
  // The samples scored: val_samples spread over all, or val_samples_per_source from each
  // dataset (each also scored on its own).
  std::vector<size_t> picks;
  const bool per_source = config_.val_samples_per_source > 0;
  if (per_source) {
    std::vector<std::vector<size_t>> of(val_->num_datasets());
    for (size_t i = 0; i < n; ++i) of[val_->dataset_of(i)].push_back(i);
    for (const auto& indices : of) {
      const size_t m =
          std::min(indices.size(), static_cast<size_t>(config_.val_samples_per_source));
      for (size_t k = 0; k < m; ++k) picks.push_back(indices[k * indices.size() / m]);
    }
  } else {
    const size_t count =
        config_.val_samples > 0 ? std::min(n, static_cast<size_t>(config_.val_samples)) : n;
    for (size_t k = 0; k < count; ++k) picks.push_back(k * n / count);
  }
  std::vector<DepthErrorAccumulator> by_source(per_source ? val_->num_datasets() : 0);
  std::vector<double> source_samples(by_source.size(), 0.0);
  const size_t count = picks.size();
  double sup = 0, self = 0;
  int64_t sup_count = 0, self_count = 0;
  for (size_t k = static_cast<size_t>(rank_); k < count; k += static_cast<size_t>(world_)) {
    TrainingExample ex = val_->Get(picks[k]);
    DepthErrorAccumulator* source = per_source ? &by_source[val_->dataset_of(picks[k])] : nullptr;
    if (source) source_samples[val_->dataset_of(picks[k])] += 1;
    if (config_.range_jitter > 1) {  // the median widening of the training draws
      const double f = std::sqrt(config_.range_jitter);
      const bool outer = config_.per_sample_range;
      WidenDepthRange(&ex, f, f, config_.depth_sampling_enum(), outer ? config_.depth_min : 0,
                      outer ? config_.depth_max : 0);
    }
    torch::NoGradGuard no_grad;
    ForwardOptions options;
    options.synthesize_views = true;
    const MvsOutput out = model_->forward(ex.input, options);
    try {
      self += SelfSupervisedLoss(out, loss_config).total.item<double>();
      ++self_count;
    } catch (const NonFiniteLossError&) {
    }
    if (ex.depth_gt.defined()) {
      if (out.refined() && ex.depth_gt_fine.defined()) {
        acc.Add(out.depth_refined, ex.depth_gt_fine, ex.mask_gt_fine);
        coarse.Add(out.depth, ex.depth_gt, ex.mask_gt);
        if (source) source->Add(out.depth_refined, ex.depth_gt_fine, ex.mask_gt_fine);
      } else {
        acc.Add(out.depth, ex.depth_gt, ex.mask_gt);
        if (source) source->Add(out.depth, ex.depth_gt, ex.mask_gt);
      }
      const double l = SupervisedLoss(out, ex, config_.relative_sup_loss()).item<double>();
      if (std::isfinite(l)) {
        sup += l;
        ++sup_count;
      }
    }
  }
  if (dist_) {  // each process validated its share: the sums of all
    const size_t depth_sums = acc.Sums().size();
    std::vector<double> sums = acc.Sums();
    const std::vector<double> coarse_sums = coarse.Sums();
    sums.insert(sums.end(), coarse_sums.begin(), coarse_sums.end());
    sums.insert(sums.end(),
                {sup, static_cast<double>(sup_count), self, static_cast<double>(self_count)});
    const size_t fixed_sums = sums.size();
    for (const DepthErrorAccumulator& a : by_source) {
      const std::vector<double> part = a.Sums();
      sums.insert(sums.end(), part.begin(), part.end());
    }
    sums.insert(sums.end(), source_samples.begin(), source_samples.end());
    sums = dist_->AllReduceSum(sums);
    size_t at = fixed_sums;
    for (DepthErrorAccumulator& a : by_source) {
      const size_t len = a.Sums().size();
      DepthErrorAccumulator total;
      total.AddSums(std::vector<double>(sums.begin() + at, sums.begin() + at + len));
      a = total;
      at += len;
    }
    for (double& c : source_samples) c = sums[at++];
    acc = DepthErrorAccumulator(config_.abs_thresholds);
    coarse = DepthErrorAccumulator();
    acc.AddSums(std::vector<double>(sums.begin(), sums.begin() + depth_sums));
    coarse.AddSums(std::vector<double>(sums.begin() + depth_sums,
                                       sums.begin() + depth_sums + coarse_sums.size()));
    const double* tail = sums.data() + depth_sums + coarse_sums.size();
    sup = tail[0];
    sup_count = static_cast<int64_t>(std::llround(tail[1]));
    self = tail[2];
    self_count = static_cast<int64_t>(std::llround(tail[3]));
  }
  v.samples = static_cast<int64_t>(count);
  v.sup = sup_count ? sup / sup_count : NAN;
  v.self = self_count ? self / self_count : NAN;
  v.abs_rel = acc.abs_rel();
  v.mae = acc.mae();
  v.rmse = acc.rmse();
  v.delta_125 = acc.delta_125();
  for (size_t i = 0; i < v.thresholds.size(); ++i) v.within.push_back(acc.within(i));
  if (coarse.count() > 0) {
    v.coarse_abs_rel = coarse.abs_rel();
    v.coarse_mae = coarse.mae();
  }
  for (size_t d = 0; d < by_source.size(); ++d) {
    ValidationResult::Source src;
    src.name = val_->dataset_name(d);
    src.samples = static_cast<int64_t>(std::llround(source_samples[d]));
    if (by_source[d].count() > 0) {
      src.abs_rel = by_source[d].abs_rel();
      src.mae = by_source[d].mae();
      src.delta_125 = by_source[d].delta_125();
    }
    v.sources.push_back(src);
  }
  return v;
}

bool Trainer::is_root() const { return rank_ == 0; }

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

void Trainer::SaveModel(const std::string& path) {
  if (!is_root()) return;
  CheckpointInfo info;
  info.config = model_->config();
  info.step = step_;
  info.description = description_ + " | amvs train mode " + TrainModeName(config_.mode) +
                     ", step " + std::to_string(step_);
  info.inner_rates = InnerRates();
  SaveCheckpoint(path, *model_, info);
}

std::map<std::string, double> Trainer::InnerRates() const {
  if (!log_rates_.defined()) return carried_rates_;
  std::map<std::string, double> rates;
  const torch::Tensor r = log_rates_.detach().exp().contiguous();
  for (size_t i = 0; i < rate_names_.size(); ++i) {
    rates[rate_names_[i]] = r.data_ptr<double>()[i];
  }
  return rates;
}

size_t Trainer::SetInnerRates(const std::map<std::string, double>& rates,
                              const std::string& source) {
  for (const auto& [name, rate] : rates) {
    if (!(std::isfinite(rate) && rate > 0 && rate < 1)) {
      throw InputError(source, "inner rate of '" + name + "' is " + Num(rate) + ", not in (0, 1)");
    }
  }
  if (!log_rates_.defined()) {
    carried_rates_ = rates;
    return rates.size();
  }
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < rate_names_.size(); ++i) index[rate_names_[i]] = i;
  torch::NoGradGuard no_grad;
  size_t applied = 0;
  for (const auto& [name, rate] : rates) {
    const auto it = index.find(name);
    if (it == index.end()) continue;
    log_rates_[static_cast<int64_t>(it->second)] = std::log(rate);
    ++applied;
  }
  ClampInnerRates();
  return applied;
}

void Trainer::ClampInnerRates() {
  torch::NoGradGuard no_grad;
  const double centre = std::log(config_.meta_alpha), spread = std::log(config_.meta_rate_range);
  log_rates_.clamp_(centre - spread, centre + spread);
}

void Trainer::AppendRateLog() const {
  if (!is_root() || !log_rates_.defined()) return;
  const std::string path = (fs::path(out_dir_) / "inner_rates.csv").string();
  const bool fresh = !fs::exists(path);
  std::ofstream f(path, std::ios::app);
  if (fresh) {
    f << "step";
    for (const std::string& name : rate_names_) f << "," << name;
    f << "\n";
  }
  const torch::Tensor r = log_rates_.detach().exp().contiguous();
  f << step_;
  for (int64_t i = 0; i < r.numel(); ++i) f << "," << Num(r.data_ptr<double>()[i]);
  f << "\n";
}

double Trainer::ElapsedSeconds() const {
  if (segment_start_ == std::chrono::steady_clock::time_point{}) return elapsed_before_;
  return elapsed_before_ +
         std::chrono::duration<double>(std::chrono::steady_clock::now() - segment_start_).count();
}

void Trainer::SaveState() {
  if (!is_root()) return;
  torch::serialize::OutputArchive archive, weights, optimizer;
  for (const auto& [name, t] : NamedTensors(*model_)) {
    weights.write(ArchiveKey(name), t.detach().to(torch::kCPU).contiguous(), /*is_buffer=*/true);
  }
  optimizer_->save(optimizer);
  archive.write("model", weights);
  archive.write("optimizer", optimizer);
  if (log_rates_.defined()) {
    torch::serialize::OutputArchive rate_optimizer;
    rate_optimizer_->save(rate_optimizer);
    archive.write("log_inner_rates", log_rates_.detach().clone(), /*is_buffer=*/true);
    archive.write("rate_optimizer", rate_optimizer);
  }
  archive.write("step", c10::IValue(step_));
  std::ostringstream rng;
  rng << rng_;
  archive.write("rng", c10::IValue(rng.str()));
  archive.write("best_abs_rel", c10::IValue(best_abs_rel_));
  archive.write("mode", c10::IValue(TrainModeName(config_.mode)));
  // What summary.json needs to describe the whole run after a resume, not only its last part.
  archive.write("elapsed_seconds", c10::IValue(ElapsedSeconds()));
  archive.write("segments", c10::IValue(segments_));
  archive.write("first_validation", c10::IValue(first_validation_json_));
  SaveArchiveAtomically(archive, (fs::path(out_dir_) / "train_state.pt").string());
  SaveModel((fs::path(out_dir_) / "model_last.pt").string());
}

void Trainer::Resume() {
  const std::string path = (fs::path(out_dir_) / "train_state.pt").string();
  if (!fs::exists(path)) {
    throw InputError(path,
                     "no training state to resume from (a run writes it at every "
                     "checkpoint and on Ctrl-C); start without --resume");
  }
  torch::serialize::InputArchive archive, weights, optimizer;
  try {
    archive.load_from(path);
    c10::IValue mode, step, rng, best;
    if (!archive.try_read("mode", mode) || !archive.try_read("step", step) ||
        !archive.try_read("rng", rng) || !archive.try_read("best_abs_rel", best)) {
      throw InputError(path, "incomplete training state (not written by amvs train)");
    }
    if (mode.toStringRef() != TrainModeName(config_.mode)) {
      throw InputError(path, "was written by a '" + mode.toStringRef() + "' run, this run is '" +
                                 TrainModeName(config_.mode) + "'; use the same --mode");
    }
    archive.read("model", weights);
    std::map<std::string, torch::Tensor> tensors;
    for (const auto& [name, t] : NamedTensors(*model_)) {
      torch::Tensor value;
      weights.read(ArchiveKey(name), value, /*is_buffer=*/true);
      tensors[name] = value;
    }
    LoadNamedTensors(tensors, *model_, path);
    archive.read("optimizer", optimizer);
    optimizer_->load(optimizer);
    torch::Tensor saved_rates;
    torch::serialize::InputArchive rate_optimizer;
    const bool has_rates = archive.try_read("log_inner_rates", saved_rates, /*is_buffer=*/true) &&
                           archive.try_read("rate_optimizer", rate_optimizer);
    if (has_rates != log_rates_.defined()) {
      throw InputError(path, has_rates ? "was written by a run that learns inner rates "
                                         "(--meta-learn-rates true); resume it with the same "
                                         "setting, or its learned rates would be lost"
                                       : "was written by a run without learned inner rates; "
                                         "resume with --meta-learn-rates false, or start this "
                                         "run in another --out");
    }
    if (has_rates) {
      if (saved_rates.numel() != log_rates_.numel()) {
        throw InputError(path, "holds " + std::to_string(saved_rates.numel()) +
                                   " inner rates, this model has " +
                                   std::to_string(log_rates_.numel()) + " inner-loop tensors");
      }
      {
        torch::NoGradGuard no_grad;
        log_rates_.copy_(saved_rates.to(torch::kDouble));
      }
      ClampInnerRates();  // the range may have changed since
      rate_optimizer_->load(rate_optimizer);
    }
    step_ = step.toInt();
    if (is_root()) {
      TrimLogAfter((fs::path(out_dir_) / "train.csv").string(), step_);
      TrimLogAfter((fs::path(out_dir_) / "inner_rates.csv").string(), step_);
      // The run validates again at the step it resumes from.
      TrimLogAfter((fs::path(out_dir_) / "val.csv").string(), step_ - 1);
      TrimLogAfter((fs::path(out_dir_) / "val_sources.csv").string(), step_ - 1);
    }
    std::istringstream r(rng.toStringRef());
    r >> rng_;
    best_abs_rel_ = best.toDouble();
    // Older states lack these: the summary then covers the resumed part only.
    c10::IValue elapsed, segments, first_validation;
    if (archive.try_read("elapsed_seconds", elapsed)) elapsed_before_ = elapsed.toDouble();
    if (archive.try_read("segments", segments)) segments_ = segments.toInt() + 1;
    if (archive.try_read("first_validation", first_validation)) {
      first_validation_json_ = first_validation.toStringRef();
    }
  } catch (const c10::Error& e) {
    throw InputError(path, std::string("unreadable or mismatched training state (") +
                               e.what_without_backtrace() + ")");
  }
}

void Trainer::AppendTrainLog(const StepStats& s) const {
  if (!is_root()) return;
  const std::string path = (fs::path(out_dir_) / "train.csv").string();
  const bool fresh = !fs::exists(path);
  if (log_comm_column_ < 0) {  // a log begun before the column existed keeps its columns
    std::string header;
    if (!fresh) {
      std::ifstream in(path);
      std::getline(in, header);
    }
    log_comm_column_ = fresh || header.find(",comm_seconds") != std::string::npos;
  }
  std::ofstream f(path, std::ios::app);
  if (fresh) {
    f << "step,loss,sup,self,photo,ssim,smooth,mask,confidence,valid,grad_norm,lr,seconds,"
         "skipped,comm_seconds\n";
  }
  const bool has_self = s.self.total.defined();
  f << step_ << "," << Num(s.loss) << "," << Num(s.sup) << ","
    << (has_self ? Num(s.self.total.item<double>()) : "") << ","
    << (has_self ? Num(s.self.photometric) : "") << "," << (has_self ? Num(s.self.ssim) : "") << ","
    << (has_self ? Num(s.self.smoothness) : "") << "," << (has_self ? Num(s.self.mask) : "") << ","
    << (has_self ? Num(s.self.mean_confidence) : "") << ","
    << (has_self ? Num(s.self.valid_fraction) : "") << "," << Num(s.grad_norm) << "," << Num(s.lr)
    << "," << Num(s.seconds) << "," << (s.skipped ? 1 : 0);
  if (log_comm_column_) f << "," << Num(s.comm_seconds);
  f << "\n";
}

void Trainer::AppendValLog(const ValidationResult& v) const {
  if (!is_root()) return;
  const std::string path = (fs::path(out_dir_) / "val.csv").string();
  const bool fresh = !fs::exists(path);
  std::ofstream f(path, std::ios::app);
  if (fresh) {
    f << "step,samples,sup,self,abs_rel,mae,rmse,delta_1.25";
    for (double t : v.thresholds) f << ",within_" << Num(t);
    f << ",coarse_abs_rel,coarse_mae\n";
  }
  f << v.step << "," << v.samples << "," << Num(v.sup) << "," << Num(v.self) << ","
    << Num(v.abs_rel) << "," << Num(v.mae) << "," << Num(v.rmse) << "," << Num(v.delta_125);
  for (double w : v.within) f << "," << Num(w);
  f << "," << Num(v.coarse_abs_rel) << "," << Num(v.coarse_mae) << "\n";
  if (v.sources.empty()) return;
  const std::string sources_path = (fs::path(out_dir_) / "val_sources.csv").string();
  const bool sources_fresh = !fs::exists(sources_path);
  std::ofstream g(sources_path, std::ios::app);
  if (sources_fresh) g << "step,source,samples,abs_rel,mae,delta_1.25\n";
  for (const auto& src : v.sources) {
    g << v.step << "," << src.name << "," << src.samples << "," << Num(src.abs_rel) << ","
      << Num(src.mae) << "," << Num(src.delta_125) << "\n";
  }
}

void Trainer::WriteSummary(const ValidationResult& first, const ValidationResult& last,
                           double seconds) const {
  if (!is_root()) return;
  nlohmann::json j;
  j["processes"] = world_;
  j["mode"] = TrainModeName(config_.mode);
  j["steps"] = step_;
  j["iterations"] = config_.iterations;
  j["seconds"] = seconds;  // all segments of the run (resumes included)
  j["segments"] = segments_;
  j["description"] = description_;
  j["first_validation"] = first_validation_json_.empty()
                              ? ValidationJson(first)
                              : nlohmann::json::parse(first_validation_json_);
  j["last_validation"] = ValidationJson(last);
  j["best_abs_rel"] = std::isfinite(best_abs_rel_) ? nlohmann::json(best_abs_rel_) : nullptr;
  WriteFileAtomically((fs::path(out_dir_) / "summary.json").string(),
                      [&](std::ostream& o) { o << j.dump(2) << "\n"; }, false);
}

ValidationResult Trainer::Run(const std::atomic<bool>* stop) {
  if (is_root()) {
    WriteFileAtomically((fs::path(out_dir_) / "config.yaml").string(),
                        [&](std::ostream& o) {
                          o << "# amvs train: effective configuration (load it with --config)\n"
                            << TrainConfigToYaml(config_);
                        },
                        false);
  }
  if (dist_) {
    // Every process must run the same step on the same data: compare what they start from.
    const std::vector<double> mine = {
        static_cast<double>(step_), static_cast<double>(train_->size()),
        static_cast<double>(val_ ? val_->size() : 0), static_cast<double>(tasks_.size()),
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
                               ": the processes " + what[i] + " (" +
                               Num(-extremes[mine.size() + i]) + " to " + Num(extremes[i]) + ")");
      }
    }
    BroadcastFromRoot();
  }
  const auto start = std::chrono::steady_clock::now();
  segment_start_ = start;
  const int64_t start_step = step_;
  const std::string tag =
      "[" + TrainModeName(config_.mode) +
      (dist_ ? " rank " + std::to_string(rank_) + "/" + std::to_string(world_) : "") + "] ";
  auto validate = [&]() {
    const auto t0 = std::chrono::steady_clock::now();
    AverageBuffers();
    ValidationResult v = Validate();
    if (v.samples == 0 || !is_root()) return v;
    AppendValLog(v);
    const bool best = std::isfinite(v.abs_rel) && v.abs_rel < best_abs_rel_;
    if (best) {
      best_abs_rel_ = v.abs_rel;
      SaveModel((fs::path(out_dir_) / "model_best.pt").string());
    }
    std::cerr << tag << "validation at step " << step_ << ": " << FormatValidation(v)
              << (best ? "  (best)" : "") << "  ["
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()
              << " s]\n";
    return v;
  };
  ValidationResult first = validate();
  if (first_validation_json_.empty()) first_validation_json_ = ValidationJson(first).dump();
  ValidationResult last = first;
  double step_seconds = 0;
  int64_t timed_steps = 0;
  bool interrupted = false;
  auto checkpoint = [&] {
    AverageBuffers();
    CheckInSync();
    SaveState();
  };
  while (step_ < config_.iterations) {
    const bool stop_here = stop && stop->load();
    // A stop (Ctrl-C, SIGTERM) on any process stops all of them at this step.
    if (dist_ ? dist_->Any(stop_here) : stop_here) {
      interrupted = true;
      break;
    }
    StepStats s;
    try {
      if (dist_) dist_->TakeCommunicationSeconds();
      s = Step();
      if (dist_) s.comm_seconds = dist_->TakeCommunicationSeconds();
      if (dist_ && config_.dist_check_every > 0 && step_ % config_.dist_check_every == 0 &&
          !s.skipped) {
        CheckInSync();
      }
    } catch (...) {
      // Whatever stopped the run (a corrupt sample found late, divergence, out of memory): keep
      // the weights of the last completed step, then report.
      if (is_root()) {
        std::cerr << tag << "stopped by an error at step " << step_ << "; saving the state of "
                  << "the last completed step to " << out_dir_ << "/train_state.pt\n";
      } else {
        std::cerr << tag << "stopped by an error at step " << step_
                  << " (rank 0 writes the checkpoints)\n";
      }
      try {
        SaveState();
      } catch (const std::exception& e) {
        std::cerr << tag << "saving failed too: " << e.what() << "\n";
      }
      throw;
    }
    step_seconds += s.seconds;
    ++timed_steps;
    if (s.skipped) {
      if (is_root()) std::cerr << tag << "step " << step_ + 1 << " skipped: " << s.message << "\n";
      continue;  // not logged as a step: the step number did not advance
    }
    AppendTrainLog(s);
    if (is_root() && (step_ % config_.log_every == 0 || step_ == config_.iterations)) {
      AppendRateLog();
      const double per_step = step_seconds / std::max<int64_t>(1, timed_steps);
      std::ostringstream line;
      line << std::setprecision(4) << tag << step_ << "/" << config_.iterations << " ("
           << std::fixed << std::setprecision(1) << 100.0 * step_ / config_.iterations << "%) "
           << std::defaultfloat << std::setprecision(4) << "loss " << s.loss;
      if (std::isfinite(s.sup)) line << " sup " << s.sup;
      if (s.self.total.defined()) {
        line << " self " << s.self.total.item<double>() << " conf " << s.self.mean_confidence;
      }
      line << " |g| " << s.grad_norm << " lr " << s.lr;
      if (log_rates_.defined()) {
        const torch::Tensor r = log_rates_.detach().exp();
        line << " inner rates " << r.min().item<double>() << ".." << r.max().item<double>()
             << " (median " << r.median().item<double>() << ")";
      }
      line << " | " << per_step << " s/step, ETA "
           << Duration(per_step * (config_.iterations - step_));
      std::cerr << line.str() << "\n";
    }
    if (config_.val_every > 0 && step_ % config_.val_every == 0 && step_ < config_.iterations) {
      last = validate();
    }
    if (config_.checkpoint_every > 0 && step_ % config_.checkpoint_every == 0) checkpoint();
  }
  if (!interrupted && (last.step != step_ || last.samples == 0)) last = validate();
  checkpoint();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteSummary(first, last, ElapsedSeconds());
  if (!is_root()) {
    std::cerr << tag << (interrupted ? "interrupted" : "done") << " at step " << step_ << "\n";
  } else if (interrupted) {
    std::cerr << tag << "interrupted at step " << step_ << ": state saved to " << out_dir_
              << "/train_state.pt (continue with --resume)\n";
  } else {
    std::cerr << tag << "done: " << (step_ - start_step) << " steps in " << Duration(seconds)
              << "; weights in " << out_dir_ << "/model_last.pt"
              << (std::isfinite(best_abs_rel_) ? " (best: model_best.pt)" : "") << "\n";
  }
  return last;
}

}  // namespace adaptive_mvs
