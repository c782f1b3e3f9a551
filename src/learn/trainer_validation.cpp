// The trainer's validation: depth errors and losses on the validation data, shared out over
// the processes.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/distributed.h"
#include "adaptive_mvs/learn/trainer.h"

namespace adaptive_mvs {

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

namespace {

// The samples scored: val_samples spread over all, or val_samples_per_source from each dataset
// (each also scored on its own).
std::vector<size_t> ValidationPicks(const TrainingData& val, const TrainConfig& config) {
  const size_t n = val.size();
  std::vector<size_t> picks;
  if (config.val_samples_per_source > 0) {
    std::vector<std::vector<size_t>> of(val.num_datasets());
    for (size_t i = 0; i < n; ++i) of[val.dataset_of(i)].push_back(i);
    for (const auto& indices : of) {
      const size_t m = std::min(indices.size(), static_cast<size_t>(config.val_samples_per_source));
      for (size_t k = 0; k < m; ++k) picks.push_back(indices[k * indices.size() / m]);
    }
  } else {
    const size_t count =
        config.val_samples > 0 ? std::min(n, static_cast<size_t>(config.val_samples)) : n;
    for (size_t k = 0; k < count; ++k) picks.push_back(k * n / count);
  }
  return picks;
}

// What a validation adds up: the depth errors (all, coarse, per source), the losses.
struct ValidationSums {
  explicit ValidationSums(const TrainConfig& config, size_t sources)
      : acc(config.abs_thresholds), by_source(sources), source_samples(sources, 0.0) {}
  DepthErrorAccumulator acc, coarse;
  std::vector<DepthErrorAccumulator> by_source;
  std::vector<double> source_samples;
  double sup = 0, self = 0;
  int64_t sup_count = 0, self_count = 0;
};

// One validation example into the sums (`source`: its dataset's accumulator, or null).
void ScoreExample(AdaptiveMvsNetImpl& model, TrainingExample ex, const TrainConfig& config,
                  const SelfSupervisedLossConfig& loss_config, DepthErrorAccumulator* source,
                  ValidationSums* sums) {
  if (config.range_jitter > 1) {  // the median widening of the training draws
    const double f = std::sqrt(config.range_jitter);
    const bool outer = config.per_sample_range;
    WidenDepthRange(&ex, f, f, config.depth_sampling_enum(), outer ? config.depth_min : 0,
                    outer ? config.depth_max : 0);
  }
  torch::NoGradGuard no_grad;
  ForwardOptions options;
  options.synthesize_views = true;
  const MvsOutput out = model.forward(ex.input, options);
  try {
    sums->self += SelfSupervisedLoss(out, loss_config).total.item<double>();
    ++sums->self_count;
  } catch (const NonFiniteLossError&) {
  }
  if (!ex.depth_gt.defined()) return;
  if (out.refined() && ex.depth_gt_fine.defined()) {
    sums->acc.Add(out.depth_refined, ex.depth_gt_fine, ex.mask_gt_fine);
    sums->coarse.Add(out.depth, ex.depth_gt, ex.mask_gt);
    if (source) source->Add(out.depth_refined, ex.depth_gt_fine, ex.mask_gt_fine);
  } else {
    sums->acc.Add(out.depth, ex.depth_gt, ex.mask_gt);
    if (source) source->Add(out.depth, ex.depth_gt, ex.mask_gt);
  }
  const double l = SupervisedLoss(out, ex, config.relative_sup_loss()).item<double>();
  if (std::isfinite(l)) {
    sums->sup += l;
    ++sums->sup_count;
  }
}

// Each process validated its share: the sums of all, in every process.
void SumOverProcesses(Distributed& dist, const TrainConfig& config, ValidationSums* v) {
  const size_t depth_sums = v->acc.Sums().size();
  std::vector<double> sums = v->acc.Sums();
  const std::vector<double> coarse_sums = v->coarse.Sums();
  sums.insert(sums.end(), coarse_sums.begin(), coarse_sums.end());
  sums.insert(sums.end(), {v->sup, static_cast<double>(v->sup_count), v->self,
                           static_cast<double>(v->self_count)});
  const size_t fixed_sums = sums.size();
  for (const DepthErrorAccumulator& a : v->by_source) {
    const std::vector<double> part = a.Sums();
    sums.insert(sums.end(), part.begin(), part.end());
  }
  sums.insert(sums.end(), v->source_samples.begin(), v->source_samples.end());
  sums = dist.AllReduceSum(sums);
  size_t at = fixed_sums;
  for (DepthErrorAccumulator& a : v->by_source) {
    const size_t len = a.Sums().size();
    DepthErrorAccumulator total;
    total.AddSums(std::vector<double>(sums.begin() + at, sums.begin() + at + len));
    a = total;
    at += len;
  }
  for (double& c : v->source_samples) c = sums[at++];
  v->acc = DepthErrorAccumulator(config.abs_thresholds);
  v->coarse = DepthErrorAccumulator();
  v->acc.AddSums(std::vector<double>(sums.begin(), sums.begin() + depth_sums));
  v->coarse.AddSums(std::vector<double>(sums.begin() + depth_sums,
                                        sums.begin() + depth_sums + coarse_sums.size()));
  const double* tail = sums.data() + depth_sums + coarse_sums.size();
  v->sup = tail[0];
  v->sup_count = static_cast<int64_t>(std::llround(tail[1]));
  v->self = tail[2];
  v->self_count = static_cast<int64_t>(std::llround(tail[3]));
}

// The metrics of the sums, into v (its step and thresholds set).
void FillResult(const ValidationSums& sums, const TrainingData& val, ValidationResult* v) {
  v->sup = sums.sup_count ? sums.sup / sums.sup_count : NAN;
  v->self = sums.self_count ? sums.self / sums.self_count : NAN;
  v->abs_rel = sums.acc.abs_rel();
  v->mae = sums.acc.mae();
  v->rmse = sums.acc.rmse();
  v->delta_125 = sums.acc.delta_125();
  for (size_t i = 0; i < v->thresholds.size(); ++i) v->within.push_back(sums.acc.within(i));
  if (sums.coarse.count() > 0) {
    v->coarse_abs_rel = sums.coarse.abs_rel();
    v->coarse_mae = sums.coarse.mae();
  }
  for (size_t d = 0; d < sums.by_source.size(); ++d) {
    ValidationResult::Source src;
    src.name = val.dataset_name(d);
    src.samples = static_cast<int64_t>(std::llround(sums.source_samples[d]));
    if (sums.by_source[d].count() > 0) {
      src.abs_rel = sums.by_source[d].abs_rel();
      src.mae = sums.by_source[d].mae();
      src.delta_125 = sums.by_source[d].delta_125();
    }
    v->sources.push_back(src);
  }
}

}  // namespace

ValidationResult Trainer::Validate() {
  ValidationResult v;
  v.step = step_;
  v.thresholds = config_.abs_thresholds;
  if (!val_ || val_->size() == 0) return v;
  model_->eval();
  const SelfSupervisedLossConfig loss_config = SelfLossConfigFor(config_);
  const std::vector<size_t> picks = ValidationPicks(*val_, config_);
  const bool per_source = config_.val_samples_per_source > 0;
  ValidationSums sums(config_, per_source ? val_->num_datasets() : 0);
  const size_t count = picks.size();
  for (size_t k = static_cast<size_t>(rank_); k < count; k += static_cast<size_t>(world_)) {
    TrainingExample ex = val_->Get(picks[k]);
    DepthErrorAccumulator* source =
        per_source ? &sums.by_source[val_->dataset_of(picks[k])] : nullptr;
    if (source) sums.source_samples[val_->dataset_of(picks[k])] += 1;
    ScoreExample(*model_, std::move(ex), config_, loss_config, source, &sums);
  }
  if (dist_) SumOverProcesses(*dist_, config_, &sums);
  v.samples = static_cast<int64_t>(count);
  FillResult(sums, *val_, &v);
  return v;
}

}  // namespace adaptive_mvs
