// Validation and the field table of the mapping pipeline's settings.
#include <algorithm>
#include <cmath>
#include <set>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"

namespace adaptive_mvs {
namespace {

void Require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw InputError(name, what);
}

}  // namespace

void KeyframeSelectorConfig::Validate() const {
  Require(std::isfinite(min_translation) && min_translation >= 0, "keyframe_min_translation",
          "must be >= 0 metres");
  Require(std::isfinite(min_rotation_deg) && min_rotation_deg >= 0, "keyframe_min_rotation_deg",
          "must be >= 0 degrees");
  Require(std::isfinite(min_interval) && min_interval >= 0, "keyframe_min_interval",
          "must be >= 0 seconds");
}

void WindowConfig::Validate() const {
  Require(inference_neighbours >= 1 && inference_neighbours <= 16, "inference_neighbours",
          "must be 1..16 (the paper uses 4 at test time)");
  Require(adaptation_neighbours >= 1 && adaptation_neighbours <= 16, "adaptation_neighbours",
          "must be 1..16 (the paper uses 2 for training)");
  Require(std::isfinite(min_baseline) && min_baseline >= 0, "min_baseline", "must be >= 0 metres");
  Require(std::isfinite(max_baseline) && max_baseline > min_baseline, "max_baseline",
          "must be > min_baseline");
  Require(std::isfinite(scene_depth) && scene_depth > 0, "scene_depth", "must be > 0 metres");
  Require(max_keyframes >= 2, "max_keyframes", "must be >= 2 (a reference and a neighbour)");
  Require(max_keyframes > std::max(inference_neighbours, adaptation_neighbours), "max_keyframes",
          "must exceed the number of neighbours of a window");
  Require(std::isfinite(min_parallax_deg) && min_parallax_deg >= 0 && min_parallax_deg < 90,
          "min_parallax_deg", "must be in [0, 90) degrees (0 = off)");
}

void OnlineAdapterConfig::Validate() const {
  Require(optimizer == "adam" || optimizer == "sgd", "adaptation_optimizer",
          "must be adam or sgd, not '" + optimizer + "'");
  Require(std::isfinite(lr) && lr > 0 && lr < 1, "adaptation_lr", "must be in (0, 1)");
  Require(std::isfinite(grad_clip), "adaptation_grad_clip", "must be a number (<= 0: off)");
  Require(budget == "keyframes" || budget == "continuous", "adaptation_budget",
          "must be keyframes (steps_per_keyframe per keyframe) or continuous (whenever the "
          "worker is free), not '" +
              budget + "'");
  Require(std::isfinite(max_steps_per_second) && max_steps_per_second >= 0,
          "adaptation_max_steps_per_second", "must be >= 0 (0 = no limit)");
  Require(steps_per_keyframe >= 0 && steps_per_keyframe <= 100, "adaptation_steps_per_keyframe",
          "must be 0..100");
  for (const auto& [value, name] :
       {std::make_pair(max_input_width, "adaptation_max_input_width"),
        std::make_pair(max_input_height, "adaptation_max_input_height")}) {
    Require(value == 0 || (value >= 32 && value <= 4096), name,
            "must be 0 (the inference window's size) or 32..4096 pixels");
  }
  Require(max_pending_steps >= 1, "adaptation_max_pending_steps", "must be >= 1");
  Require(replay_size >= 1, "adaptation_replay_size", "must be >= 1 window");
  Require(
      step_windows >= 1 && step_windows <= replay_size, "adaptation_step_windows",
      "must be 1..adaptation_replay_size (" + std::to_string(replay_size) + ") windows per step");
  Require(std::isfinite(min_parallax_deg) && min_parallax_deg >= 0 && min_parallax_deg < 90,
          "adaptation_min_parallax_deg", "must be in [0, 90) degrees (0 = every window)");
  Require(loss_views >= 0 && loss_views <= 14, "adaptation_loss_views",
          "must be 0..14 views (0 = the loss warps the cost volume's sources)");
  Require(holdout_every >= 2, "adaptation_holdout_every",
          "must be >= 2 (every n-th window is held out, the others are trained on)");
  Require(holdout_size >= 1, "adaptation_holdout_size", "must be >= 1 window");
  Require(validate_every >= 1, "adaptation_validate_every", "must be >= 1 step");
  Require(std::isfinite(min_improvement) && min_improvement > -1 && min_improvement < 1,
          "adaptation_min_improvement", "must be in (-1, 1) (relative)");
  Require(reset_after_rejections >= 1, "adaptation_reset_after_rejections", "must be >= 1");
  Require(std::isfinite(divergence_factor) && divergence_factor > 1, "adaptation_divergence_factor",
          "must be > 1");
  Require(divergence_warmup >= 0, "adaptation_divergence_warmup", "must be >= 0 steps");
  Require(loss_running_decay >= 0 && loss_running_decay < 1, "adaptation_loss_running_decay",
          "must be in [0, 1)");
  Require(std::isfinite(snapshot_every_s) && snapshot_every_s >= 0, "adaptation_snapshot_every_s",
          "must be >= 0 seconds (0 = no snapshots)");
  Require(threads >= 0, "adaptation_threads", "must be >= 0 (0 = all cores)");
  Require(nice >= 0 && nice <= 19, "adaptation_nice",
          "must be in 0..19 (added to the adaptation thread's nice value; 19 = lowest priority)");
  Require(loss.view_reduction == "sum" || loss.view_reduction == "min", "adaptation_view_reduction",
          "must be sum (each source's error added) or min (per pixel the source that sees it "
          "best), not '" +
              loss.view_reduction + "'");
  for (double g : {loss.gamma_photo, loss.gamma_ssim, loss.gamma_smooth, loss.gamma_mask}) {
    Require(std::isfinite(g) && g >= 0, "adaptation_gamma_*", "loss weights must be >= 0");
  }
}

