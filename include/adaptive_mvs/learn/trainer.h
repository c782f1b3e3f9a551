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
// Several processes (learn/distributed.h, docs/TRAINING.md): every process draws the whole
// step from the same generator (seeded alike) and runs its own share of it: in sup, self and
// finetune the passes rank*accumulate .. (rank+1)*accumulate-1 of world*accumulate, in meta its
// meta_batch tasks of world*meta_batch. The gradients (meta: the outer first-order ones) are
// averaged over the processes before the optimiser step, so N processes take the step that one
// process takes with accumulate (meta_batch) N times larger, to float rounding. Every draw has
// its own seed for its crop and range jitter, so a process need not load the samples it skips.
// The weights start as rank 0's and are compared every dist_check_every steps. BatchNorm
// normalises with each forward pass's own statistics, as in one process with accumulation
// (not synchronised: that would change the arithmetic and cost a collective per layer); the
// running averages that inference uses are averaged over the processes before every validation
// and checkpoint. Validation is shared out and summed. Rank 0 alone writes files.
//
// Determinism: given the seed, sampling, initialisation and (on CPU with a fixed thread count)
// the arithmetic repeat exactly; a run resumed from its train_state.pt continues bit-exact.
#pragma once

#include <atomic>
#include <chrono>
#include <map>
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
class Distributed;
}

namespace adaptive_mvs {

struct StepStats {
  double loss = 0;       // the objective the step minimised (meta: outer L_sup)
  double sup = NAN;      // L_sup where computed
  LossTerms self;        // L_self terms where computed (meta: last inner step)
  double grad_norm = 0;  // before clipping
  double lr = 0;
  double seconds = 0;
  double comm_seconds = 0;  // of `seconds`: in collectives with the other processes
  bool skipped = false;     // non-finite loss: no update was applied
  std::string message;      // why it was skipped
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
  // val_samples_per_source > 0: each validation dataset on its own.
  struct Source {
    std::string name;
    int64_t samples = 0;
    double abs_rel = NAN, mae = NAN, delta_125 = NAN;
  };
  std::vector<Source> sources;
};

class Trainer {
 public:
  // `model` is trained in place. `val` may be null (no validation). Output files go to out_dir
  // (created): config.yaml, train.csv, val.csv, model_last.pt, model_best.pt, train_state.pt,
  // summary.json. Not thread-safe: one thread drives a trainer. `dist` (may be null: one
  // process) joins this trainer to the others of a multi-process run; it outlives the trainer,
  // and every process builds its trainer with the same config and data.
  Trainer(const TrainConfig& config, AdaptiveMvsNet model, TrainingData* train, TrainingData* val,
          const std::string& out_dir, const std::string& description, Distributed* dist = nullptr);
  ~Trainer();

  // Loads out_dir/train_state.pt (weights, optimiser, step, RNG, best metric). Throws InputError
  // if it is missing or was written with another mode or model size.
  void Resume();
  // Runs until config.iterations steps are done or *stop becomes true (then a checkpoint is
  // written). Prints progress to stderr. Returns the last validation. Several processes: each
  // calls Run; a stop on any of them stops all at the same step.
  ValidationResult Run(const std::atomic<bool>* stop = nullptr);

  // One optimiser step of the configured mode.
  StepStats Step();
  ValidationResult Validate();
  // Write files: on rank 0 only (no-ops on the others).
  void SaveState();
  void SaveModel(const std::string& path);
  // Several processes (collectives; no-ops in one process): rank 0's weights and buffers to
  // all; the BatchNorm running averages averaged over all; the weights compared across the
  // processes (throws DistributedError naming the first tensor that differs).
  void BroadcastFromRoot();
  void AverageBuffers();
  void CheckInSync();
  bool is_root() const;

  // Inner rates that came with the start weights (the --init checkpoint's). With
  // meta_learn_rates they are where the learned rates start (clamped to the configured range;
  // tensors not named, and names that are no inner-loop tensor, keep alpha); otherwise they are
  // carried unchanged into the checkpoints this run writes. Returns how many were applied.
  // Throws InputError naming `source` for a rate that is not a positive number.
  size_t SetInnerRates(const std::map<std::string, double>& rates, const std::string& source);
  // The learned inner rates by parameter name (empty without meta_learn_rates).
  std::map<std::string, double> InnerRates() const;

  int64_t step() const { return step_; }
  AdaptiveMvsNet& model() { return model_; }
  const TrainConfig& config() const { return config_; }

 private:
  // Construction (trainer.cpp): the parameters the mode trains; meta: the adapted copy, the
  // learned rates and the tasks.
  void SelectTrainedParameters();
  void SetUpMeta();

  // The run (trainer.cpp).
  std::string RunTag() const;  // "[mode] " or "[mode rank r/n] ", before every printed line
  // A validation of the run: logged, the best weights saved, reported (rank 0).
  ValidationResult ValidateAndRecord(const std::string& tag);
  void Checkpoint();  // the buffers averaged, the processes compared, the state saved
  // One step; whatever it throws, the state of the last completed step is saved first.
  StepStats StepOrSaveState(const std::string& tag);
  void PrintProgress(const std::string& tag, const StepStats& s, double per_step) const;
  void PrintEnd(const std::string& tag, bool interrupted, int64_t steps, double seconds) const;

