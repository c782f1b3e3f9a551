// Supervised, self-supervised, first-order MAML and fine-tuning runs of an AdaptiveMvsNet.
//
// Meta-learning (Algorithm 1, first order). Per meta-iteration one task = one scene: k inner
// examples and one outer example of that scene are drawn (the outer ones are every
// meta_outer_every-th reference, so inner and outer never share a reference). A copy theta' of
// the weights takes k plain SGD steps on L_self with rate alpha, one per inner example; the
// gradient of L_sup(theta'_k) on the outer example is then applied to theta by the outer
// optimiser (rate beta). theta itself is never touched by the inner loop.
// L_sup does not depend on tau (C_tau only enters L_self), and a first-order update drops the
// path by which tau shapes the inner steps, so tau would receive no outer gradient at all; its
// outer gradient is therefore the one of L_self(theta'_k) on the outer example (first order as
// well): the mask learns to down-weight what the adapted network cannot explain.
//
// BatchNorm in the inner loop: every forward pass of meta-training uses batch statistics
// (train mode, statistics over the pixels of the batch), the same normalisation the inner steps
// and the online adaptation see, so the adapted copy is evaluated the way it was adapted. The
// running averages the copy accumulates over the inner and outer passes are carried back to theta
// after each meta-iteration; they are what inference (eval mode) uses.
//
// Determinism: given the seed, sampling, initialisation and (on CPU with a fixed thread count)
// the arithmetic repeat exactly; a run resumed from its train_state.pt continues bit-exact.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "adaptive_mvs/learn/objectives.h"
#include "adaptive_mvs/learn/train_config.h"
#include "adaptive_mvs/learn/training_data.h"
#include "adaptive_mvs/model/checkpoint.h"

namespace torch::optim {
class Optimizer;
}

namespace adaptive_mvs {

struct StepStats {
  double loss = 0;        // the objective the step minimised (meta: outer L_sup)
  double sup = NAN;       // L_sup where computed
  LossTerms self;         // L_self terms where computed (meta: last inner step)
  double grad_norm = 0;   // before clipping
  double lr = 0;
  double seconds = 0;
  bool skipped = false;   // non-finite loss: no update was applied
  std::string message;    // why it was skipped
};

struct ValidationResult {
  int64_t step = 0;
  int64_t samples = 0;
  double sup = NAN;   // mean L_sup (GT available)
  double self = NAN;  // mean L_self
  // Of the finest depth (MvsOutput::finest_depth: refined, on its grid, when the model has the
  // refinement).
  double abs_rel = NAN, mae = NAN, rmse = NAN, delta_125 = NAN;
  std::vector<double> thresholds, within;
  // Of the coarse depth, with the refinement only (else NaN: the same as above).
  double coarse_abs_rel = NAN, coarse_mae = NAN;
};

class Trainer {
 public:
  // `model` is trained in place. `val` may be null (no validation). Output files go to out_dir
  // (created): config.yaml, train.csv, val.csv, model_last.pt, model_best.pt, train_state.pt,
  // summary.json. Not thread-safe: one thread drives a trainer.
  Trainer(const TrainConfig& config, AdaptiveMvsNet model, TrainingData* train,
          TrainingData* val, const std::string& out_dir, const std::string& description);
  ~Trainer();

  // Loads out_dir/train_state.pt (weights, optimiser, step, RNG, best metric). Throws InputError
  // if it is missing or was written with another mode or model size.
  void Resume();
  // Runs until config.iterations steps are done or *stop becomes true (then a checkpoint is
  // written). Prints progress to stderr. Returns the last validation.
  ValidationResult Run(const std::atomic<bool>* stop = nullptr);

  // One optimiser step of the configured mode.
  StepStats Step();
  ValidationResult Validate();
  void SaveState();
  void SaveModel(const std::string& path);

  int64_t step() const { return step_; }
  AdaptiveMvsNet& model() { return model_; }
  const TrainConfig& config() const { return config_; }

 private:
  StepStats SupervisedOrSelfStep();
  StepStats MetaStep();
  double LearningRate(int64_t step) const;
  double ElapsedSeconds() const;  // this run, earlier segments (before resumes) included
  void SetLearningRate(double lr);
  void ApplyTrainMode(AdaptiveMvsNetImpl& model) const;
  size_t Uniform(size_t n);
  // Training example i, its depth range widened at random when range_jitter > 1.
  TrainingExample Draw(size_t i);
  void AppendTrainLog(const StepStats& s) const;
  void AppendValLog(const ValidationResult& v) const;
  void WriteSummary(const ValidationResult& first, const ValidationResult& last,
                    double seconds) const;

  TrainConfig config_;
  AdaptiveMvsNet model_;
  AdaptiveMvsNet fast_{nullptr};  // meta: the adapted copy theta'
  TrainingData* train_;
  TrainingData* val_;
  std::string out_dir_;
  std::string description_;
  std::vector<torch::Tensor> trained_params_;  // what the outer optimiser updates
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  std::mt19937_64 rng_;
  int64_t step_ = 0;
  double best_abs_rel_ = INFINITY;
  double elapsed_before_ = 0;  // seconds of the segments before the last resume
  int64_t segments_ = 1;
  std::string first_validation_json_;  // the run's first validation, kept across resumes
  std::chrono::steady_clock::time_point segment_start_{};
  int consecutive_skips_ = 0;
  bool train_tau_ = false;  // whether tau (the confidence net) is trained in this mode
  // Meta: per scene, the inner and outer example indices (scenes lacking either are left out).
  std::vector<std::pair<std::vector<size_t>, std::vector<size_t>>> tasks_;
};

// Depth-metric summary on one line: "AbsRel 0.123 MAE 0.45 RMSE ... d<1.25 ... <0.05 ...".
std::string FormatValidation(const ValidationResult& v);

}  // namespace adaptive_mvs
