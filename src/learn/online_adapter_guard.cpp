// The online adapter's guard check: the candidate, the serving and the initial weights measured
// on the held-out windows (the decision itself is learn/guard_verdict.h), the audit against
// ground truth, the outcome recorded and applied.
#include <torch/types.h>

#include <array>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/guard_verdict.h"
#include "adaptive_mvs/learn/online_adapter.h"
#include "adaptive_mvs/learn/pose_refinement.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"

namespace adaptive_mvs {

double MovedDepthFraction(const std::vector<std::pair<torch::Tensor, torch::Tensor>>& reference,
                          const std::vector<std::pair<torch::Tensor, torch::Tensor>>& other,
                          double threshold, double min_confidence) {
  torch::NoGradGuard no_grad;
  double moved = 0, counted = 0;
  for (size_t i = 0; i < std::min(reference.size(), other.size()); ++i) {
    const torch::Tensor& d0 = reference[i].first;
    const torch::Tensor& d1 = other[i].first;
    if (!d0.sizes().equals(d1.sizes())) continue;
    const torch::Tensor valid = (reference[i].second >= min_confidence) & torch::isfinite(d0) &
                                torch::isfinite(d1) & (d0 > 0);
    const torch::Tensor change = (d1 - d0).abs() / d0.clamp_min(1e-6);
    counted += valid.sum().item<double>();
    moved += (valid & (change > threshold)).sum().item<double>();
  }
  return counted > 0 ? moved / counted : NAN;
}

void OnlineAdapter::CheckNow() {
  std::lock_guard<std::mutex> model_lock(model_mutex_);  // excludes a step in progress
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (steps_since_check_ == 0) return;  // the candidate is what was last judged
  }
  CheckModelLocked();
}

double OnlineAdapter::HoldoutError(AdaptiveMvsNetImpl& model,
                                   const std::vector<TrainingExample>& windows,
                                   std::vector<ReconstructionErrorMap>* maps,
                                   std::vector<std::pair<torch::Tensor, torch::Tensor>>* depths,
                                   std::array<double, 2>* map_error,
                                   std::vector<ReconstructionErrorMap>* map_maps) {
  const bool was_training = model.is_training();
  if (map_error) *map_error = {0, 0};
  model.eval();
  torch::NoGradGuard no_grad;
  double sum = 0;
  if (maps) maps->clear();
  if (depths) depths->clear();
  if (map_maps) map_maps->clear();
  for (const auto& w : windows) {
    ForwardOptions options;
    options.synthesize_views = true;
    try {
      const MvsOutput out = model.forward(w.input, options);
      if (depths) depths->emplace_back(out.depth[0], out.photometric_confidence[0]);
      if (map_error && w.depth_target.defined() &&
          out.depth.sizes().equals(w.depth_target.sizes())) {
        const torch::Tensor valid = w.mask_target & torch::isfinite(out.depth);
        const torch::Tensor error =
            torch::where(valid, (out.depth - w.depth_target).abs() / w.depth_target.clamp_min(1e-6),
                         torch::zeros_like(out.depth));
        (*map_error)[0] += error.sum().item<double>();
        (*map_error)[1] += valid.sum().item<double>();
        if (map_maps) map_maps->push_back({error.unsqueeze(1), valid.unsqueeze(1)});
      }
      sum += SelfSupervisedLoss(out, holdout_loss_).total.item<double>();
      if (maps) {
        for (auto& m : ReconstructionErrorMaps(out, holdout_loss_)) maps->push_back(std::move(m));
      }
    } catch (const NonFiniteLossError&) {
      sum = INFINITY;
    }
  }
  model.train(was_training);
  return windows.empty() ? NAN : sum / static_cast<double>(windows.size());
}

