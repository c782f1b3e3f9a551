#include "adapt_bag_report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>

namespace adaptive_mvs::tools {
namespace fs = std::filesystem;

void FeedCounts::Reject(const std::string& why) {
  ++rejected;
  if (first_rejected.empty()) first_rejected = why;
}

json MetricsJson(const DepthMetrics& m, int64_t keyframes) {
  auto v = [&](double x) { return m.pixels > 0 ? json(x) : json(nullptr); };
  return {
      {"keyframes", keyframes},      {"gt_pixels", m.gt_pixels},    {"pixels", m.pixels},
      {"coverage", m.coverage},      {"abs_rel", v(m.abs_rel)},     {"mae", v(m.mae)},
      {"rmse", v(m.rmse)},           {"sq_rel", v(m.sq_rel)},       {"log_rmse", v(m.log_rmse)},
      {"delta_105", v(m.delta_105)}, {"delta_110", v(m.delta_110)}, {"delta_125", v(m.delta_125)}};
}

json GuardAuditJson(const std::vector<GuardDecision>& decisions) {
  int64_t counts[2][2] = {{0, 0}, {0, 0}};  // [accepted][candidate better]
  int64_t reverted[2] = {0, 0};             // [initial better]
  json list = json::array();
  for (const GuardDecision& d : decisions) {
    if (d.reverted) {
      ++reverted[d.abs_rel_initial < d.abs_rel_serving];
    } else {
      ++counts[d.accepted][d.abs_rel_candidate < d.abs_rel_serving];
    }
    list.push_back({{"step", d.step},
                    {"accepted", d.accepted},
                    {"reverted", d.reverted},
                    {"photometric_serving", d.photometric_serving},
                    {"photometric_candidate", d.photometric_candidate},
                    {"photometric_initial", d.photometric_initial},
                    {"gain_t", d.gain_t},
                    {"moved_fraction", d.moved_fraction},
                    {"map_error_serving", d.map_error_serving},
                    {"map_error_candidate", d.map_error_candidate},
                    {"abs_rel_serving", d.abs_rel_serving},
                    {"abs_rel_candidate", d.abs_rel_candidate},
                    {"abs_rel_initial", d.abs_rel_initial},
                    {"photometric_ground_truth", d.photometric_ground_truth},
                    {"valid_serving", d.valid_serving},
                    {"valid_ground_truth", d.valid_ground_truth},
                    {"coarse_serving", d.coarse_serving},
                    {"coarse_ground_truth", d.coarse_ground_truth},
                    {"coarse_serving_refined_poses", d.coarse_serving_refined_poses},
                    {"coarse_ground_truth_refined_poses", d.coarse_ground_truth_refined_poses},
                    {"windows", d.windows}});
  }
  // How often the guard's error is lower at the ground truth than at the served depth.
  int64_t gt_lower = 0;
  for (const GuardDecision& d : decisions)
    gt_lower += d.photometric_ground_truth < d.photometric_serving;
  return {{"decisions", static_cast<int64_t>(decisions.size())},
          {"accepted_better", counts[1][1]},
          {"accepted_worse", counts[1][0]},
          {"rejected_better", counts[0][1]},
          {"rejected_worse", counts[0][0]},
          {"reverted_better", reverted[1]},
          {"reverted_worse", reverted[0]},
          {"ground_truth_scores_lower", gt_lower},
          {"list", list}};
}

json PrequentialJson(const std::vector<ScoredKeyframe>& scored) {
  const size_t first_size = scored.size() / 2;
  auto half = [&](size_t begin, size_t end) {
    DepthMetricsAccumulator sums;
    double sum_abs_rel = 0;
    int64_t published = 0;
    for (size_t i = begin; i < end; ++i) {
      sums.Merge(scored[i].sums);
      if (scored[i].metrics.pixels > 0) {
        sum_abs_rel += scored[i].metrics.abs_rel;
        ++published;
      }
    }
    json h = MetricsJson(sums.Result(), static_cast<int64_t>(end - begin));
    h["first_keyframe"] = begin < end ? json(scored[begin].keyframe) : json(nullptr);
    h["last_keyframe"] = begin < end ? json(scored[end - 1].keyframe) : json(nullptr);
    h["mean_keyframe_abs_rel"] = published > 0 ? json(sum_abs_rel / published) : json(nullptr);
    return h;
  };
  json curve = json::array();
  for (const ScoredKeyframe& k : scored) {
    const bool published = k.metrics.pixels > 0;
    curve.push_back({{"keyframe", k.keyframe},
                     {"stamp", k.stamp},
                     {"weights_version", k.weights_version},
                     {"coverage", k.metrics.coverage},
                     {"abs_rel", published ? json(k.metrics.abs_rel) : json(nullptr)},
                     {"delta_125", published ? json(k.metrics.delta_125) : json(nullptr)}});
  }
  return {{"keyframes", scored.size()},
          {"first_half", half(0, first_size)},
          {"second_half", half(first_size, scored.size())},
          {"curve", curve}};
}

json SelfConsistencyJson(const SelfConsistencyScore& c) {
  return {{"confirmed_fraction", c.fraction()},
          {"keyframes_scored", c.keyframes_scored()},
          {"valid_pixels", c.valid_pixels()},
          {"confirmed_pixels", c.confirmed_pixels()},
          {"seen_pixels", c.seen_pixels()},
          {"mean_error", c.mean_error()},
          {"within_1", c.within(0)},
          {"within_3", c.within(1)},
          {"within_10", c.within(2)}};
}

double PassAbsRel(const json& pass) {
  if (!pass.is_object() || !pass["depth_metrics"].is_object() ||
      pass["depth_metrics"]["abs_rel"].is_null()) {
    return std::nan("");
  }
  return pass["depth_metrics"]["abs_rel"].get<double>();
}

double FinalAgainstInitial(const RunRecord& r) {
  const double final_abs_rel = PassAbsRel(r.final_pass);
  const double initial_abs_rel = PassAbsRel(r.initial_pass);
  if (!(initial_abs_rel > 0) || !std::isfinite(final_abs_rel)) return std::nan("");
  return final_abs_rel / initial_abs_rel - 1;
}

std::string PassText(const json& pass) {
  if (!pass["depth_metrics"].is_object() || pass["depth_metrics"]["abs_rel"].is_null()) {
    return "no pixel scored";
  }
  const json& m = pass["depth_metrics"];
  return "AbsRel " + Fixed(m["abs_rel"].get<double>(), 4) + ", delta<1.25 " +
         Fixed(100 * m["delta_125"].get<double>(), 1) + " %, coverage " +
         Fixed(100 * m["coverage"].get<double>(), 1) + " %" +
         (pass["interrupted"].get<bool>() ? " (interrupted: part of the bag)" : "");
}

namespace {

json FramesJson(const RunRecord& r) {
  const PipelineStats& stats = r.stats;
  const FeedCounts& n = r.n;
  json frames = {{"images", n.images},
                 {"read", n.read},
                 {"fed", n.fed},
                 {"without_pose", n.without_pose},
                 {"rejected", n.rejected},
                 {"with_gt", n.with_gt},
                 {"pose_jumps", stats.pose_jumps},
                 {"last_pose_jump", stats.last_pose_jump},
                 {"frames_per_second", n.read / std::max(r.wall_s, 1e-9)}};
  if (!n.first_without_pose.empty()) frames["first_without_pose"] = n.first_without_pose;
  if (r.tf.invalid > 0) {
    frames["invalid_transforms"] = r.tf.invalid;
    frames["first_invalid_transform"] = r.tf.first_invalid;
  }
  if (!n.first_rejected.empty()) frames["first_rejected"] = n.first_rejected;
  return frames;
}

json KeyframesJson(const KeyframeWriter& writer, const RunRecord& r) {
  const PipelineStats& stats = r.stats;
  json keyframes = {{"selected", stats.keyframes},
                    {"inferred", stats.inferences},
                    {"dropped", stats.keyframes_dropped},
                    {"without_neighbours", stats.keyframes_without_neighbours},
                    {"withheld", stats.keyframes_withheld},
                    {"last_withheld", stats.last_withheld},
                    {"ranges_fitted", stats.ranges_fitted},
                    {"ranges_wide", stats.ranges_wide},
                    {"written", writer.written()},
                    {"per_second", stats.inferences / std::max(r.wall_s, 1e-9)},
                    {"mean_inference_ms", stats.mean_inference_ms}};
  if (!stats.last_error.empty()) keyframes["last_error"] = stats.last_error;
  return keyframes;
}

json AdaptationJson(const RunRecord& r) {
  const AdaptationStats& a = r.stats.adaptation;
  return {{"enabled", r.config.adaptation.enabled},
          {"state", a.state},
          {"budget", r.config.adaptation.budget},
          {"window_size", {a.window_width, a.window_height}},
          {"steps", a.steps},
          {"steps_per_second", a.steps / std::max(r.wall_s, 1e-9)},
          {"accepted_updates", a.accepted_updates},
          {"accepted_by_map", a.accepted_by_map},
          {"guard_judge", r.config.adaptation.guard_judge},
          {"rejected_updates", a.rejected_updates},
          {"rejected_inconsistent", a.rejected_inconsistent},
          {"rejected_moved", a.rejected_moved},
          {"rejected_map", a.rejected_map},
          {"drift", a.drift},
          {"rehearsal_steps", a.rehearsal_steps},
          {"rehearsal_loss", a.rehearsal_loss},
          {"selftrain",
           {{"weight", r.config.adaptation.selftrain_weight},
            {"target_windows", a.target_windows},
            {"target_coverage", a.target_coverage},
            {"last_target_loss", a.selftrain_loss},
            {"audited_pixels", a.target_audited_pixels},
            {"target_abs_rel", a.target_abs_rel},
            {"served_abs_rel", a.target_served_abs_rel},
            {"plane_fill", r.config.adaptation.selftrain_plane_fill},
            {"plane_coverage", a.target_plane_coverage},
            {"plane_audited_pixels", a.target_plane_audited_pixels},
            {"plane_abs_rel", a.target_plane_abs_rel},
            {"plane_served_abs_rel", a.target_plane_served_abs_rel}}},
          {"rollbacks", a.rollbacks},
          {"reverts", a.reverts},
          {"dropped_steps", a.dropped_steps},
          {"loss", a.loss},
          {"loss_running", a.loss_running},
          {"holdout_error_serving", a.holdout_error_serving},
          {"holdout_error_candidate", a.holdout_error_candidate},
          {"holdout_gain_t", a.holdout_gain_t},
          {"mean_step_ms", a.mean_step_ms},
          {"weights_version", a.weights_version},
          {"skipped_windows", a.skipped_windows},
          {"last_event", a.last_event}};
}

json OutputsJson(const AdaptBagOptions& o, const RunRecord& r, int64_t gt_keyframes) {
  const fs::path out(o.out);
  return {{"weights", r.weights_path},
          {"map", r.map_path},
          {"keyframes_csv", r.csv_path},
          {"summary", r.summary_path},
          {"depth", (out / "depth").string()},
          {"confidence", (out / "confidence").string()},
          {"depth_gt", gt_keyframes > 0 ? json((out / "depth_gt").string()) : json(nullptr)},
          {"depth_vis", (out / "depth_vis").string()},
          {"confidence_vis", (out / "confidence_vis").string()},
          {"images", o.no_images ? json(nullptr) : json((out / "images").string())}};
}

}  // namespace

json SummaryJson(const AdaptBagOptions& o, const MappingPipeline& pipeline,
                 const KeyframeWriter& writer, const RunRecord& r) {
  const int64_t gt_keyframes = writer.keyframes_with_gt();
  json summary = {
      {"bag", o.bag},
      {"config", r.config_path},
      {"checkpoint", r.config.model_path},
      {"device", pipeline.device_name()},
      {"input_size", {pipeline.input_width(), pipeline.input_height()}},
      {"queue_policy", r.config.queue_policy},
      {"realtime_factor", o.realtime_factor},
      {"interrupted", r.interrupted},
      {"in_flight_abandoned", r.abandoned},
      {"wall_seconds", r.wall_s},
      {"frames", FramesJson(r)},
      {"keyframes", KeyframesJson(writer, r)},
      {"adaptation", AdaptationJson(r)},
      {"depth_metrics",
       gt_keyframes > 0 ? MetricsJson(writer.metrics(), gt_keyframes) : json(nullptr)},
      {"prequential", gt_keyframes > 0 ? PrequentialJson(writer.scored()) : json(nullptr)},
      {"map",
       {{"points", r.map_points},
        {"voxels", r.stats.map.voxels},
        {"keyframes", r.stats.map.keyframes},
        {"points_integrated", r.stats.map.points_integrated}}},
      {"outputs", OutputsJson(o, r, gt_keyframes)}};
  summary["self_consistency"] = SelfConsistencyJson(writer.self_consistency());
  if (r.audit_guard) {
    summary["guard_audit"] = GuardAuditJson(pipeline.guard_decisions());
    summary["guard_audit"]["min_gain_t"] = r.config.adaptation.min_gain_t;
  }
  if (!r.final_pass.is_null()) summary["final_weights"] = r.final_pass;
  if (!r.initial_pass.is_null()) summary["initial_weights"] = r.initial_pass;
  if (!r.saved_weights.is_null()) summary["saved_weights"] = r.saved_weights;
  const double change = FinalAgainstInitial(r);
  if (std::isfinite(change)) summary["final_weights"]["abs_rel_change_vs_initial"] = change;
  if (!writer.error().empty()) summary["write_error"] = writer.error();
  if (!r.failed.empty()) summary["not_written"] = r.failed;
  return summary;
}

namespace {

void PrintFrames(const RunRecord& r) {
  const PipelineStats& stats = r.stats;
  const FeedCounts& n = r.n;
  const double wall_s = r.wall_s;
  std::cout << "amvs adapt-bag summary" << (r.interrupted ? " (interrupted)" : "") << "\n"
            << "  frames: " << n.read << " of " << n.images << " read, " << n.fed << " fed";
  if (n.without_pose > 0) std::cout << ", " << n.without_pose << " skipped without a pose";
  if (n.rejected > 0) std::cout << ", " << n.rejected << " rejected";
  std::cout << " in " << Fixed(wall_s, 1) << " s (" << Fixed(n.read / std::max(wall_s, 1e-9), 2)
            << " frames/s)\n";
  if (!n.first_without_pose.empty()) {
    std::cout << "    first without a pose: " << n.first_without_pose << "\n"
              << (r.tf.invalid > 0
                      ? "    (the bag's tf holds invalid transforms: NaN values or non-unit "
                        "quaternions; fix the poses it was recorded with)\n"
                      : "    (check --world-frame and the image frame_id, or that /tf covers "
                        "the image stamps)\n");
  }
  if (!n.first_rejected.empty()) std::cout << "    first rejected: " << n.first_rejected << "\n";
  if (stats.pose_jumps > 0) {
    std::cout << "    " << stats.pose_jumps
              << " pose jump(s), each a new segment; the last: " << stats.last_pose_jump << "\n";
  }
}

void PrintKeyframes(const MappingPipeline& pipeline, const RunRecord& r) {
  const PipelineStats& stats = r.stats;
  const double wall_s = r.wall_s;
  std::cout << "  keyframes: " << stats.keyframes << " selected, " << stats.inferences
            << " inferred (" << Fixed(stats.inferences / std::max(wall_s, 1e-9), 2)
            << " per second), " << stats.keyframes_without_neighbours << " without neighbours, "
            << stats.keyframes_withheld << " withheld (no parallax), " << stats.keyframes_dropped
            << " dropped; mean inference " << Fixed(stats.mean_inference_ms, 1) << " ms at "
            << pipeline.input_width() << "x" << pipeline.input_height() << " on "
            << pipeline.device_name() << "\n"
            << "  depth hypotheses: "
            << (r.config.depth_min > 0 && r.config.depth_max > 0 ? "fixed"
                                                                 : r.config.depth_range.mode);
  if (stats.ranges_fitted + stats.ranges_wide > 0) {
    std::cout << ", " << stats.ranges_fitted << " windows fitted to the scene, "
              << stats.ranges_wide << " over the checkpoint's range";
  }
  if (!stats.last_withheld.empty()) std::cout << "; last withheld: " << stats.last_withheld;
  std::cout << "\n";
}

void PrintAdaptation(const RunRecord& r, const json& summary) {
  const AdaptationStats& a = r.stats.adaptation;
  std::cout << "  adaptation: " << (r.config.adaptation.enabled ? a.state : std::string("off"))
            << ", " << a.steps << " steps (" << Fixed(a.mean_step_ms, 0) << " ms each), "
            << a.accepted_updates << " accepted"
            << (r.config.adaptation.guard_judge == "photometric"
                    ? std::string()
                    : " (" + std::to_string(a.accepted_by_map) + " by the map)")
            << ", " << a.rejected_updates << " rejected (" << a.rejected_inconsistent
            << " inconsistent, " << a.rejected_moved << " moved too much, " << a.rejected_map
            << " against the map), " << a.rollbacks << " rollbacks, " << a.reverts
            << " reverts, loss " << a.loss << " (running " << a.loss_running
            << "), weights version " << a.weights_version << "\n";
  if (r.config.adaptation.UsesMapTargets()) {
    std::cout << "  self-training: " << a.target_windows << " windows with targets from the map, "
              << Fixed(100 * a.target_coverage, 1) << " % of their depth grid on average";
    if (a.target_audited_pixels > 0) {
      std::cout << "; targets' AbsRel against the ground truth " << Fixed(a.target_abs_rel, 4)
                << " (the served depth over all pixels of those windows: "
                << Fixed(a.target_served_abs_rel, 4) << ")";
    }
    if (r.config.adaptation.selftrain_plane_fill) {
      std::cout << "; planes filled " << Fixed(100 * a.target_plane_coverage, 1)
                << " % of the grid";
      if (a.target_plane_audited_pixels > 0) {
        std::cout << " at AbsRel " << Fixed(a.target_plane_abs_rel, 4)
                  << " (the served depth there: " << Fixed(a.target_plane_served_abs_rel, 4) << ")";
      }
    }
    std::cout << "\n";
  }
  if (r.audit_guard) {
    const json& g = summary["guard_audit"];
    std::cout << "  guard audit (held-out windows vs ground truth): "
              << g["decisions"].get<int64_t>() << " decisions; accepted "
              << g["accepted_better"].get<int64_t>() << " better + "
              << g["accepted_worse"].get<int64_t>() << " worse, rejected "
              << g["rejected_worse"].get<int64_t>() << " worse + "
              << g["rejected_better"].get<int64_t>() << " better, reverted to the initial "
              << "weights " << g["reverted_better"].get<int64_t>() << " better + "
              << g["reverted_worse"].get<int64_t>() << " worse; the ground truth's error "
              << "is lower than the served depth's at "
              << g["ground_truth_scores_lower"].get<int64_t>() << " of them\n";
  }
}

void PrintScoringPasses(const RunRecord& r) {
  if (!r.final_pass.is_null()) {
    std::cout << "  final weights ("
              << fs::path(r.final_pass["weights"].get<std::string>()).filename().string()
              << ", a second pass over the bag, adaptation off): " << PassText(r.final_pass)
              << "\n";
  }
  if (!r.initial_pass.is_null()) {
    const double change = FinalAgainstInitial(r);
    std::cout << "  initial weights (the start checkpoint, the same pass): "
              << PassText(r.initial_pass)
              << (std::isfinite(change)
                      ? "; the final weights' AbsRel is " + std::string(change > 0 ? "+" : "") +
                            Fixed(100 * change, 1) + " % against it"
                      : std::string())
              << "\n";
  }
}

void PrintDepth(const AdaptBagOptions& o, const KeyframeWriter& writer, const RunRecord& r,
                const json& summary) {
  const FeedCounts& n = r.n;
  const DepthMetrics metrics = writer.metrics();
  const int64_t gt_keyframes = writer.keyframes_with_gt();
  if (gt_keyframes > 0 && metrics.pixels == 0) {
    std::cout << "  depth vs ground truth (" << gt_keyframes << " keyframes): no pixel "
              << "published (coverage 0 %: every window withheld or without confident depth)\n";
  } else if (gt_keyframes > 0) {
    std::cout << "  depth vs ground truth (" << gt_keyframes << " keyframes): AbsRel "
              << Fixed(metrics.abs_rel, 4) << ", MAE " << Fixed(metrics.mae, 4) << " m, RMSE "
              << Fixed(metrics.rmse, 4) << " m, delta<1.25 " << Fixed(100 * metrics.delta_125, 1)
              << " %, coverage " << Fixed(100 * metrics.coverage, 1) << " %\n";
    const json& p = summary["prequential"];
    auto abs_rel = [](const json& h) {
      return h["abs_rel"].is_null() ? std::string("n/a") : Fixed(h["abs_rel"].get<double>(), 4);
    };
    std::cout << "  prequential (each keyframe scored with the weights that inferred it): AbsRel "
              << abs_rel(p["first_half"]) << " over the first " << p["first_half"]["keyframes"]
              << " keyframes, " << abs_rel(p["second_half"]) << " over the last "
              << p["second_half"]["keyframes"] << "\n";
    PrintScoringPasses(r);
  } else if (r.has_depth && n.with_gt == 0) {
    std::cout << "  depth vs ground truth: no frame had matching ground truth (" << n.gt_unmatched
              << " frames without a depth message within --depth-max-dt " << o.depth_max_dt
              << " s)\n";
  } else if (r.has_depth) {
    std::cout << "  depth vs ground truth: none scored (" << n.with_gt
              << " frames had ground truth, but no keyframe with it was inferred)\n";
  }
}

void PrintSavedWeights(const AdaptBagOptions& o, const RunRecord& r) {
  if (!r.saved_weights.is_null()) {
    const json& w = r.saved_weights;
    const std::string reason = w["reason"].get<std::string>();
    std::cout << "  saved weights: ";
    if (!w["checked"].get<bool>()) {
      std::cout << reason << "\n";
    } else if (w["saved"] == "start") {
      std::cout << "the START weights, as adapted.pt: the adapted ones agree less across views ("
                << reason << "); they are kept in " << w["rejected"].get<std::string>()
                << " (--keep-adapted saves them as adapted.pt)\n";
    } else if (w["passed"].get<bool>()) {
      std::cout << "adapted, checked: " << reason << "\n";
    } else if (o.keep_adapted) {
      std::cout << "adapted (--keep-adapted), although they agree less across views: " << reason
                << "\n";
    } else {
      std::cout << "adapted, although they failed the check (" << reason
                << "): the start weights could not replace them (see below)\n";
    }
  }
}

}  // namespace

void PrintSummary(const AdaptBagOptions& o, const MappingPipeline& pipeline,
                  const KeyframeWriter& writer, const RunRecord& r, const json& summary) {
  PrintFrames(r);
  PrintKeyframes(pipeline, r);
  PrintAdaptation(r, summary);
  PrintDepth(o, writer, r, summary);
  PrintSavedWeights(o, r);
  const PipelineStats& stats = r.stats;
  std::cout << "  map: " << r.map_points << " points (" << stats.map.voxels << " voxels)\n"
            << "  wrote " << r.weights_path << ", " << r.map_path << ", " << r.csv_path << ", "
            << r.summary_path << " and " << writer.written() << " keyframe(s) under " << o.out
            << "/{depth,confidence,depth_vis,confidence_vis" << (o.no_images ? "" : ",images")
            << "}/\n";
  if (!writer.error().empty()) {
    std::cout << "  warning: some keyframe files could not be written: " << writer.error() << "\n";
  }
}

}  // namespace adaptive_mvs::tools
