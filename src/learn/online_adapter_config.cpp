// The online adapter's settings: their field table and Validate.
#include "adaptive_mvs/learn/online_adapter_config.h"

#include <algorithm>
#include <cmath>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/text_values.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"

namespace adaptive_mvs {
namespace {

// The optimiser, its rate and the adapted parts.
void ValidateOptimiser(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.optimizer == "adam" || c.optimizer == "sgd" || c.optimizer == "meta_sgd",
               name(c.optimizer),
               "must be adam, sgd or meta_sgd (the weights' learned inner rates), not '" +
                   c.optimizer + "'");
  RequireField(std::isfinite(c.rate_scale) && c.rate_scale > 0 && c.rate_scale <= 1e4,
               name(c.rate_scale), "must be in (0, 1e4]");
  RequireField(std::isfinite(c.lr) && c.lr > 0 && c.lr < 1, name(c.lr), "must be in (0, 1)");
  RequireField(std::isfinite(c.grad_clip), name(c.grad_clip), "must be a number (<= 0: off)");
  for (const std::string& part : c.PartList()) {
    RequireField(part == "feature" || part == "cost_regularization" || part == "refine",
                 name(c.parts),
                 "must be all or a comma-separated list of feature, cost_regularization, refine "
                 "(C_tau is never adapted), not '" +
                     c.parts + "'");
  }
}

// When the worker steps, on what windows and how many of them.
void ValidateBudget(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.budget == "keyframes" || c.budget == "continuous", name(c.budget),
               "must be keyframes (" + name(c.steps_per_keyframe) +
                   " per keyframe) or continuous (whenever the worker is free), not '" + c.budget +
                   "'");
  RequireField(std::isfinite(c.max_steps_per_second) && c.max_steps_per_second >= 0,
               name(c.max_steps_per_second), "must be >= 0 (0 = no limit)");
  RequireField(c.steps_per_keyframe >= 0 && c.steps_per_keyframe <= 100, name(c.steps_per_keyframe),
               "must be 0..100");
  for (const int* size : {&c.max_input_width, &c.max_input_height}) {
    RequireField(*size == 0 || (*size >= 32 && *size <= 4096), name(*size),
                 "must be 0 (the inference window's size) or 32..4096 pixels");
  }
  RequireField(c.max_pending_steps >= 1, name(c.max_pending_steps), "must be >= 1");
  RequireField(c.replay_size >= 1, name(c.replay_size), "must be >= 1 window");
  RequireField(c.step_windows >= 1 && c.step_windows <= c.replay_size, name(c.step_windows),
               "must be 1.." + name(c.replay_size) + " (" + std::to_string(c.replay_size) +
                   ") windows per step");
  RequireField(
      std::isfinite(c.min_parallax_deg) && c.min_parallax_deg >= 0 && c.min_parallax_deg < 90,
      name(c.min_parallax_deg), "must be in [0, 90) degrees (0 = every window)");
  RequireField(c.loss_views >= 0 && c.loss_views <= 14, name(c.loss_views),
               "must be 0..14 views (0 = the loss warps the cost volume's sources)");
}