double OnlineAdapter::HoldoutAbsRel(AdaptiveMvsNetImpl& model,
                                    const std::vector<TrainingExample>& windows) {
  const bool was_training = model.is_training();
  model.eval();
  torch::NoGradGuard no_grad;
  double sum = 0, count = 0;
  for (const auto& w : windows) {
    const MvsOutput out = model.forward(w.input, ForwardOptions());
    const bool fine = out.finest_stride() == 2 && w.depth_gt_fine.defined();
    const torch::Tensor& gt = fine ? w.depth_gt_fine : w.depth_gt;
    const torch::Tensor& mask = fine ? w.mask_gt_fine : w.mask_gt;
    const torch::Tensor depth = fine ? out.finest_depth() : out.depth;
    if (!depth.sizes().equals(gt.sizes())) continue;
    const torch::Tensor valid = mask & (gt > 0) & torch::isfinite(depth);
    const double n = valid.sum().item<double>();
    if (n <= 0) continue;
    sum += ((depth - gt).abs() / gt.clamp_min(1e-6)).masked_select(valid).sum().item<double>();
    count += n;
  }
  model.train(was_training);
  return count > 0 ? sum / count : NAN;
}

void OnlineAdapter::GroundTruthDiagnostics(AdaptiveMvsNetImpl& model,
                                           const std::vector<TrainingExample>& windows,
                                           GuardDecision* d) {
  const bool was_training = model.is_training();
  model.eval();
  double sum = 0;
  int n = 0;
  double coarse[4] = {0, 0, 0, 0};  // serving / GT with recorded poses, then refined
  double valid[2] = {0, 0};         // share of pixels the sources see: served / GT depth
  PoseRefinementConfig refine;
  refine.loss = holdout_loss_;
  for (const auto& w : windows) {
    MvsOutput out;
    double served_valid = NAN;
    {
      torch::NoGradGuard no_grad;
      ForwardOptions options;
      options.synthesize_views = true;
      out = model.forward(w.input, options);
      try {
        served_valid = SelfSupervisedLoss(out, holdout_loss_).valid_fraction;
      } catch (const NonFiniteLossError&) {
      }
    }
    const torch::Tensor served = out.depth;
    // The ground truth where it is valid, the model's depth elsewhere; the views warped with it.
    const auto substitute = [](const torch::Tensor& depth, const torch::Tensor& gt,
                               const torch::Tensor& mask) {
      if (!gt.defined() || !depth.sizes().equals(gt.sizes())) return depth;
      return torch::where(mask & (gt > 0), gt, depth);
    };
    try {
      torch::NoGradGuard no_grad;
      out.depth = substitute(out.depth, w.depth_gt, w.mask_gt);
      out.views = SynthesizeViews(w.input, out.depth, &out.reference_small);
      if (out.depth_refined.defined()) {
        out.depth_refined = substitute(out.depth_refined, w.depth_gt_fine, w.mask_gt_fine);
        out.views_refined = SynthesizeViews(w.input, out.depth_refined, &out.reference_half, 2);
      }
      const LossTerms t = SelfSupervisedLoss(out, holdout_loss_);
      sum += t.total.item<double>();
      valid[0] += served_valid;
      valid[1] += t.valid_fraction;
    } catch (const NonFiniteLossError&) {
      continue;
    }
    // Pose error or depth error: both depths with the recorded and with refined source poses.
    const PoseRefinementResult rs = RefineSourcePoses(w.input, served, refine);
    const PoseRefinementResult rg = RefineSourcePoses(w.input, out.depth, refine);
    coarse[0] += rs.initial_loss;
    coarse[1] += rg.initial_loss;
    coarse[2] += rs.final_loss;
    coarse[3] += rg.final_loss;
    ++n;
  }
  model.train(was_training);
  d->photometric_ground_truth = n > 0 ? sum / n : NAN;
  d->valid_serving = n > 0 ? valid[0] / n : NAN;
  d->valid_ground_truth = n > 0 ? valid[1] / n : NAN;
  d->coarse_serving = n > 0 ? coarse[0] / n : NAN;
  d->coarse_ground_truth = n > 0 ? coarse[1] / n : NAN;
  d->coarse_serving_refined_poses = n > 0 ? coarse[2] / n : NAN;
  d->coarse_ground_truth_refined_poses = n > 0 ? coarse[3] / n : NAN;
}

