// Online self-supervised adaptation (docs/MAPPING_PIPELINE.md): windows of recent keyframes go into
// a bounded replay buffer; a worker takes L_self steps on a candidate copy of the weights (tau
// frozen); a guard decides from ground-truth-free evidence (photometric + SSIM error on held-out
// windows) whether the candidate replaces the serving weights, or whether the initial weights
// do (they beat both); divergence rolls the candidate back. Serving weights are published as
// immutable WeightSets, so a reader (the inference worker) swaps them in between two forward passes
// and never sees half an update.
#pragma once

#include <torch/types.h>

#include <array>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "adaptive_mvs/learn/online_adapter_config.h"
#include "adaptive_mvs/learn/training_data.h"
#include "adaptive_mvs/model/checkpoint.h"

namespace torch::optim {
class Optimizer;
}

namespace adaptive_mvs {

struct GuardEvidence;
struct GuardVerdict;
struct ReconstructionErrorMap;

// A frozen copy of every parameter and buffer of a model (model order), with a version.
struct WeightSet {
  int64_t version = 0;
  std::vector<torch::Tensor> tensors;
};
std::shared_ptr<const WeightSet> CaptureWeights(AdaptiveMvsNetImpl& model, int64_t version);
// Copies `weights` into `model` (same architecture). Throws InputError on a mismatch.
void LoadWeights(const WeightSet& weights, AdaptiveMvsNetImpl& model);
// The share of pixels whose depth in `other` differs from `reference`'s by more than
// `threshold` (relative), over the pixels where reference's confidence is >= min_confidence
// and both depths are finite; pairs are (depth [h,w], confidence [h,w]) per window. NaN when no
// pixel counts.
double MovedDepthFraction(const std::vector<std::pair<torch::Tensor, torch::Tensor>>& reference,
                          const std::vector<std::pair<torch::Tensor, torch::Tensor>>& other,
                          double threshold, double min_confidence);

class OnlineAdapter {
 public:
  using Config = OnlineAdapterConfig;
  using PublishCallback = std::function<void(std::shared_ptr<const WeightSet>)>;

  // Copies `initial` (it is not modified). Throws InputError for an invalid config.
  OnlineAdapter(Config config, AdaptiveMvsNetImpl& initial, const CheckpointInfo& info,
                const torch::Device& device);
  ~OnlineAdapter();  // stops the worker

  // Adds a window (prepared like a training example, no ground truth needed) to the replay
  // buffer or the held-out set. Thread-safe.
  void AddWindow(const TrainingExample& window);

  // The worker: takes one step per granted step while enabled (budget "keyframes"), or
  // whenever it is free (budget "continuous", at most max_steps_per_second). Start/Stop are not
  // thread-safe with each other; everything else is.
  void Start();
  void Stop();
  // Grants `steps` steps. block = true waits while max_pending_steps are pending (offline
  // replay); false drops what does not fit (live) and counts it. A continuous budget needs no
  // grants: this does nothing then.
  void Grant(int steps, bool block);
  // Waits until no granted step is pending (or the worker is stopped / disabled).
  void WaitIdle();

  // One step now, on the calling thread (the guard check too when it is due). Returns false
  // when the replay buffer is empty or adaptation is disabled. Must not run while the worker
  // runs.
  bool StepOnce();
  // Runs the guard check now on the steps since the last check (tests, end of a replay); does
  // nothing when there were none. Thread-safe: waits for a step in progress.
  void CheckNow();

  std::shared_ptr<const WeightSet> serving() const;  // thread-safe
  void SetPublishCallback(PublishCallback cb);       // called on the worker thread
  void SetEnabled(bool enabled);
  bool enabled() const;
  // Back to the initial weights (published as a new version), buffers emptied, counters zeroed.
  void Reset();
  // The serving weights as a checkpoint, atomically. Thread-safe.
  void SaveWeights(const std::string& path, const std::string& description = "") const;
  AdaptationStats stats() const;
  // A window the caller did not add (e.g. no parallax): counted, `why` becomes the last event.
  void SkipWindow(const std::string& why);
  // Every audited guard decision since the start or the last reset (config audit).
  std::vector<GuardDecision> guard_decisions() const;
  // Self-training audit (windows with ground truth), pooled into stats() (target_abs_rel,
  // target_served_abs_rel, target_plane_abs_rel, target_plane_served_abs_rel). Never used to
  // decide. Thread-safe.
  void AuditTarget(const TargetAudit& audit);
  // The names of the held-out windows the next check judges: the sample of older ones
  // (holdout_old), then the newest.
  std::vector<std::string> holdout_names() const;
  const Config& config() const { return config_; }

 private:
  // What one step measured and whether it diverged.
  struct StepRecord {
    std::string diverged;  // why the candidate rolls back (empty: the step was applied)
    LossTerms terms;       // the windows' mean terms
    double loss = NAN, drift = NAN, selftrain_loss = NAN, rehearsal_loss = NAN;
  };

  // Construction: the candidate's trained tensors, their anchors and meta_sgd rates. Throws
  // InputError for a part the weights lack, or for missing rates.
  void SelectTrainedParameters(const CheckpointInfo& info);

  void WorkerLoop();
  // A step (StepOnce). The windows of a step, drawn from the replay buffer; false when there
  // are none or adaptation is disabled.
  bool DrawStepWindows(std::vector<TrainingExample>* batch);
  // The windows' loss gradients into the candidate's; their terms into window_terms, the
  // step's loss (and self-training loss) into r.
  void WindowGradients(const std::vector<TrainingExample>& batch,
                       std::vector<LossTerms>* window_terms, StepRecord* r);
  // A rehearsal window's supervised gradient (at the size of `window`); returns its loss.
  double RehearsalGradient(const TrainingExample& window);
  // The optimiser step (anchor, clipping) unless the loss diverged; returns why not, or "".
  std::string UpdateCandidate(double loss, double running, int64_t steps, double* drift);
  // Into the stats; returns whether the guard check is due.
  bool RecordStep(const std::string& window, const StepRecord& r, double ms);

