// The trainer: its construction, the inner rates and the run (the loop of steps, validations
// and checkpoints). Steps, validation, checkpoints, process sync and logs: trainer_*.cpp and
// training_log.cpp.
#include "adaptive_mvs/learn/trainer.h"

#include <torch/optim/adam.h>
#include <torch/optim/sgd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/distributed.h"
#include "trainer_internal.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;
using trainer_internal::Num;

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

// One sample per scene: a dataset without depth fails here, not mid-run.
void RequireGroundTruth(TrainingData& train, TrainMode mode) {
  for (const auto& [scene, indices] : train.scenes()) {
    if (!train.has_ground_truth(indices.front())) {
      throw InputError(train.name(indices.front()),
                       "mode " + TrainModeName(mode) +
                           " needs ground-truth depth and this training sample has none "
                           "(use mode self or finetune, or leave this dataset out)");
    }
  }
}

std::unique_ptr<torch::optim::Optimizer> MakeOptimizer(const TrainConfig& config,
                                                       const std::vector<torch::Tensor>& params) {
  const double lr = config.effective_lr();
  if (config.optimizer == "adam") {
    return std::make_unique<torch::optim::Adam>(
        params, torch::optim::AdamOptions(lr).weight_decay(config.weight_decay));
  }
  return std::make_unique<torch::optim::SGD>(
      params, torch::optim::SGDOptions(lr).momentum(0.9).weight_decay(config.weight_decay));
}

// Meta: per scene, its inner and its outer example indices (scenes lacking either left out).
std::vector<std::pair<std::vector<size_t>, std::vector<size_t>>> MetaTasks(
    const TrainingData& train, int outer_every) {
  std::vector<std::pair<std::vector<size_t>, std::vector<size_t>>> tasks;
  for (const auto& [scene, indices] : train.scenes()) {
    // Split by reference view, not by sample: DTU training data has one sample per light of
    // the same reference, and those must all fall on the same side.
    std::map<std::string, size_t> reference_number;
    std::vector<size_t> inner, outer;
    for (size_t index : indices) {
      std::string reference = train.name(index);
      const size_t light = reference.find(" light ");
      if (light != std::string::npos) reference.resize(light);
      const size_t number =
          reference_number.emplace(reference, reference_number.size()).first->second;
      const bool is_outer = number % outer_every == static_cast<size_t>(outer_every - 1);
      (is_outer ? outer : inner).push_back(index);
    }
    if (!inner.empty() && !outer.empty()) tasks.emplace_back(inner, outer);
  }
  return tasks;
}

}  // namespace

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
  if (config_.mode == TrainMode::kSupervised || config_.mode == TrainMode::kMeta) {
    RequireGroundTruth(*train_, config_.mode);
  }
  CreateDirectories(out_dir_);
  SelectTrainedParameters();
  optimizer_ = MakeOptimizer(config_, trained_params_);
  if (config_.mode == TrainMode::kMeta) SetUpMeta();
}

Trainer::~Trainer() = default;

void Trainer::SelectTrainedParameters() {
  // tau takes part where L_self trains it: self and meta with the mask, never in finetune.
  train_tau_ = config_.use_confidence_mask && !config_.freeze_confidence &&
               (config_.mode == TrainMode::kSelfSupervised || config_.mode == TrainMode::kMeta);
  for (auto& p : model_->named_parameters(true)) {
    const bool tau = IsConfidenceParameter(p.key());
    const bool trained = config_.confidence_only ? tau : (train_tau_ || !tau);
    p.value().set_requires_grad(trained);
    if (trained) trained_params_.push_back(p.value());
  }
}