GuardEvidence OnlineAdapter::MeasureGuard(const std::vector<TrainingExample>& windows,
                                          bool score_initial) {
  GuardEvidence e;
  std::vector<ReconstructionErrorMap> maps_candidate, maps_serving;
  std::vector<std::pair<torch::Tensor, torch::Tensor>> depth_candidate, depth_serving,
      depth_initial;
  const bool judge_moves = config_.max_moved_fraction > 0;
  const bool judge_map = config_.guard_judge != "photometric";
  std::array<double, 2> map_candidate{0, 0}, map_serving{0, 0}, map_initial{0, 0};
  std::vector<ReconstructionErrorMap> map_maps_candidate, map_maps_serving;
  e.err_candidate =
      HoldoutError(*candidate_, windows, &maps_candidate, judge_moves ? &depth_candidate : nullptr,
                   &map_candidate, judge_map ? &map_maps_candidate : nullptr);
  e.err_serving =
      HoldoutError(*serving_model_, windows, &maps_serving, judge_moves ? &depth_serving : nullptr,
                   &map_serving, judge_map ? &map_maps_serving : nullptr);
  if (map_serving[1] > 0 && map_candidate[1] > 0) {
    e.map_err_serving = map_serving[0] / map_serving[1];
    e.map_err_candidate = map_candidate[0] / map_candidate[1];
    if (judge_map && map_maps_serving.size() == map_maps_candidate.size()) {
      e.map_gain_t = PairedTileGain(map_maps_serving, map_maps_candidate, kMapGainTile);
    }
  }
  if (std::isfinite(e.err_candidate) && std::isfinite(e.err_serving)) {
    e.gain_t = PairedTileGain(maps_serving, maps_candidate, kGainTile);
  }
  if (score_initial) {
    e.err_initial = HoldoutError(*initial_model_, windows, nullptr,
                                 judge_moves ? &depth_initial : nullptr, &map_initial);
    if (map_initial[1] > 0) e.map_err_initial = map_initial[0] / map_initial[1];
  }
  if (judge_moves) {
    // Against the initial weights' depth while the serving weights have left them.
    e.moved = MovedDepthFraction(score_initial ? depth_initial : depth_serving, depth_candidate,
                                 config_.move_threshold, config_.move_min_confidence);
  }
  return e;
}

void OnlineAdapter::AuditWithGroundTruth(const std::vector<TrainingExample>& windows,
                                         bool score_initial, GuardDecision* d) {
  std::vector<TrainingExample> scored;
  for (const auto& w : windows) {
    if (w.depth_gt.defined()) scored.push_back(w);
  }
  if (scored.empty()) return;
  d->windows = static_cast<int>(scored.size());
  d->abs_rel_candidate = HoldoutAbsRel(*candidate_, scored);
  d->abs_rel_serving = HoldoutAbsRel(*serving_model_, scored);
  if (score_initial) d->abs_rel_initial = HoldoutAbsRel(*initial_model_, scored);
  GroundTruthDiagnostics(*serving_model_, scored, d);
}

void OnlineAdapter::RecordAuditLocked(const GuardEvidence& e, const GuardVerdict& v,
                                      GuardDecision* d) {
  d->moved_fraction = e.moved;
  d->map_error_serving = e.map_err_serving;
  d->map_error_candidate = e.map_err_candidate;
  d->step = stats_.steps;
  d->accepted = v.accept;
  d->reverted = v.revert;
  d->photometric_serving = e.err_serving;
  d->photometric_candidate = e.err_candidate;
  d->photometric_initial = e.err_initial;
  d->gain_t = e.gain_t;
  decisions_.push_back(*d);
  ++stats_.audited_decisions;
  if (v.revert) {
    if (d->abs_rel_initial < d->abs_rel_serving) ++stats_.reverted_better;
    if (d->abs_rel_initial > d->abs_rel_serving) ++stats_.reverted_worse;
  } else {
    const bool better = d->abs_rel_candidate < d->abs_rel_serving;
    const bool worse = d->abs_rel_candidate > d->abs_rel_serving;
    if (v.accept && worse) ++stats_.accepted_worse;
    if (!v.accept && better) ++stats_.rejected_better;
  }
}