// The held-out windows and the guard that judges a candidate on them.
void ValidateGuard(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.holdout_every >= 2, name(c.holdout_every),
               "must be >= 2 (every n-th window is held out, the others are trained on)");
  RequireField(c.holdout_size >= 1, name(c.holdout_size), "must be >= 1 window");
  RequireField(c.validate_every >= 1, name(c.validate_every), "must be >= 1 step");
  RequireField(std::isfinite(c.min_improvement) && c.min_improvement > -1 && c.min_improvement < 1,
               name(c.min_improvement), "must be in (-1, 1) (relative)");
  RequireField(std::isfinite(c.min_gain_t) && c.min_gain_t >= 0, name(c.min_gain_t),
               "must be >= 0 (a t statistic; 0 = off)");
  RequireField(c.reset_after_rejections >= 1, name(c.reset_after_rejections), "must be >= 1");
  RequireField(
      std::isfinite(c.max_moved_fraction) && c.max_moved_fraction >= 0 && c.max_moved_fraction <= 1,
      name(c.max_moved_fraction), "must be in [0, 1] (a share of pixels; 0 = off)");
  RequireField(std::isfinite(c.move_threshold) && c.move_threshold > 0 && c.move_threshold < 1,
               name(c.move_threshold), "must be in (0, 1) (relative depth change, 0.05 = 5 %)");
  RequireField(std::isfinite(c.move_min_confidence) && c.move_min_confidence >= 0 &&
                   c.move_min_confidence < 1,
               name(c.move_min_confidence), "must be in [0, 1)");
  RequireField(std::isfinite(c.moved_gain_t) && c.moved_gain_t >= 0, name(c.moved_gain_t),
               "must be >= 0 (a t statistic)");
  RequireField(std::isfinite(c.map_agreement_tolerance) && c.map_agreement_tolerance >= 0 &&
                   c.map_agreement_tolerance < 1,
               name(c.map_agreement_tolerance),
               "must be in [0, 1) (an increase of a mean relative error)");
  RequireField(
      c.guard_judge == "photometric" || c.guard_judge == "map" || c.guard_judge == "either",
      name(c.guard_judge),
      "must be photometric, map (the held-out windows' map targets) or either, not '" +
          c.guard_judge + "'");
  RequireField(std::isfinite(c.map_photometric_tolerance) && c.map_photometric_tolerance >= 0 &&
                   c.map_photometric_tolerance < 1,
               name(c.map_photometric_tolerance),
               "must be in [0, 1) (a relative rise of the photometric error)");
  RequireField(c.holdout_old >= 0 && c.holdout_old < c.holdout_size, name(c.holdout_old),
               "must be 0.." + std::to_string(c.holdout_size - 1) + " (fewer than " +
                   name(c.holdout_size) + ": the newest window always has a place)");
}

// The weights of L_self and of the self-training targets, and how targets are made.
void ValidateSelfTraining(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(std::isfinite(c.selftrain_weight) && c.selftrain_weight >= 0,
               name(c.selftrain_weight), "must be >= 0 (0 = off)");
  RequireField(std::isfinite(c.self_weight) && c.self_weight >= 0, name(c.self_weight),
               "must be >= 0 (0 = no L_self)");
  RequireField(c.self_weight > 0 || c.selftrain_weight > 0, name(c.self_weight),
               "and " + name(c.selftrain_weight) + " are both 0: a step would learn nothing");
  RequireField(c.selftrain_min_views >= 1 && c.selftrain_min_views <= 16,
               name(c.selftrain_min_views), "must be 1..16 other keyframes");
  RequireField(std::isfinite(c.selftrain_min_confidence) && c.selftrain_min_confidence >= 0 &&
                   c.selftrain_min_confidence < 1,
               name(c.selftrain_min_confidence), "must be in [0, 1)");
  RequireField(std::isfinite(c.selftrain_max_relative_depth) &&
                   c.selftrain_max_relative_depth > 0 && c.selftrain_max_relative_depth < 1,
               name(c.selftrain_max_relative_depth), "must be in (0, 1) (0.01 = 1 %)");
}

// Rehearsal on rendered windows.
void ValidateRehearsal(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.rehearsal_every >= 0, name(c.rehearsal_every), "must be >= 0 steps (0 = off)");
  RequireField(std::isfinite(c.rehearsal_weight) && c.rehearsal_weight > 0,
               name(c.rehearsal_weight), "must be > 0");
  RequireField(c.rehearsal_windows >= 1 && c.rehearsal_windows <= 64, name(c.rehearsal_windows),
               "must be 1..64 windows");
  bool known = false;
  std::string names;
  for (const SyntheticDomainInfo& d : SyntheticDomains()) {
    known = known || d.name == c.rehearsal_domain;
    names += (names.empty() ? "" : ", ") + d.name;
  }
  RequireField(known, name(c.rehearsal_domain),
               "'" + c.rehearsal_domain + "' is not a rendered domain; one of " + names);
}

// The anchor to the initial weights and the divergence rollback.
void ValidateDivergence(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(std::isfinite(c.anchor_weight) && c.anchor_weight >= 0, name(c.anchor_weight),
               "must be >= 0 (0 = off)");
  RequireField(std::isfinite(c.selftrain_plane_max_residual) &&
                   c.selftrain_plane_max_residual > 0 && c.selftrain_plane_max_residual < 1,
               name(c.selftrain_plane_max_residual), "must be in (0, 1) (0.02 = 2 %)");
  RequireField(std::isfinite(c.keep_weight) && c.keep_weight >= 0, name(c.keep_weight),
               "must be >= 0 (0 = off)");
  RequireField(std::isfinite(c.max_drift) && c.max_drift >= 0, name(c.max_drift),
               "must be >= 0 (relative distance; 0 = off)");
  RequireField(std::isfinite(c.divergence_factor) && c.divergence_factor > 1,
               name(c.divergence_factor), "must be > 1");
  RequireField(c.divergence_warmup >= 0, name(c.divergence_warmup), "must be >= 0 steps");
  RequireField(c.loss_running_decay >= 0 && c.loss_running_decay < 1, name(c.loss_running_decay),
               "must be in [0, 1)");
}