void Trainer::SetUpMeta() {
  fast_ = AdaptiveMvsNet(model_->config());
  fast_->to(model_->parameters().front().device());
  for (auto& p : fast_->named_parameters(true)) {
    p.value().set_requires_grad(train_tau_ || !IsConfidenceParameter(p.key()));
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
  tasks_ = MetaTasks(*train_, config_.meta_outer_every);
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

bool Trainer::is_root() const { return rank_ == 0; }

double Trainer::ElapsedSeconds() const {
  if (segment_start_ == std::chrono::steady_clock::time_point{}) return elapsed_before_;
  return elapsed_before_ +
         std::chrono::duration<double>(std::chrono::steady_clock::now() - segment_start_).count();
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

std::string Trainer::RunTag() const {
  return "[" + TrainModeName(config_.mode) +
         (dist_ ? " rank " + std::to_string(rank_) + "/" + std::to_string(world_) : "") + "] ";
}

ValidationResult Trainer::ValidateAndRecord(const std::string& tag) {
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
}

void Trainer::Checkpoint() {
  AverageBuffers();
  CheckInSync();
  SaveState();
}

StepStats Trainer::StepOrSaveState(const std::string& tag) {
  try {
    if (dist_) dist_->TakeCommunicationSeconds();
    StepStats s = Step();
    if (dist_) s.comm_seconds = dist_->TakeCommunicationSeconds();
    if (dist_ && config_.dist_check_every > 0 && step_ % config_.dist_check_every == 0 &&
        !s.skipped) {
      CheckInSync();
    }
    return s;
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
}

void Trainer::PrintProgress(const std::string& tag, const StepStats& s, double per_step) const {
  std::ostringstream line;
  line << std::setprecision(4) << tag << step_ << "/" << config_.iterations << " (" << std::fixed
       << std::setprecision(1) << 100.0 * step_ / config_.iterations << "%) " << std::defaultfloat
       << std::setprecision(4) << "loss " << s.loss;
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
  line << " | " << per_step << " s/step, ETA " << Duration(per_step * (config_.iterations - step_));
  std::cerr << line.str() << "\n";
}

void Trainer::PrintEnd(const std::string& tag, bool interrupted, int64_t steps,
                       double seconds) const {
  if (!is_root()) {
    std::cerr << tag << (interrupted ? "interrupted" : "done") << " at step " << step_ << "\n";
  } else if (interrupted) {
    std::cerr << tag << "interrupted at step " << step_ << ": state saved to " << out_dir_
              << "/train_state.pt (continue with --resume)\n";
  } else {
    std::cerr << tag << "done: " << steps << " steps in " << Duration(seconds) << "; weights in "
              << out_dir_ << "/model_last.pt"
              << (std::isfinite(best_abs_rel_) ? " (best: model_best.pt)" : "") << "\n";
  }
}

ValidationResult Trainer::Run(const std::atomic<bool>* stop) {
  WriteEffectiveConfig();
  if (dist_) {
    CheckSameStart();
    BroadcastFromRoot();
  }
  const auto start = std::chrono::steady_clock::now();
  segment_start_ = start;
  const int64_t start_step = step_;
  const std::string tag = RunTag();
  ValidationResult first = ValidateAndRecord(tag);
  if (first_validation_json_.empty()) {
    first_validation_json_ = trainer_internal::ValidationJson(first).dump();
  }
  ValidationResult last = first;
  double step_seconds = 0;
  int64_t timed_steps = 0;
  bool interrupted = false;
  while (step_ < config_.iterations) {
    const bool stop_here = stop && stop->load();
    // A stop (Ctrl-C, SIGTERM) on any process stops all of them at this step.
    if (dist_ ? dist_->Any(stop_here) : stop_here) {
      interrupted = true;
      break;
    }
    const StepStats s = StepOrSaveState(tag);
    step_seconds += s.seconds;
    ++timed_steps;
    if (s.skipped) {
      if (is_root()) std::cerr << tag << "step " << step_ + 1 << " skipped: " << s.message << "\n";
      continue;  // not logged as a step: the step number did not advance
    }
    AppendTrainLog(s);
    if (is_root() && (step_ % config_.log_every == 0 || step_ == config_.iterations)) {
      AppendRateLog();
      PrintProgress(tag, s, step_seconds / std::max<int64_t>(1, timed_steps));
    }
    if (config_.val_every > 0 && step_ % config_.val_every == 0 && step_ < config_.iterations) {
      last = ValidateAndRecord(tag);
    }
    if (config_.checkpoint_every > 0 && step_ % config_.checkpoint_every == 0) Checkpoint();
  }
  if (!interrupted && (last.step != step_ || last.samples == 0)) last = ValidateAndRecord(tag);
  Checkpoint();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteSummary(first, last, ElapsedSeconds());
  PrintEnd(tag, interrupted, step_ - start_step, seconds);
  return last;
}

}  // namespace adaptive_mvs
