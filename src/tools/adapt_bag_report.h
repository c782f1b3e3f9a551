// What `amvs adapt-bag` reports: summary.json and the console summary, from the run's record.
// Free of ROS, so that amvs and tests can build and read these reports without a bag.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "adaptive_mvs/pipeline/self_consistency.h"
#include "bag_tool_common.h"
#include "keyframe_writer.h"

namespace adaptive_mvs::tools {

// Keys in the order written: summary.json is read by people as well as by scripts.
using json = nlohmann::ordered_json;

struct AdaptBagOptions {
  std::string bag;
  std::string out;
  std::string image_topic = kDefaultImageTopic;
  std::string camera_info_topic = kDefaultCameraInfoTopic;
  std::string depth_topic = kDefaultDepthTopic;
  std::string world_frame = kDefaultWorldFrame;
  std::string camera_frame;  // empty = each image's header.frame_id
  std::string config;
  std::vector<std::string> sets;
  std::string checkpoint;
  bool no_adapt = false;
  std::string device;          // empty = the config's
  int threads = -1;            // < 0 = the config's
  double realtime_factor = 0;  // 0 = as fast as possible, nothing dropped
  double depth_max_dt = 0.005;
  size_t limit = 0;
  bool no_images = false;
  bool force = false;
  double stop_grace = 10;      // s the work in flight gets after an interrupt
  bool no_final_pass = false;  // skip the second pass with the saved weights
  bool score_initial = false;  // also a pass with the start weights
  bool keep_adapted = false;   // save the adapted weights even when the check finds them worse
  double consistency_min_gain = 0.01;   // the check: relative fall of the disagreement needed
  double consistency_tolerance = 0.05;  // the check: relative fall of the share within 3 % allowed
};

// The bag's transforms as loaded.
struct TfSummary {
  size_t dynamic = 0, statics = 0;
  std::set<std::string> frames;
  size_t invalid = 0;         // NaN / Inf values or a non-unit quaternion: left out
  std::string first_invalid;  // which, and why
};

// What became of the images read so far.
struct FeedCounts {
  int64_t images = 0;  // in the bag (up to the limit)
  int64_t read = 0;
  int64_t fed = 0;        // handed to the pipeline (counted by the caller)
  int64_t keyframes = 0;  // of them selected as keyframes (counted by the caller)
  int64_t without_pose = 0;
  int64_t rejected = 0;  // bad image / camera_info / depth, or refused by the pipeline
  int64_t with_gt = 0;
  int64_t gt_unmatched = 0;
  std::string first_without_pose, first_rejected;
  // Counts a frame that could not be used, keeping the first reason.
  void Reject(const std::string& why);
};

// What a run did, for summary.json and the printed summary.
struct RunRecord {
  std::string config_path;
  MappingPipelineConfig config;
  bool audit_guard = false;
  bool interrupted = false;
  bool abandoned = false;  // work in flight left out after the grace
  double wall_s = 0;
  FeedCounts n;
  TfSummary tf;
  bool has_depth = false;
  PipelineStats stats;
  // The files: each tried even when an earlier one fails (a full disk).
  std::string weights_path, map_path, csv_path, summary_path;
  std::vector<std::string> written, failed;
  int64_t map_points = 0;
  // The scoring passes after the run (null: not run), their depth's self-consistency, and the
  // check of the saved weights (null: not made).
  json final_pass, initial_pass;
  SelfConsistencyScore final_consistency, initial_consistency;
  json saved_weights;
};

// Errors over no pixel (every window withheld) are no score: null, not a perfect 0.
json MetricsJson(const DepthMetrics& m, int64_t keyframes);
// The guard's audited decisions: counts by outcome and every decision (summary.json). A revert
// (the initial weights replace the serving ones) is counted apart from the candidate's 2 x 2.
json GuardAuditJson(const std::vector<GuardDecision>& decisions);
// Prequential depth error: the keyframes with ground truth in the order they were inferred, each
// scored with the weights that inferred it, split into a first and a second half (pixels pooled
// within each half; an odd keyframe goes to the second), and the per-keyframe curve.
json PrequentialJson(const std::vector<ScoredKeyframe>& scored);
// How well the published depth agreed with itself across windows (no ground truth needed).
json SelfConsistencyJson(const SelfConsistencyScore& c);

// A scoring pass's AbsRel, NaN when it scored nothing.
double PassAbsRel(const json& pass);
// The final weights' AbsRel relative to the initial weights' (-0.05: 5 % lower), NaN unless both
// passes scored.
double FinalAgainstInitial(const RunRecord& r);
// A scoring pass on the console: its AbsRel, delta and coverage.
std::string PassText(const json& pass);

// summary.json of a run.
json SummaryJson(const AdaptBagOptions& o, const MappingPipeline& pipeline,
                 const KeyframeWriter& writer, const RunRecord& r);
// The summary on stdout: what was read, inferred, adapted and scored, and what was written.
void PrintSummary(const AdaptBagOptions& o, const MappingPipeline& pipeline,
                  const KeyframeWriter& writer, const RunRecord& r, const json& summary);

}  // namespace adaptive_mvs::tools