// The adaptation loss.
void ValidateLoss(const OnlineAdapterConfig& c, const ConfigFieldNamer& name) {
  RequireField(c.loss.view_reduction == "sum" || c.loss.view_reduction == "min",
               name(c.loss.view_reduction),
               "must be sum (each source's error added) or min (per pixel the source that sees it "
               "best), not '" +
                   c.loss.view_reduction + "'");
  for (const double* g :
       {&c.loss.gamma_photo, &c.loss.gamma_ssim, &c.loss.gamma_smooth, &c.loss.gamma_mask}) {
    RequireField(std::isfinite(*g) && *g >= 0, name(*g), "loss weights must be >= 0");
  }
}

}  // namespace

const std::vector<ConfigField<OnlineAdapterConfig>>& OnlineAdapterConfigFields() {
  static const std::vector<ConfigField<OnlineAdapterConfig>> fields = [] {
    using A = OnlineAdapterConfig;
    std::vector<ConfigField<OnlineAdapterConfig>> f;
    f.push_back(MakeConfigField("adaptation_enabled", "adapt the network online", &A::enabled));
    f.push_back(MakeConfigField("adaptation_optimizer",
                                "adam | sgd | meta_sgd (SGD at the weights' learned inner rates)",
                                &A::optimizer));
    f.push_back(MakeConfigField("adaptation_lr",
                                "learning rate of the self-supervised steps (adam, sgd)", &A::lr));
    f.push_back(MakeConfigField("adaptation_rate_scale",
                                "meta_sgd: factor on every learned inner rate", &A::rate_scale));
    f.push_back(
        MakeConfigField("adaptation_grad_clip", "max gradient norm (<= 0: off)", &A::grad_clip));
    f.push_back(MakeConfigField("adaptation_parts",
                                "parts adapted: all | a comma-separated list of feature, "
                                "cost_regularization, refine",
                                &A::parts));
    f.push_back(MakeConfigField("adaptation_freeze_bn", "BatchNorm keeps its running statistics",
                                &A::freeze_bn));
    f.push_back(MakeConfigField("adaptation_budget",
                                "keyframes (steps_per_keyframe per keyframe) | "
                                "continuous (whenever the worker is free)",
                                &A::budget));
    f.push_back(MakeConfigField("adaptation_max_steps_per_second",
                                "continuous budget: steps per second "
                                "at most (0 = no limit)",
                                &A::max_steps_per_second));
    f.push_back(MakeConfigField("adaptation_steps_per_keyframe", "steps granted per keyframe",
                                &A::steps_per_keyframe));
    f.push_back(MakeConfigField("adaptation_max_pending_steps", "granted steps waiting at most",
                                &A::max_pending_steps));
    f.push_back(
        MakeConfigField("adaptation_replay_size", "windows in the replay buffer", &A::replay_size));
    f.push_back(MakeConfigField("adaptation_step_windows",
                                "windows per step: 1 = one from the replay "
                                "buffer, B = the newest + B-1 replayed",
                                &A::step_windows));
    f.push_back(MakeConfigField("adaptation_min_parallax_deg",
                                "windows under this parallax are not "
                                "adapted on (degrees, 0 = off)",
                                &A::min_parallax_deg));
    f.push_back(MakeConfigField("adaptation_loss_views",
                                "later keyframes warped for a window's loss "
                                "in place of its own sources (0 = off)",
                                &A::loss_views));
    f.push_back(MakeConfigField("adaptation_max_input_width",
                                "adaptation windows scaled down to fit "
                                "(pixels, 0 = the inference window's)",
                                &A::max_input_width));
    f.push_back(MakeConfigField("adaptation_max_input_height",
                                "adaptation window height limit (pixels, "
                                "0 = the inference window's)",
                                &A::max_input_height));
    f.push_back(MakeConfigField("adaptation_guard",
                                "accept adapted weights only when the held-out "
                                "photometric error improves",
                                &A::guard));
    f.push_back(MakeConfigField("adaptation_holdout_every", "every n-th window is held out",
                                &A::holdout_every));
    f.push_back(
        MakeConfigField("adaptation_holdout_size", "held-out windows kept", &A::holdout_size));
    f.push_back(MakeConfigField("adaptation_validate_every", "steps between guard checks",
                                &A::validate_every));
    f.push_back(MakeConfigField("adaptation_min_improvement",
                                "relative held-out gain needed to accept", &A::min_improvement));
    f.push_back(MakeConfigField("adaptation_min_gain_t",
                                "held-out gain over its standard error across 8x8 tiles "
                                "needed to accept (0 = off)",
                                &A::min_gain_t));
    f.push_back(MakeConfigField("adaptation_reset_after_rejections",
                                "restart the candidate after this "
                                "many rejections in a row",
                                &A::reset_after_rejections));
    f.push_back(MakeConfigField("adaptation_revert_to_initial",
                                "go back to the initial weights when they beat the "
                                "adapted ones on the held-out windows",
                                &A::revert_to_initial));
    f.push_back(MakeConfigField("adaptation_max_moved_fraction",
                                "confident held-out pixels the candidate may move without a "
                                "gain of moved_gain_t (0 = off)",
                                &A::max_moved_fraction));
    f.push_back(MakeConfigField("adaptation_move_threshold",
                                "relative depth change that counts as moved", &A::move_threshold));
    f.push_back(MakeConfigField("adaptation_move_min_confidence",
                                "initial weights' confidence of the pixels counted",
                                &A::move_min_confidence));
    f.push_back(MakeConfigField("adaptation_moved_gain_t",
                                "gain t statistic a candidate that moved more needs",
                                &A::moved_gain_t));
    f.push_back(MakeConfigField("adaptation_map_agreement",
                                "reject candidates that agree less with the map's consistent "
                                "depth on the held-out windows",
                                &A::map_agreement));
    f.push_back(MakeConfigField("adaptation_map_agreement_tolerance",
                                "increase of that mean relative error still accepted",
                                &A::map_agreement_tolerance));
    f.push_back(MakeConfigField("adaptation_guard_judge",
                                "what a candidate must be better at: photometric, map (the "
                                "map's consistent depth on the held-out windows) or either",
                                &A::guard_judge));
    f.push_back(MakeConfigField("adaptation_map_photometric_tolerance",
                                "map judge: relative rise of the photometric error allowed",
                                &A::map_photometric_tolerance));
    f.push_back(MakeConfigField("adaptation_holdout_old",
                                "held-out places kept for a sample of older windows",
                                &A::holdout_old));
    f.push_back(MakeConfigField("adaptation_selftrain_weight",
                                "weight of the self-training term on depth that agrees across "
                                "keyframes (0 = off)",
                                &A::selftrain_weight));
    f.push_back(
        MakeConfigField("adaptation_self_weight", "weight of L_self in a step", &A::self_weight));
    f.push_back(MakeConfigField("adaptation_selftrain_min_views",
                                "other keyframes a target pixel agrees with",
                                &A::selftrain_min_views));
    f.push_back(MakeConfigField("adaptation_selftrain_min_confidence",
                                "reference confidence a target pixel needs",
                                &A::selftrain_min_confidence));
    f.push_back(MakeConfigField("adaptation_selftrain_max_relative_depth",
                                "relative depth difference of agreeing keyframes",
                                &A::selftrain_max_relative_depth));
    f.push_back(MakeConfigField("adaptation_selftrain_plane_fill",
                                "targets also on the planes that a tile's targets lie on",
                                &A::selftrain_plane_fill));
    f.push_back(MakeConfigField("adaptation_selftrain_plane_max_residual",
                                "relative depth of a tile's targets off their plane",
                                &A::selftrain_plane_max_residual));
    f.push_back(MakeConfigField("adaptation_oracle",
                                "measurements only: steps learn the windows' ground truth "
                                "in place of L_self",
                                &A::oracle));
    f.push_back(MakeConfigField("adaptation_rehearsal_every",
                                "every n-th step also learns a rendered window with its depth "
                                "(0 = off)",
                                &A::rehearsal_every));
    f.push_back(MakeConfigField("adaptation_rehearsal_weight", "weight of the rehearsal loss",
                                &A::rehearsal_weight));
    f.push_back(MakeConfigField("adaptation_rehearsal_domain",
                                "rendered domain of the rehearsal windows", &A::rehearsal_domain));
    f.push_back(MakeConfigField("adaptation_rehearsal_windows", "rehearsal windows rendered",
                                &A::rehearsal_windows));
    f.push_back(MakeConfigField("adaptation_anchor_weight",
                                "L2-SP pull towards the initial weights (0 = off)",
                                &A::anchor_weight));
    f.push_back(MakeConfigField("adaptation_keep_weight",
                                "weight of the pull of the depth towards the initial weights' "
                                "depth off the map's targets (0 = off)",
                                &A::keep_weight));
    f.push_back(MakeConfigField("adaptation_max_drift",
                                "adapted tensors stay within this relative distance of the "
                                "initial ones (0 = off)",
                                &A::max_drift));
    f.push_back(MakeConfigField("adaptation_divergence_factor",
                                "loss above this x its running mean = "
                                "divergence",
                                &A::divergence_factor));
    f.push_back(MakeConfigField("adaptation_divergence_warmup",
                                "steps before the running-mean test", &A::divergence_warmup));
    f.push_back(MakeConfigField("adaptation_loss_running_decay", "decay of the loss's running mean",
                                &A::loss_running_decay));
    f.push_back(MakeConfigField("adaptation_snapshot_every_s",
                                "seconds between weight snapshots (0 = "
                                "none)",
                                &A::snapshot_every_s));
    f.push_back(
        MakeConfigField("adaptation_snapshot_path", "where snapshots go (.pt)", &A::snapshot_path));
    f.push_back(MakeConfigField("adaptation_audit",
                                "score each guard decision against ground truth "
                                "(scored replays; never decides)",
                                &A::audit));
    f.push_back(MakeConfigField("adaptation_threads", "intra-op threads of adaptation (0 = all)",
                                &A::threads));
    f.push_back(MakeConfigField("adaptation_nice",
                                "added to the adaptation thread's nice value (0..19; "
                                "19 = runs on the cycles inference leaves)",
                                &A::nice));
    f.push_back(MakeConfigField("adaptation_seed", "seed of the replay sampling", &A::seed));
    auto loss_field = [&](const std::string& name, const std::string& help, auto member) {
      f.push_back(MakeNestedConfigField(name, help, &A::loss, member));
    };
    loss_field("adaptation_gamma_photo", "L_self: photometric weight",
               &SelfSupervisedLossConfig::gamma_photo);
    loss_field("adaptation_gamma_ssim", "L_self: SSIM weight",
               &SelfSupervisedLossConfig::gamma_ssim);
    loss_field("adaptation_gamma_smooth", "L_self: smoothness weight",
               &SelfSupervisedLossConfig::gamma_smooth);
    loss_field("adaptation_gamma_mask", "L_self: -log C_tau weight",
               &SelfSupervisedLossConfig::gamma_mask);
    loss_field("adaptation_view_reduction",
               "L_self: sum over the sources | min per pixel "
               "(the view that sees it best)",
               &SelfSupervisedLossConfig::view_reduction);
    loss_field("adaptation_normalize_exposure",
               "L_self: warped sources scaled to the "
               "reference's mean colour first",
               &SelfSupervisedLossConfig::normalize_exposure);
    return f;
  }();
  return fields;
}

