// Settings and figures of the OnlineAdapter, without LibTorch (the ROS adapter and the tools
// include this).
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"

namespace adaptive_mvs {

struct OnlineAdapterConfig {
  bool enabled = true;
  // Self-supervised steps (L_self, tau frozen) on windows drawn from a replay buffer of recent
  // keyframes.
  // adam | sgd (both at lr) | meta_sgd: plain SGD, each tensor at the inner rate that
  // meta-learning learned for it (CheckpointInfo::inner_rates; amvs train --meta-learn-rates)
  // times rate_scale, lr unused.
  std::string optimizer = "adam";
  double lr = 1e-5;
  double rate_scale = 1.0;
  double grad_clip = 1.0;  // max gradient norm; <= 0 = off
  // The parts of the depth network the steps update: "all", or a comma-separated list of
  // feature, cost_regularization, refine (the others keep the initial weights; C_tau is never
  // adapted). Fewer parts: a smaller, steadier step.
  std::string parts = "all";
  bool freeze_bn = true;  // BatchNorm keeps its running statistics (batch of one window)
  // When steps run: "keyframes" grants steps_per_keyframe steps per new keyframe (at most
  // max_pending_steps waiting); "continuous" steps whenever the worker is free and the replay
  // buffer holds a window, at most max_steps_per_second (0 = as fast as the worker goes; at
  // nice 19 on a CPU that is what inference leaves idle).
  std::string budget = "keyframes";
  double max_steps_per_second = 0;
  int steps_per_keyframe = 4;  // steps granted per new keyframe
  int max_pending_steps = 4;   // granted steps not yet taken; more are dropped (and counted)
  int replay_size = 16;        // windows kept for the steps (oldest replaced first)
  // Windows per step: 1 = one window drawn from the replay buffer; B >= 2 = the newest window
  // and B - 1 others drawn from the buffer (distinct), their L_self averaged into one step.
  int step_windows = 2;
  // Windows whose adaptation neighbours triangulate the scene under this angle (median, at the
  // scene's depth) are not added (counted as skipped): photometric error does not constrain
  // depth without parallax, and steps on them drift. 0 = every window is added.
  double min_parallax_deg = 3;
  // Loss views: each window waits for the next this many keyframes (those adapted on) and
  // warps them for its self-supervised loss, in the steps and in the guard, in place of the
  // cost volume's own sources (MvsInput::cost_volume_views). The depth fits the pose and
  // calibration errors of the earlier views it was matched with, so photometric error there
  // rewards that fit; on later views the network never saw it does not. A window enters the
  // replay buffer this many keyframes late. 0 = the loss warps the cost volume's sources.
  int loss_views = 2;
  // Adaptation windows are scaled down (never up) to fit, then cropped to multiples of 32:
  // e.g. 160x128 windows beside 320x256 inference make a step about 4x cheaper. 0 = the
  // inference window's size.
  int max_input_width = 160;
  int max_input_height = 128;
  // Guard: every holdout_every-th window goes to a held-out set (at most holdout_size, newest
  // kept) that no step trains on. Every validate_every steps the candidate (adapted) weights and
  // the serving weights are scored there with the photometric + SSIM error; the candidate
  // replaces the serving weights only if its error is lower by more than min_improvement
  // (relative). guard = false accepts every check.
  bool guard = true;
  int holdout_every = 4;
  int holdout_size = 4;
  int validate_every = 8;
  double min_improvement = 0.0;
  // The gain must also be consistent: per 8x8-pixel tile of the held-out windows' error maps
  // (both depth grids, pixels both weights see) the error difference serving - candidate is
  // taken, and their mean over its standard error (a paired t statistic over the tiles) must
  // reach min_gain_t. Views dominated by noise give a tiny mean gain made of large gains and
  // losses of either sign, which does not; a better depth lowers the error nearly everywhere.
  // A rejected candidate keeps training and is judged again, so the bar only has to stop gains
  // that are not there (docs/ABLATION.md). 0 = off (the mean alone decides).
  double min_gain_t = 1.0;
  // After this many rejections in a row the candidate restarts from the serving weights.
  int reset_after_rejections = 3;
  // The guard also scores the initial (start) weights on the held-out windows once the serving
  // weights differ from them: when the initial ones have the lowest error of the three and beat
  // the serving weights by more than min_improvement, serving and candidate go back to them
  // (a revert). Held-out windows are the newest ones, so weights that were accepted on earlier
  // views and fail on a new part of the scene do not stay. false: the serving weights are only
  // ever compared with the candidate.
  bool revert_to_initial = true;
  // Moved depth: at each check the candidate's depth on the held-out windows is compared with
  // the initial weights' depth (the serving weights' while they are the initial ones, or with
  // revert_to_initial off, when the initial weights are not scored), over
  // the pixels the initial weights are confident of (confidence >= move_min_confidence). A
  // pixel whose depth changed by more than move_threshold (relative) has moved. When more than
  // max_moved_fraction of them moved, the candidate needs a gain of at least moved_gain_t (the
  // paired t statistic above) to be accepted: a large change of confident depth must be backed
  // by a large, consistent gain. 0 = off.
  double max_moved_fraction = 0;
  double move_threshold = 0.05;
  double move_min_confidence = 0.5;
  double moved_gain_t = 3.0;
  // Agreement with the map: the held-out windows' self-training targets (the pixels where the
  // served depth of three keyframes agrees; see selftrain_weight, computed for the guard even
  // when the steps do not learn them) are a geometric reference that the photometric error
  // does not see. With map_agreement, a candidate whose mean relative error against them is
  // above the serving weights' by more than map_agreement_tolerance (0.01: one point of
  // relative error) is rejected.
  bool map_agreement = false;
  double map_agreement_tolerance = 0.0;
  // What a candidate must be better at to be accepted. photometric: the held-out photometric
  // error, lower with a consistent gain (min_gain_t), as above. map: the held-out windows'
  // map targets instead: a mean relative error against them lower than the serving weights' by
  // more than min_improvement, with the paired tile statistic of that gain (4x4-pixel tiles of
  // the depth grid mostly covered by targets) >= min_gain_t, while the photometric error rises
  // by at most map_photometric_tolerance (relative), and no more moved depth than
  // max_moved_fraction allows (with map_gain_t for moved_gain_t). Where the held-out windows
  // have targets, a revert to the initial weights then also needs them to agree with the map
  // no worse than the serving ones, and does not happen when the candidate passes the map test
  // and agrees with the map better than the initial weights. either: accepted by whichever of
  // the two passes (the map test only where the held-out windows have targets).
  std::string guard_judge = "photometric";
  double map_photometric_tolerance = 0.01;
  // Held-out windows kept from the whole run, besides the newest: holdout_old of the
  // holdout_size places hold a uniform sample (reservoir) of every held-out window the newest
  // ones pushed out, so that a candidate that damages views from the start of the run is seen
  // too. 0 = the held-out windows are the newest ones.
  int holdout_old = 0;
  // Self-training from the map: a window's target is its reference's served depth where it
  // agrees (depth_consistency.h: within selftrain_max_relative_depth and the map's reprojection
  // bound) with the served depth of at least selftrain_min_views other keyframes (its
  // neighbours and loss views: three keyframes in all with the default) and the reference's
  // confidence exceeds selftrain_min_confidence; the target is the mean of the agreeing depths.
  // A step's loss is self_weight x L_self + selftrain_weight x the relative L1 error against
  // the target on those pixels, weighted by the candidate's (detached) confidence.
  // selftrain_weight 0 = off.
  double selftrain_weight = 0;
  double self_weight = 1.0;
  int selftrain_min_views = 2;
  double selftrain_min_confidence = 0.5;
  double selftrain_max_relative_depth = 0.01;
  // Planes through the targets (fusion/plane_fill.h): a tile of the served depth map (32 x 32
  // of its pixels, on the published grid; split down to 8) whose target pixels all lie within
  // selftrain_plane_max_residual of one plane, spread over the tile, has its other pixels'
  // targets set to that plane, so that the textureless floors and walls between the map's
  // points get targets too. false = off.
  bool selftrain_plane_fill = false;
  double selftrain_plane_max_residual = 0.02;
  // The supervised oracle, for measurements only (adapt-bag over a bag with depth): the steps
  // learn each window's ground truth (relative L1 on the served grid) in place of L_self, on the
  // same windows and budget, which shows how much any update can gain there. Windows without
  // ground truth are not stepped on.
  bool oracle = false;
  // Rehearsal: every rehearsal_every-th step also takes the supervised loss (relative L1
  // against exact depth, x rehearsal_weight) of a window that the built-in renderer makes on
  // the machine (rehearsal_domain, rehearsal_windows windows at the adaptation windows' size,
  // rendered once, at the first such step), so that the steps on the new place do not make the
  // weights forget the scenes they were trained on. 0 = off.
  int rehearsal_every = 0;
  double rehearsal_weight = 1.0;
  std::string rehearsal_domain = "indoor-room";
  int rehearsal_windows = 6;
  // Anchoring to the prior (L2-SP): each step adds anchor_weight x (theta - theta_0) to the
  // gradient of every adapted tensor (theta_0: the initial weights), the gradient of
  // anchor_weight / 2 x |theta - theta_0|^2. 0 = off.
  double anchor_weight = 0;
  // Keeping the prior's depth (output-space anchoring, like distillation): each step adds
  // keep_weight x the relative L1 error of the candidate's depth against the initial weights'
  // depth on the same window, weighted by their confidence, over the pixels without a map
  // target, so the steps move the depth where the map says and hold it elsewhere (windows carry
  // targets only with UsesMapTargets(); without, every pixel is held). 0 = off.
  double keep_weight = 0;
  // A hard bound on the same distance: after each step, an adapted tensor that has moved
  // from its initial value by more than max_drift x that value's norm is pulled back onto the
  // bound (relative; 0.01 = 1 %). 0 = off.
  double max_drift = 0;
  // Divergence: a non-finite loss or gradient, or a loss above divergence_factor x its running
  // mean (after divergence_warmup steps), rolls the candidate back to the serving weights (the
  // last good ones) and restarts the optimiser.
  double divergence_factor = 5.0;
  int divergence_warmup = 5;
  double loss_running_decay = 0.9;  // running mean: m = decay * m + (1 - decay) * loss
  // Periodic snapshot of the serving weights (atomic); 0 or an empty path = none.
  double snapshot_every_s = 0;
  std::string snapshot_path;
  SelfSupervisedLossConfig loss;
  // Guard audit (scored replays): at each guard check the candidate and the serving weights are
  // also scored against ground truth (AbsRel of the finest depth) on the held-out windows that
  // carry it; each decision is kept (guard_decisions()). Never used to decide.
  bool audit = false;
  int threads = 1;  // intra-op threads of the adaptation worker (CPU); 0 = all cores
  // Added to the adaptation worker's nice value (0..19; Linux, per thread). 19 (default): the
  // worker runs on what inference leaves idle, so a step hardly slows a forward pass down;
  // 0: the two share the cores equally.
  int nice = 19;
  uint64_t seed = 1;