  // The guard check (online_adapter_guard.cpp); model_mutex_ held.
  void CheckModelLocked();
  // The guard's evidence on the held-out windows (score_initial: the initial weights too).
  GuardEvidence MeasureGuard(const std::vector<TrainingExample>& windows, bool score_initial);
  // The audit's ground-truth figures on the windows that have ground truth (none: d unchanged).
  void AuditWithGroundTruth(const std::vector<TrainingExample>& windows, bool score_initial,
                            GuardDecision* d);
  // mutex_ held: the audited decision completed and recorded.
  void RecordAuditLocked(const GuardEvidence& e, const GuardVerdict& v, GuardDecision* d);
  // mutex_ held: a rejection counted and reported; returns whether the candidate restarts.
  bool RecordRejectionLocked(const GuardEvidence& e, const GuardVerdict& v);
  // The guard's error (mean over the windows); with maps, each window's per-pixel error maps
  // (loss/self_supervised_loss.h) are appended there too.
  // With depths, each window's coarse depth and confidence ([h,w]) are appended there too; with
  // map_error, the relative error against the windows' self-training targets (sum, pixels),
  // and with map_maps its per-pixel map on each window's depth grid (seen: the targets).
  double HoldoutError(AdaptiveMvsNetImpl& model, const std::vector<TrainingExample>& windows,
                      std::vector<ReconstructionErrorMap>* maps = nullptr,
                      std::vector<std::pair<torch::Tensor, torch::Tensor>>* depths = nullptr,
                      std::array<double, 2>* map_error = nullptr,
                      std::vector<ReconstructionErrorMap>* map_maps = nullptr);
  // The anchor (anchor_weight, max_drift) on the candidate's adapted tensors after a step;
  // returns their relative distance from the initial weights.
  double ApplyAnchor();
  // Renders the rehearsal windows (rehearsal_every) at width x height, once.
  void PrepareRehearsal(int width, int height);
  // The held-out windows a check judges: the sample of older ones, then the newest.
  std::vector<TrainingExample> HoldoutWindowsLocked() const;
  static constexpr int kGainTile = 8;     // pixels per side of the tiles of the gain's t statistic
  static constexpr int kMapGainTile = 4;  // the same for the gain against the map's targets
  // AbsRel of the finest depth against the windows' ground truth (pixels pooled).
  double HoldoutAbsRel(AdaptiveMvsNetImpl& model, const std::vector<TrainingExample>& windows);
  // The guard's error with the ground truth in place of the depth (where it is valid), and
  // on the depth grid both depths' error with the recorded and with refined source poses.
  void GroundTruthDiagnostics(AdaptiveMvsNetImpl& model,
                              const std::vector<TrainingExample>& windows, GuardDecision* d);
  void RestartCandidate();  // candidate := serving, fresh optimiser; model_mutex_ held
  void Publish();           // serving := candidate, then PublishServing; model_mutex_ held
  void PublishServing();    // the serving model as a new version; model_mutex_ held
  void ApplyTrainMode();
  double ReportedRate() const;  // stats' lr: config lr, or meta_sgd's median rate
  void MaybeSnapshot();         // model_mutex_ held

  Config config_;
  CheckpointInfo info_;
  torch::Device device_;
  SelfSupervisedLossConfig holdout_loss_;

  // Models: only the worker (or StepOnce's caller) trains the candidate; model_mutex_ guards
  // the serving model (saving, publishing) and the candidate against Reset.
  mutable std::mutex model_mutex_;
  AdaptiveMvsNet candidate_{nullptr};
  mutable AdaptiveMvsNet serving_model_{nullptr};
  AdaptiveMvsNet initial_model_{nullptr};  // the start weights, scored by the guard (revert)
  bool serving_is_initial_ = true;         // model_mutex_
  std::shared_ptr<const WeightSet> initial_;
  std::vector<torch::Tensor> trained_params_;
  std::vector<torch::Tensor> anchor_;  // the initial value of each trained tensor
  std::vector<double> anchor_norms_;   // and its norm (floored)
  std::vector<double> param_rates_;    // meta_sgd: each trained tensor's rate (x rate_scale)
  std::unique_ptr<torch::optim::Optimizer> optimizer_;

  // Buffers, counters, worker control.
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<TrainingExample> replay_;
  std::deque<TrainingExample> holdout_;
  std::vector<TrainingExample> holdout_old_;  // reservoir of windows holdout_ pushed out
  int64_t holdout_evicted_ = 0;
  TargetAudit target_sums_;                 // AuditTarget's sums
  std::vector<TrainingExample> rehearsal_;  // rendered windows with exact depth (worker only)
  size_t rehearsal_next_ = 0;
  int64_t windows_seen_ = 0;
  int64_t pending_ = 0;
  int64_t version_ = 0;
  bool busy_ = false;
  bool enabled_ = true;
  bool paused_ = false;  // switched off by SetEnabled(false), not by the config
  bool stop_ = false;
  int consecutive_rejections_ = 0;
  int steps_since_check_ = 0;
  AdaptationStats stats_;
  std::vector<GuardDecision> decisions_;
  std::shared_ptr<const WeightSet> serving_;
  PublishCallback publish_;
  std::mt19937_64 rng_;
  double last_snapshot_time_ = 0;
  double last_step_start_ = 0;  // worker: when its last step began (rate limit)
  std::thread worker_;
};

}  // namespace adaptive_mvs