void OnlineAdapterConfig::Validate() const {
  const ConfigFieldNamer name(OnlineAdapterConfigFields(), *this);
  ValidateOptimiser(*this, name);
  ValidateBudget(*this, name);
  ValidateGuard(*this, name);
  ValidateSelfTraining(*this, name);
  ValidateRehearsal(*this, name);
  ValidateDivergence(*this, name);
  RequireField(std::isfinite(snapshot_every_s) && snapshot_every_s >= 0, name(snapshot_every_s),
               "must be >= 0 seconds (0 = no snapshots)");
  RequireField(threads >= 0, name(threads), "must be >= 0 (0 = all cores)");
  RequireField(
      nice >= 0 && nice <= 19, name(nice),
      "must be in 0..19 (added to the adaptation thread's nice value; 19 = lowest priority)");
  ValidateLoss(*this, name);
}

std::vector<std::string> OnlineAdapterConfig::PartList() const {
  std::vector<std::string> list;
  if (parts == "all") return list;
  size_t start = 0;
  while (start <= parts.size()) {
    const size_t comma = std::min(parts.find(',', start), parts.size());
    list.push_back(TrimSpaces(parts.substr(start, comma - start)));
    start = comma + 1;
  }
  return list;
}

}  // namespace adaptive_mvs