  void Validate() const;  // throws InputError naming the field
  // parts as a list: empty for "all".
  std::vector<std::string> PartList() const;
  // Whether windows carry the map's targets: the steps learn them, or the guard judges by them.
  bool UsesMapTargets() const {
    return selftrain_weight > 0 || map_agreement || guard_judge != "photometric";
  }
};

// The fields of OnlineAdapterConfig (adaptation_*): YAML keys, flags, ROS parameters, and the names
// its Validate gives.
const std::vector<ConfigField<OnlineAdapterConfig>>& OnlineAdapterConfigFields();

// One window's self-training audit against its ground truth: sums of AbsRel over pixels of
// the depth grid. The targets over theirs, the served depth over every ground-truth pixel,
// and the planes' targets and the served depth over the planes' pixels.
struct TargetAudit {
  double target_sum = 0;
  int64_t target_pixels = 0;
  double served_sum = 0;
  int64_t served_pixels = 0;
  double plane_sum = 0, plane_served_sum = 0;
  int64_t plane_pixels = 0;
};

struct AdaptationStats {
  std::string state = "idle";  // idle | running | paused | rolled-back | disabled
  int64_t steps = 0;           // steps taken since start or reset
  int64_t accepted_updates = 0;
  int64_t rejected_updates = 0;
  int64_t rejected_inconsistent = 0;  // of those: lower mean error, but under min_gain_t
  int64_t rollbacks = 0;
  int64_t reverts = 0;        // guard checks that sent the serving weights back to the initial ones
  int64_t dropped_steps = 0;  // granted steps dropped because max_pending_steps was reached
  int64_t skipped_windows = 0;  // windows not added: no parallax (min_parallax_deg)
  int64_t pending_steps = 0;
  double loss = 0;          // L_self of the last step
  double loss_running = 0;  // running mean of L_self
  LossTerms last_terms;     // of the last step (total undefined)
  double holdout_error_serving = 0;
  double holdout_error_candidate = 0;
  double holdout_gain_t = 0;  // the last check's paired t statistic of the candidate's gain
  // The last check's share of confident held-out pixels the candidate moved (max_moved_fraction;
  // NaN before the first check).
  double holdout_moved_fraction = NAN;
  int64_t rejected_moved = 0;  // rejected: moved too much confident depth for its gain
  // Accepted by the map test: with guard_judge map every acceptance, with either those the
  // photometric test would not have accepted.
  int64_t accepted_by_map = 0;
  int64_t rejected_map = 0;  // rejected: agrees less with the map (map_agreement), or not
                             // better with guard_judge map
  // The last check's mean relative error against the map's consistent depth (NaN: not judged).
  double holdout_map_error_serving = NAN, holdout_map_error_candidate = NAN;
  // |theta - theta_0| / |theta_0| over the adapted tensors, of the candidate after the last step.
  double drift = 0;
  // Self-training: windows added with a target, the mean share of their depth grid it covers,
  // and (windows with ground truth: adapt-bag's audit) the targets' AbsRel over their pixels
  // beside the served depth's AbsRel over every ground-truth pixel of the same windows (pixels
  // pooled). Never used to decide.
  int64_t target_windows = 0;
  double target_coverage = 0;
  int64_t target_audited_pixels = 0;
  double target_abs_rel = NAN;
  double target_served_abs_rel = NAN;
  // Of the targets, the part that planes filled (selftrain_plane_fill): its mean share of the
  // depth grid, and its AbsRel over its pixels beside the served depth's over the same pixels.
  double target_plane_coverage = 0;
  int64_t target_plane_audited_pixels = 0;
  double target_plane_abs_rel = NAN;
  double target_plane_served_abs_rel = NAN;
  double selftrain_loss = NAN;  // the target term of the last step with one
  int64_t rehearsal_steps = 0;  // steps that also took a rendered window's supervised loss
  double rehearsal_loss = NAN;  // its last value
  double lr = 0;
  int replay_size = 0;
  int holdout_windows = 0;
  double last_step_ms = 0;
  double mean_step_ms = 0;
  int window_width = 0;  // network input of the last step's window (pixels)
  int window_height = 0;
  int64_t weights_version = 0;  // of the serving weights; +1 per accepted update, revert, reset
  int64_t snapshots_written = 0;
  // Guard audit (audit = true): decisions with ground truth on both sides.
  int64_t audited_decisions = 0;
  int64_t accepted_worse = 0;   // accepted, but the candidate's AbsRel was higher
  int64_t rejected_better = 0;  // rejected, but the candidate's AbsRel was lower
  int64_t reverted_better = 0;  // reverted, and the initial weights' AbsRel was lower
  int64_t reverted_worse = 0;   // reverted, but the initial weights' AbsRel was higher
  std::string last_event;       // the last rollback / rejection / snapshot error, for people
};

// One guard check with its ground-truth audit (OnlineAdapterConfig::audit).
struct GuardDecision {
  int64_t step = 0;       // steps taken when it was made
  bool accepted = false;  // the candidate replaced the serving weights
  bool reverted = false;  // the initial weights replaced them (revert_to_initial)
  double photometric_serving = 0, photometric_candidate = 0;  // what the guard judged
  double gain_t = NAN;          // the paired t statistic of the candidate's gain (min_gain_t)
  double moved_fraction = NAN;  // share of confident pixels the candidate moved
  double map_error_serving = NAN, map_error_candidate = NAN;  // against the map's depth
  double abs_rel_serving = 0, abs_rel_candidate = 0;          // ground truth, same windows
  // The initial weights on the same windows: scored only while the serving weights differ
  // from them (otherwise NaN).
  double photometric_initial = NAN, abs_rel_initial = NAN;
  // The guard's error with the ground-truth depth in place of the serving weights' (where it
  // is valid): above photometric_serving, the error prefers wrong depth on these windows.
  double photometric_ground_truth = 0;
  // The same error on the depth grid alone (the ground truth filled in as above), with the
  // recorded source poses and with source poses refined photometrically for each depth
  // (learn/pose_refinement.h): tells pose error from depth error.
  double coarse_serving = 0, coarse_ground_truth = 0;
  // The share of the reference's pixels that the sources see (C_proj) with either depth: the
  // error is a mean over them, so a depth that sends hard pixels out of view scores lower.
  double valid_serving = 0, valid_ground_truth = 0;
  double coarse_serving_refined_poses = 0, coarse_ground_truth_refined_poses = 0;
  int windows = 0;  // held-out windows with ground truth
};

}  // namespace adaptive_mvs