void PipelineOutputConfig::Validate() const {
  Require(upsample == "bilinear" || upsample == "guided", "depth_upsample",
          "must be bilinear or guided, not '" + upsample + "'");
  Require(upsample_factor == 1 || upsample_factor == 2 || upsample_factor == 4,
          "depth_upsample_factor", "must be 1, 2 or 4 (4 = the network's input size)");
  Require(depth_min_confidence >= 0 && depth_min_confidence <= 1, "depth_min_confidence",
          "must be in [0, 1]");
  Require(cloud_min_confidence >= 0 && cloud_min_confidence <= 1, "cloud_min_confidence",
          "must be in [0, 1]");
}

void MappingPipelineConfig::Validate() const {
  Require(!model_path.empty(), "model_path",
          "is empty: give the checkpoint to run (e.g. models/adaptive_mvs_default.pt)");
  Require(device == "auto" || device == "cpu" || device.rfind("cuda", 0) == 0, "device",
          "must be auto, cpu, cuda or cuda:N, not '" + device + "'");
  Require(inference_threads >= 0, "inference_threads", "must be >= 0 (0 = all cores)");
  Require(max_input_width >= 32 && max_input_height >= 32, "max_input_width/max_input_height",
          "must be >= 32 pixels");
  Require(num_depths == 0 || (num_depths >= 8 && num_depths % 8 == 0 && num_depths <= 1024),
          "num_depths",
          "must be 0 (the checkpoint's) or a multiple of 8 up to 1024 (the cost volume of D "
          "planes at 320x256 takes about 5 MB per plane: 1024 planes are 5 GB), got " +
              std::to_string(num_depths));
  Require(max_input_width <= 4096 && max_input_height <= 4096, "max_input_width/max_input_height",
          "must be <= 4096 pixels (the cost volume grows with the area)");
  if (!depth_sampling.empty()) ParseDepthSampling(depth_sampling);
  Require(std::isfinite(depth_min) && std::isfinite(depth_max) && depth_min >= 0 && depth_max >= 0,
          "depth_min/depth_max", "must be >= 0 (both 0 = the checkpoint's range)");
  Require((depth_min == 0 && depth_max == 0) || (depth_min > 0 && depth_max > depth_min),
          "depth_min/depth_max", "need 0 < depth_min < depth_max (or both 0)");
  depth_range.Validate();
  const bool fixed_range = depth_min > 0 && depth_max > 0;
  Require(depth_range.mode != "fixed" || fixed_range, "depth_range",
          "is fixed, but depth_min/depth_max are not set; set both, or use depth_range: scene");
  Require(depth_range.mode != "checkpoint" || !fixed_range, "depth_range",
          "is checkpoint, but depth_min/depth_max are set; leave them at 0, or use depth_range: "
          "fixed");
  Require(inference_queue_size >= 1, "inference_queue_size", "must be >= 1");
  Require(queue_policy == "drop_oldest" || queue_policy == "block", "queue_policy",
          "must be drop_oldest (live) or block (offline), not '" + queue_policy + "'");
  keyframes.Validate();
  windows.Validate();
  adaptation.Validate();
  map.Validate();
  output.Validate();
}

namespace {

template <typename Sub, typename T>
ConfigField<MappingPipelineConfig> Nested(const std::string& name, const std::string& help,
                                          Sub MappingPipelineConfig::*sub, T Sub::*member) {
  return MakeNestedConfigField(name, help, sub, member);
}

}  // namespace