bool OnlineAdapter::RecordRejectionLocked(const GuardEvidence& e, const GuardVerdict& v) {
  ++stats_.rejected_updates;
  if (v.map_worse) {
    ++stats_.rejected_map;
    stats_.last_event = "step " + std::to_string(stats_.steps) +
                        ": candidate rejected, it agrees less with the map's consistent "
                        "depth (relative error " +
                        std::to_string(e.map_err_candidate) + " against " +
                        std::to_string(e.map_err_serving) + ")";
  }
  if (v.moved_too_much) {
    ++stats_.rejected_moved;
    stats_.last_event = "step " + std::to_string(stats_.steps) + ": candidate rejected, it moves " +
                        std::to_string(e.moved) + " of the confident held-out depth by more than " +
                        std::to_string(config_.move_threshold) + " with a gain t of " +
                        std::to_string(e.gain_t) + " < " + std::to_string(config_.moved_gain_t);
  }
  if (v.map_not_better) {
    ++stats_.rejected_map;
    stats_.last_event =
        "step " + std::to_string(stats_.steps) +
        ": candidate rejected, it does not agree consistently better with the map's depth (" +
        (std::isnan(e.map_err_serving)
             ? std::string("no map targets on the held-out windows")
             : "relative error " + std::to_string(e.map_err_candidate) + " against " +
                   std::to_string(e.map_err_serving) + ", t " + std::to_string(e.map_gain_t) +
                   "; photometric error " + std::to_string(e.err_candidate) + " against " +
                   std::to_string(e.err_serving)) +
        ")";
  }
  if (v.inconsistent) {
    ++stats_.rejected_inconsistent;
    stats_.last_event =
        "step " + std::to_string(stats_.steps) +
        ": candidate rejected, its held-out gain is not consistent (" +
        (std::isnan(e.gain_t)
             ? std::string("fewer than 2 tiles that both weights see")
             : "t " + std::to_string(e.gain_t) + " < " + std::to_string(config_.min_gain_t)) +
        ")";
  }
  if (++consecutive_rejections_ < config_.reset_after_rejections) return false;
  consecutive_rejections_ = 0;
  stats_.last_event = "candidate rejected " + std::to_string(config_.reset_after_rejections) +
                      " times in a row: restarted from the serving weights";
  return true;
}

void OnlineAdapter::CheckModelLocked() {
  std::vector<TrainingExample> windows;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    steps_since_check_ = 0;
    windows = HoldoutWindowsLocked();
  }
  if (config_.guard && windows.empty()) return;  // nothing to judge on yet: keep adapting
  // The initial weights are a third contender once the serving weights have left them.
  const bool score_initial =
      config_.guard && config_.revert_to_initial && initial_model_ && !serving_is_initial_;
  GuardEvidence e;
  if (config_.guard) e = MeasureGuard(windows, score_initial);
  const GuardVerdict v = DecideGuard(e, config_);
  // The audit: the same decision seen with ground truth (scored replays only; never decides).
  GuardDecision decision;
  if (config_.audit) AuditWithGroundTruth(windows, score_initial, &decision);
  bool restart = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.holdout_error_candidate = e.err_candidate;
    stats_.holdout_error_serving = e.err_serving;
    stats_.holdout_gain_t = e.gain_t;
    stats_.holdout_moved_fraction = e.moved;
    stats_.holdout_map_error_serving = e.map_err_serving;
    stats_.holdout_map_error_candidate = e.map_err_candidate;
    if (decision.windows > 0) RecordAuditLocked(e, v, &decision);
    if (v.revert) {
      ++stats_.reverts;
      consecutive_rejections_ = 0;
      stats_.last_event = "step " + std::to_string(stats_.steps) +
                          ": the initial weights reconstruct the held-out windows better (" +
                          std::to_string(e.err_initial) + ") than the adapted ones (" +
                          std::to_string(e.err_serving) + "): back to the initial weights";
    } else if (v.accept) {
      ++stats_.accepted_updates;
      if (v.by_map) ++stats_.accepted_by_map;
      consecutive_rejections_ = 0;
    } else {
      restart = RecordRejectionLocked(e, v);
    }
  }
  if (v.revert) {
    LoadWeights(*initial_, *serving_model_);
    serving_is_initial_ = true;
    RestartCandidate();
    PublishServing();
  } else if (v.accept) {
    Publish();
  } else if (restart) {
    RestartCandidate();
  }
}

}  // namespace adaptive_mvs