  // Several processes (trainer_sync.cpp): throws DistributedError unless all start from the
  // same step, data and seed.
  void CheckSameStart();

  // The steps (trainer_steps.cpp).
  StepStats SupervisedOrSelfStep();
  StepStats MetaStep();
  double LearningRate(int64_t step) const;
  double ElapsedSeconds() const;  // this run, earlier segments (before resumes) included
  void SetLearningRate(double lr);
  void ApplyTrainMode(AdaptiveMvsNetImpl& model) const;
  size_t Uniform(size_t n);
  // One draw of the global step: a sample and the seed of its crop and range jitter.
  struct Pick {
    size_t index = 0;
    uint64_t seed = 0;
  };
  Pick PickSample(size_t n);
  // A training sample: uniform over all samples, or by the sources' weights when they set any.
  Pick PickTrainSample();
  // Meta: a task, uniform or by its dataset's weight.
  size_t PickTask();
  // Training example pick.index, cropped and its depth range widened at random (from
  // pick.seed) when crop_width > 0 or range_jitter > 1.
  TrainingExample Draw(const Pick& pick);
  // After this process's share of a step: agrees with the others whether it is skipped (a
  // non-finite loss on any of them) and averages the gradients of `params`. `values` are
  // summed over the processes. Returns false if the step is skipped.
  bool ReduceStep(bool skipped, const std::vector<torch::Tensor>& params,
                  std::vector<double>* values);
  // Meta: one task's draws, its k inner examples and its outer one.
  struct TaskDraw {
    size_t task = 0;
    std::vector<Pick> inner;
    Pick outer;
  };
  std::vector<TaskDraw> DrawMetaBatch();  // the whole meta-batch's (all processes' tasks)
  // Adapts theta' from theta on the task and adds its first-order meta-gradient to theta's
  // (and to rate_grads); returns its outer L_sup. s->self: the last inner step's terms.
  double AdaptTask(const TaskDraw& d, const SelfSupervisedLossConfig& loss_config, StepStats* s,
                   std::vector<double>* rate_grads);
  // One inner step of theta' along L_self at `rates`; with learned rates, adds each gradient to
  // its sum in `stepped`.
  void InnerStep(const Pick& pick, const std::vector<torch::Tensor>& fast_params,
                 const std::vector<double>& rates, const SelfSupervisedLossConfig& loss_config,
                 StepStats* s, std::vector<torch::Tensor>* stepped);
  // The outer example's gradients at theta'_k (depth weights from L_sup, tau from L_self);
  // returns L_sup.
  double OuterGradient(const Pick& outer, const std::vector<torch::Tensor>& tau_params,
                       const SelfSupervisedLossConfig& loss_config);
  // The adapted copy's gradients into theta's, weighted by 1 / meta_batch; with learned rates
  // the rates' first-order gradients into rate_grads.
  void AddMetaGradient(const std::vector<torch::Tensor>& fast_params,
                       const std::vector<torch::Tensor>& stepped, const std::vector<double>& rates,
                       std::vector<double>* rate_grads);
  double ClipMetaGradients();  // depth weights and tau each on their own; the joint norm

  // The logs (training_log.cpp).
  void WriteEffectiveConfig() const;  // config.yaml
  // After a resume (rank 0): the rows after the state's step dropped from the CSV logs.
  void TrimLogsAfterResume() const;
  void AppendTrainLog(const StepStats& s) const;
  void AppendValLog(const ValidationResult& v) const;
  // meta_learn_rates: inner_rates.csv, a row of every tensor's inner rate per logged step.
  void AppendRateLog() const;
  void ClampInnerRates();  // log rates into log(alpha) +- log(meta_rate_range)
  void WriteSummary(const ValidationResult& first, const ValidationResult& last,
                    double seconds) const;

  TrainConfig config_;
  AdaptiveMvsNet model_;
  AdaptiveMvsNet fast_{nullptr};  // meta: the adapted copy theta'
  TrainingData* train_;
  TrainingData* val_;
  Distributed* dist_ = nullptr;
  int world_ = 1, rank_ = 0;
  mutable int log_comm_column_ = -1;  // train.csv has the comm_seconds column (-1: not looked)
  double comm_seconds_ = 0;           // this step's time in collectives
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
  std::vector<double> task_cumulative_weight_;  // meta with weighted sources: per task
  // Meta with learned inner rates: the log rate of each inner-loop tensor (the adapted copy's
  // trained parameters, in their order), and the optimiser that trains them.
  std::vector<std::string> rate_names_;
  torch::Tensor log_rates_;
  std::unique_ptr<torch::optim::Optimizer> rate_optimizer_;
  std::map<std::string, double> carried_rates_;  // without meta_learn_rates: SetInnerRates'
};

// Depth-metric summary on one line: "AbsRel 0.123 MAE 0.45 RMSE ... d<1.25 ... <0.05 ...".
std::string FormatValidation(const ValidationResult& v);

}  // namespace adaptive_mvs