const std::vector<ConfigField<MappingPipelineConfig>>& MappingPipelineConfigFields() {
  static const std::vector<ConfigField<MappingPipelineConfig>> fields = [] {
    using C = MappingPipelineConfig;
    using A = OnlineAdapterConfig;
    std::vector<ConfigField<C>> f;
    f.push_back(MakeConfigField("model_path", "checkpoint (.pt) to start from", &C::model_path));
    f.push_back(MakeConfigField("device", "auto | cpu | cuda | cuda:N", &C::device));
    f.push_back(MakeConfigField("inference_threads", "intra-op threads of inference (0 = all)",
                                &C::inference_threads));
    f.push_back(MakeConfigField("max_input_width",
                                "network input: scale down to fit, then crop "
                                "to multiples of 32",
                                &C::max_input_width));
    f.push_back(
        MakeConfigField("max_input_height", "network input height limit", &C::max_input_height));
    f.push_back(
        MakeConfigField("num_depths", "depth hypotheses D (0 = the checkpoint's)", &C::num_depths));
    f.push_back(MakeConfigField("depth_sampling",
                                "uniform_depth | inverse_depth (empty = the "
                                "checkpoint's)",
                                &C::depth_sampling));
    f.push_back(MakeConfigField("depth_min",
                                "nearest hypothesis, metres (set with depth_max: a "
                                "fixed range)",
                                &C::depth_min));
    f.push_back(MakeConfigField("depth_max", "farthest hypothesis, metres (0 = per depth_range)",
                                &C::depth_max));
    using R = DepthRangeConfig;
    f.push_back(Nested("depth_range",
                       "scene (fitted per window) | checkpoint | fixed "
                       "(depth_min..depth_max)",
                       &C::depth_range, &R::mode));
    f.push_back(Nested("depth_range_percentile_low",
                       "scene range: low quantile of the "
                       "history's depth",
                       &C::depth_range, &R::percentile_low));
    f.push_back(Nested("depth_range_percentile_high", "scene range: high quantile", &C::depth_range,
                       &R::percentile_high));
    f.push_back(Nested("depth_range_margin", "scene range: relative widening of the quantiles",
                       &C::depth_range, &R::margin));
    f.push_back(Nested("depth_range_min_ratio", "scene range: depth_max / depth_min at least",
                       &C::depth_range, &R::min_ratio));
    f.push_back(Nested("depth_range_min_confidence",
                       "scene range: history pixels below this "
                       "confidence are not used",
                       &C::depth_range, &R::min_confidence));
    f.push_back(Nested("depth_range_history", "scene range: inferred keyframes read",
                       &C::depth_range, &R::history_keyframes));
    f.push_back(Nested("depth_range_max_distance",
                       "scene range: history keyframes within this "
                       "distance (m)",
                       &C::depth_range, &R::max_distance));
    f.push_back(Nested("depth_range_min_coverage",
                       "scene range: fraction of the view the "
                       "history must cover (else the checkpoint's)",
                       &C::depth_range, &R::min_coverage));
    f.push_back(Nested("depth_range_saturated_fraction",
                       "scene range: history at an end of its "
                       "planes beyond this opens that end",
                       &C::depth_range, &R::saturated_fraction));
    f.push_back(Nested("depth_range_planes",
                       "scene range: auto (all for weights trained "
                       "per sample, else spacing) | spacing (the "
                       "checkpoint's plane spacing, fewer planes) | all "
                       "(D planes over it)",
                       &C::depth_range, &R::planes));
    f.push_back(Nested("depth_range_min_planes",
                       "scene range, spacing: planes at least "
                       "(multiple of 8)",
                       &C::depth_range, &R::min_planes));
    f.push_back(MakeConfigField("inference_queue_size", "keyframes waiting for inference",
                                &C::inference_queue_size));
    f.push_back(
        MakeConfigField("queue_policy", "drop_oldest (live) | block (offline)", &C::queue_policy));
    f.push_back(
        MakeConfigField("integrate_map", "fuse keyframes into the global map", &C::integrate_map));
    f.push_back(MakeConfigField("fast_inference",
                                "folded-BatchNorm inference path (false: reference forward)",
                                &C::fast_inference));
    f.push_back(Nested("keyframe_min_translation", "new keyframe after this much motion (m)",
                       &C::keyframes, &KeyframeSelectorConfig::min_translation));
    f.push_back(Nested("keyframe_min_rotation_deg", "... or this much rotation (degrees)",
                       &C::keyframes, &KeyframeSelectorConfig::min_rotation_deg));
    f.push_back(Nested("keyframe_min_interval", "seconds between keyframes at least", &C::keyframes,
                       &KeyframeSelectorConfig::min_interval));
    f.push_back(Nested("inference_neighbours", "N neighbours per inference window (paper: 4)",
                       &C::windows, &WindowConfig::inference_neighbours));
    f.push_back(Nested("adaptation_neighbours", "N neighbours per adaptation window (paper: 2)",
                       &C::windows, &WindowConfig::adaptation_neighbours));
    f.push_back(Nested("min_baseline", "neighbours closer than this are skipped (m)", &C::windows,
                       &WindowConfig::min_baseline));
    f.push_back(Nested("max_baseline", "neighbours further than this are skipped (m)", &C::windows,
                       &WindowConfig::max_baseline));
    f.push_back(Nested("scene_depth", "depth for the overlap score before any prediction (m)",
                       &C::windows, &WindowConfig::scene_depth));
    f.push_back(Nested("max_keyframes", "keyframes kept as neighbour candidates", &C::windows,
                       &WindowConfig::max_keyframes));
    f.push_back(Nested("min_parallax_deg",
                       "windows triangulating the scene under this angle "
                       "publish no depth (degrees, 0 = off)",
                       &C::windows, &WindowConfig::min_parallax_deg));
    f.push_back(
        Nested("adaptation_enabled", "adapt the network online", &C::adaptation, &A::enabled));
    f.push_back(Nested("adaptation_optimizer", "adam | sgd", &C::adaptation, &A::optimizer));
    f.push_back(Nested("adaptation_lr", "learning rate of the self-supervised steps",
                       &C::adaptation, &A::lr));
    f.push_back(Nested("adaptation_grad_clip", "max gradient norm (<= 0: off)", &C::adaptation,
                       &A::grad_clip));
    f.push_back(Nested("adaptation_freeze_bn", "BatchNorm keeps its running statistics",
                       &C::adaptation, &A::freeze_bn));
    f.push_back(Nested("adaptation_budget",
                       "keyframes (steps_per_keyframe per keyframe) | "
                       "continuous (whenever the worker is free)",
                       &C::adaptation, &A::budget));
    f.push_back(Nested("adaptation_max_steps_per_second",
                       "continuous budget: steps per second "
                       "at most (0 = no limit)",
                       &C::adaptation, &A::max_steps_per_second));
    f.push_back(Nested("adaptation_steps_per_keyframe", "steps granted per keyframe",
                       &C::adaptation, &A::steps_per_keyframe));
    f.push_back(Nested("adaptation_max_pending_steps", "granted steps waiting at most",
                       &C::adaptation, &A::max_pending_steps));
    f.push_back(Nested("adaptation_replay_size", "windows in the replay buffer", &C::adaptation,
                       &A::replay_size));
    f.push_back(Nested("adaptation_step_windows",
                       "windows per step: 1 = one from the replay "
                       "buffer, B = the newest + B-1 replayed",
                       &C::adaptation, &A::step_windows));
    f.push_back(Nested("adaptation_min_parallax_deg",
                       "windows under this parallax are not "
                       "adapted on (degrees, 0 = off)",
                       &C::adaptation, &A::min_parallax_deg));
    f.push_back(Nested("adaptation_loss_views",
                       "later keyframes warped for a window's loss "
                       "in place of its own sources (0 = off)",
                       &C::adaptation, &A::loss_views));
    f.push_back(Nested("adaptation_max_input_width",
                       "adaptation windows scaled down to fit "
                       "(pixels, 0 = the inference window's)",
                       &C::adaptation, &A::max_input_width));
    f.push_back(Nested("adaptation_max_input_height",
                       "adaptation window height limit (pixels, "
                       "0 = the inference window's)",
                       &C::adaptation, &A::max_input_height));
    f.push_back(Nested("adaptation_guard",
                       "accept adapted weights only when the held-out "
                       "photometric error improves",
                       &C::adaptation, &A::guard));
    f.push_back(Nested("adaptation_holdout_every", "every n-th window is held out", &C::adaptation,
                       &A::holdout_every));
    f.push_back(Nested("adaptation_holdout_size", "held-out windows kept", &C::adaptation,
                       &A::holdout_size));
    f.push_back(Nested("adaptation_validate_every", "steps between guard checks", &C::adaptation,
                       &A::validate_every));
    f.push_back(Nested("adaptation_min_improvement", "relative held-out gain needed to accept",
                       &C::adaptation, &A::min_improvement));
    f.push_back(Nested("adaptation_reset_after_rejections",
                       "restart the candidate after this "
                       "many rejections in a row",
                       &C::adaptation, &A::reset_after_rejections));
    f.push_back(Nested("adaptation_divergence_factor",
                       "loss above this x its running mean = "
                       "divergence",
                       &C::adaptation, &A::divergence_factor));
    f.push_back(Nested("adaptation_divergence_warmup", "steps before the running-mean test",
                       &C::adaptation, &A::divergence_warmup));
    f.push_back(Nested("adaptation_loss_running_decay", "decay of the loss's running mean",
                       &C::adaptation, &A::loss_running_decay));
    f.push_back(Nested("adaptation_snapshot_every_s",
                       "seconds between weight snapshots (0 = "
                       "none)",
                       &C::adaptation, &A::snapshot_every_s));
    f.push_back(Nested("adaptation_snapshot_path", "where snapshots go (.pt)", &C::adaptation,
                       &A::snapshot_path));
    f.push_back(Nested("adaptation_audit",
                       "score each guard decision against ground truth "
                       "(scored replays; never decides)",
                       &C::adaptation, &A::audit));
    f.push_back(Nested("adaptation_threads", "intra-op threads of adaptation (0 = all)",
                       &C::adaptation, &A::threads));
    f.push_back(Nested("adaptation_nice",
                       "added to the adaptation thread's nice value (0..19; "
                       "19 = runs on the cycles inference leaves)",
                       &C::adaptation, &A::nice));
    f.push_back(Nested("adaptation_seed", "seed of the replay sampling", &C::adaptation, &A::seed));
    // Two levels down: MappingPipelineConfig::adaptation.loss.
    auto loss_field = [&](const std::string& name, const std::string& help, auto member) {
      f.push_back(
          NestConfigField(MakeNestedConfigField(name, help, &A::loss, member), &C::adaptation));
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
    f.push_back(Nested("map_voxel_size", "voxel edge of the global map (m)", &C::map,
                       &IncrementalMapConfig::voxel_size));
    f.push_back(Nested("map_max_voxels", "voxels kept at most (0 = unbounded)", &C::map,
                       &IncrementalMapConfig::max_voxels));
    f.push_back(Nested("map_max_radius",
                       "voxels further from the camera are dropped (m, 0 = "
                       "off)",
                       &C::map, &IncrementalMapConfig::max_radius));
    f.push_back(Nested("map_min_observations", "voxels seen fewer times are not shown", &C::map,
                       &IncrementalMapConfig::min_observations));
    // Two levels down: MappingPipelineConfig::map.consistency.
    auto consistency_field = [&](const std::string& name, const std::string& help, auto member) {
      f.push_back(NestConfigField(
          MakeNestedConfigField(name, help, &IncrementalMapConfig::consistency, member), &C::map));
    };
    consistency_field("map_min_confidence", "map: keep pixels with confidence above this",
                      &ConsistencyConfig::min_confidence);
    consistency_field("map_min_consistent_views", "map: agreeing neighbour depth maps needed",
                      &ConsistencyConfig::min_consistent_views);
    consistency_field("map_max_reprojection_px", "map: consistency, reprojection error (px)",
                      &ConsistencyConfig::max_reprojection_px);
    consistency_field("map_max_relative_depth", "map: consistency, relative depth difference",
                      &ConsistencyConfig::max_relative_depth);
    f.push_back(
        Nested("depth_upsample", "bilinear | guided", &C::output, &PipelineOutputConfig::upsample));
    f.push_back(Nested("depth_upsample_factor", "1 | 2 | 4 (4 = network input size)", &C::output,
                       &PipelineOutputConfig::upsample_factor));
    f.push_back(Nested("depth_min_confidence", "published depth invalid below this confidence",
                       &C::output, &PipelineOutputConfig::depth_min_confidence));
    f.push_back(Nested("cloud_min_confidence", "per-keyframe cloud: confidence above this",
                       &C::output, &PipelineOutputConfig::cloud_min_confidence));
    return f;
  }();
  return fields;
}

void LoadMappingPipelineConfigYaml(const std::string& path, MappingPipelineConfig* config,
                                   const std::vector<std::string>& other_keys) {
  const std::set<std::string> skip(other_keys.begin(), other_keys.end());
  std::vector<std::pair<std::string, std::string>> values;
  for (auto& kv : ReadYamlKeyValues(path)) {
    if (!skip.count(kv.first)) values.push_back(std::move(kv));
  }
  ApplyConfigValues(values, MappingPipelineConfigFields(), path, config);
}

}  // namespace adaptive_mvs
