// `amvs adapt-bag`: runs the mapping pipeline (inference, online self-supervised adaptation,
// incremental map) over a recorded bag, read directly with the rosbag API (no ROS master), and
// writes the adapted weights, the map, per-keyframe depth and a log a person can plot.
#include <ros/time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "adaptive_mvs/ros/mapping_node_params.h"
#include "bag_frames.h"
#include "bag_tool_common.h"
#include "commands.h"
#include "keyframe_writer.h"
#include "runtime_options.h"

namespace adaptive_mvs::tools {
namespace {
namespace fs = std::filesystem;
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
  double consistency_tolerance = 0.05;  // the check: relative rise of the disagreement allowed
};

const char* kAdaptBagFooter = R"(Reads (topics as `amvs make-bag` writes them by default):
  --image-topic         sensor_msgs/Image (colour, mono, Bayer or yuv422; 8 or 16 bit), rectified
  --camera-info-topic   sensor_msgs/CameraInfo (nearest stamp; no distortion)
  /tf, /tf_static       all of them are loaded first; each image's pose is the lookup
                        --world-frame <- image frame (header.frame_id, or --camera-frame) at
                        its stamp; images without one are skipped and counted
  --depth-topic         optional ground-truth depth (32FC1 metres or 16UC1 mm), matched to an
                        image within --depth-max-dt seconds: scores every keyframe
Configuration, later ones win: the built-in defaults, --config (default: config/default.yaml
of the source tree or the installed share folder; the node's own keys are skipped), every
--set key=value (names as in that file; `amvs adapt-bag --list-keys` prints them), then
-c/--checkpoint (default: the default weights), --no-adapt, --device, --threads.
Without --realtime-factor every frame is fed and waits for the network (queue_policy block):
results do not depend on the machine's speed. --realtime-factor X feeds frames at X times
their bag timing with queue_policy drop_oldest, as the live node would see them.

Writes under OUTDIR:
  adapted.pt                  the serving weights at the end (load with -c / model_path), or
                              the start weights when those fail the check (adapted_rejected.pt)
  map.ply                     the incremental map (binary PLY, x y z rgb confidence views)
  depth/<keyframe>.pfm        depth, metres, 0 = invalid, at the output resolution
  confidence/<keyframe>.pfm   photometric confidence in [0, 1]
  depth_gt/<keyframe>.pfm     the ground truth each keyframe was scored against, on the
                              depth's grid (bags with --depth-topic only; 0 = none there)
  depth_vis/, confidence_vis/ colour-mapped PNGs of both
  images/<keyframe>.png       the reference image at the network's input size
  keyframes.csv               one row per keyframe: stamp, inference ms, weights version,
                              adaptation steps / loss / guard decisions, metrics vs GT
  summary.json                counts, rates, adaptation figures, depth metrics over all
                              keyframes with GT (AbsRel, MAE, RMSE, delta<1.25), map size,
                              the path of every output
  final_weights/              adaptation on: a second pass over the whole bag with
                              adapted.pt, adaptation off, no map (depth/, confidence/,
                              keyframes.csv; summary.json "final_weights"). The prequential
                              score says how the robot fared while it adapted; this one says
                              what the saved weights are worth. --no-final-pass skips it
  initial_weights/            when an update was accepted, or with --score-initial: the same
                              pass with the start weights
  adapted_rejected.pt         adapted weights whose depth agrees less across views than the
                              start weights' (by more than --consistency-tolerance): adapted.pt
                              is then a copy of the start checkpoint (summary.json
                              "saved_weights"; --keep-adapted saves them as adapted.pt instead)
Ctrl-C (or SIGTERM) stops reading; the keyframe and adaptation step in flight get
--stop-grace seconds to finish, then the weights, map and logs so far are written and the
exit code is 130. Work still in flight after the grace (or at a second Ctrl-C) is left out of
them (summary.json: in_flight_abandoned); a third Ctrl-C ends the program at once.

Examples:
  amvs make-bag ../shared/data/7scenes-redkitchen -o /tmp/redkitchen.bag \
      --color-intrinsics 525 525 320 240 --with-depth
  amvs adapt-bag /tmp/redkitchen.bag -o /tmp/redkitchen_adapt
  amvs adapt-bag /tmp/redkitchen.bag -o /tmp/baseline --no-adapt
  amvs adapt-bag run.bag -o out --set max_input_width=160 --set max_input_height=128 \
      --set adaptation_lr=1e-5 --threads 2
  amvs adapt-bag run.bag -o out --realtime-factor 1 --image-topic /cam/color/image_rect)";

// config/default.yaml of the first package data folder that has one (PackageDataDirs: this
// program's install, ROS_PACKAGE_PATH, its source tree); empty when there is none.
std::string DefaultConfigPath(std::string* looked) {
  for (const std::string& dir : PackageDataDirs()) {
    const fs::path path = fs::path(dir) / "config" / "default.yaml";
    if (fs::is_regular_file(path)) return path.string();
    *looked += "\n  " + path.string();
  }
  return "";
}

// --set key=value, through the same field table as the YAML file.
void ApplySets(const std::vector<std::string>& sets, MappingPipelineConfig* config) {
  for (const std::string& s : sets) {
    const size_t eq = s.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw InputError("--set", "'" + s + "' is not key=value (e.g. --set adaptation_lr=1e-5)");
    }
    ApplyConfigValues({{s.substr(0, eq), s.substr(eq + 1)}}, MappingPipelineConfigFields(),
                      "--set " + s, config);
  }
}

// Errors over no pixel (every window withheld) are no score: null, not a perfect 0.
json MetricsJson(const DepthMetrics& m, int64_t keyframes) {
  auto v = [&](double x) { return m.pixels > 0 ? json(x) : json(nullptr); };
  return {
      {"keyframes", keyframes},      {"gt_pixels", m.gt_pixels},    {"pixels", m.pixels},
      {"coverage", m.coverage},      {"abs_rel", v(m.abs_rel)},     {"mae", v(m.mae)},
      {"rmse", v(m.rmse)},           {"sq_rel", v(m.sq_rel)},       {"log_rmse", v(m.log_rmse)},
      {"delta_105", v(m.delta_105)}, {"delta_110", v(m.delta_110)}, {"delta_125", v(m.delta_125)}};
}

// The guard's audited decisions: counts by outcome and every decision (summary.json). A revert
// (the initial weights replace the serving ones) is counted apart from the candidate's 2 x 2.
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

// Prequential depth error: the keyframes with ground truth in the order they were inferred, each
// scored with the weights that inferred it, split into a first and a second half (pixels pooled
// within each half; an odd keyframe goes to the second), and the per-keyframe curve.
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

// The vertex count of a PLY we wrote (its header), without reading the points.
int64_t PlyVertexCount(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  while (std::getline(in, line) && line.rfind("end_header", 0) != 0) {
    std::istringstream s(line);
    std::string word, element;
    int64_t n = 0;
    if (s >> word >> element >> n && word == "element" && element == "vertex") return n;
  }
  return -1;
}

// The per-keyframe files an earlier run left in `dir`'s keyframe folders (only those; other
// files stay).
void ClearKeyframeFolders(const fs::path& dir) {
  std::error_code ec;
  for (const char* sub :
       {"depth", "confidence", "depth_gt", "depth_vis", "confidence_vis", "images"}) {
    if (fs::is_directory(dir / sub, ec)) {
      for (const auto& e : fs::directory_iterator(dir / sub, ec)) {
        if (e.is_regular_file(ec)) fs::remove(e.path(), ec);
      }
    }
  }
}

void PrepareOutput(const AdaptBagOptions& o) {
  const fs::path out(o.out);
  if (fs::exists(out) && !fs::is_directory(out)) {
    throw InputError(o.out, "exists and is not a folder; give a folder for the outputs");
  }
  if (!o.force && (fs::exists(out / "summary.json") || fs::exists(out / "adapted.pt"))) {
    throw InputError(o.out,
                     "holds the results of an earlier run; choose another folder or add "
                     "--force to replace them");
  }
  CreateDirectories(o.out);
  if (::access(o.out.c_str(), W_OK) != 0) {
    throw InputError(o.out, "folder is not writable (permissions?); choose another -o");
  }
  // --force: the earlier run's outputs go first, so that no stale depth map is left beside the
  // new ones (only what adapt-bag writes; other files in the folder stay).
  std::error_code ec;
  for (const char* file :
       {"summary.json", "adapted.pt", "adapted_rejected.pt", "map.ply", "keyframes.csv"}) {
    fs::remove(out / file, ec);
  }
  ClearKeyframeFolders(out);
  for (const char* pass : {"final_weights", "initial_weights"}) {
    fs::remove(out / pass / "keyframes.csv", ec);
    ClearKeyframeFolders(out / pass);
  }
  for (const char* sub : {"depth", "confidence", "depth_vis", "confidence_vis", "images"}) {
    if (o.no_images && std::string(sub) == "images") continue;
    CreateDirectories((out / sub).string());
  }
}

// The pipeline's configuration from the built-in defaults, --config (or config/default.yaml),
// every --set, then the flags; validated. *path is the file read (empty: none), *note what the
// log says of it.
MappingPipelineConfig LoadConfig(const AdaptBagOptions& o, std::string* path, std::string* note) {
  MappingPipelineConfig config;
  *path = o.config;
  if (path->empty()) {
    std::string looked;
    *path = DefaultConfigPath(&looked);
    if (path->empty()) *note = "built-in defaults (no config/default.yaml at:" + looked + ")";
  } else if (!fs::is_regular_file(*path)) {
    throw InputError(*path, "--config file does not exist");
  }
  if (!path->empty()) {
    LoadMappingPipelineConfigYaml(*path, &config, adaptive_mvs_ros::NodeParameterNames());
    *note = *path;
  }
  for (const std::string& set : o.sets) {
    if (set.rfind("queue_policy", 0) == 0) {
      throw InputError("--set " + set,
                       "adapt-bag chooses queue_policy itself: block (every frame waits for "
                       "the network) without --realtime-factor, drop_oldest with it; remove "
                       "this --set");
    }
  }
  ApplySets(o.sets, &config);
  if (!o.checkpoint.empty()) {
    config.model_path = o.checkpoint;
  } else if (config.model_path.empty()) {
    config.model_path = DefaultModelPath();
  }
  if (!fs::is_regular_file(config.model_path)) {
    throw InputError(config.model_path,
                     "checkpoint does not exist (from " +
                         std::string(o.checkpoint.empty() ? "the config" : "--checkpoint") +
                         "); give -c FILE.pt");
  }
  if (o.no_adapt) config.adaptation.enabled = false;
  if (!o.device.empty()) config.device = o.device;
  if (o.threads >= 0) {
    config.inference_threads = o.threads;
    config.adaptation.threads = o.threads;
  }
  config.Validate();  // as given: a bad queue_policy in the config file is named too
  config.queue_policy = o.realtime_factor > 0 ? "drop_oldest" : "block";
  return config;
}

// Feeds every frame of the bag to the pipeline (at the bag's timing scaled by
// --realtime-factor, or as fast as the pipeline takes them), with a progress line, until the
// bag ends or Ctrl-C; then, unless interrupted, waits for the queued work and the guard's last
// check. Returns the wall time of the feed.
double FeedBag(const AdaptBagOptions& o, BagFrames& frames, MappingPipeline& pipeline,
               FeedCounts* n, const std::string& label = "adapt-bag") {
  n->images = frames.images();
  ProgressLine progress;
  const auto t0 = std::chrono::steady_clock::now();
  double first_stamp = -1;
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  auto progress_text = [&] {
    const PipelineStats s = pipeline.stats();
    const double t = elapsed();
    const double rate = n->read / std::max(t, 1e-9);
    return label + ": frame " + std::to_string(n->read) + "/" + std::to_string(n->images) +
           ", keyframes " + std::to_string(s.keyframes) + " (" + std::to_string(s.inferences) +
           " inferred), steps " + std::to_string(s.adaptation.steps) + ", " + Fixed(rate, 2) +
           " frames/s, ETA " + HumanSeconds((n->images - n->read) / std::max(rate, 1e-9));
  };
  Frame frame;
  while (!Interrupted() && frames.Next(&frame, n)) {
    if (o.realtime_factor > 0) {
      // Frames arrive as they were recorded (scaled), whether or not the network keeps up.
      if (first_stamp < 0) first_stamp = frame.stamp;
      const double due = (frame.stamp - first_stamp) / o.realtime_factor;
      while (!Interrupted() && elapsed() < due) {
        std::this_thread::sleep_for(
            std::chrono::duration<double>(std::min(0.05, std::max(0.0, due - elapsed()))));
      }
    }
    try {
      if (pipeline.AddFrame(frame)) ++n->keyframes;
      ++n->fed;
    } catch (const InputError& e) {
      n->Reject(e.what());
    }
    progress.Update(progress_text());
  }
  if (!Interrupted()) {
    progress.Update(progress_text() + ", finishing the queued work", true);
    pipeline.Flush();
    // The last steps since the guard's previous check are judged too, so they can reach
    // adapted.pt.
    pipeline.CheckAdaptationNow();
  }
  progress.Update(progress_text(), true);
  progress.Finish();
  return elapsed();
}

// Stops the pipeline: the keyframe in flight is finished, fused into the map and logged, so
// the files and the figures written next describe the same state. After an interrupt it gets
// --stop-grace seconds (a window at the largest sizes takes minutes on a CPU): past them, or at
// a second interrupt, the workers are left running (the process then ends without joining
// them) and true is returned: what is done is written without it.
bool StopPipeline(const AdaptBagOptions& o, MappingPipeline& pipeline, bool interrupted) {
  if (!interrupted) {
    pipeline.Stop();
    return false;
  }
  auto stopped = std::make_shared<std::atomic<bool>>(false);
  std::thread stopper([&pipeline, stopped] {
    pipeline.Stop();
    *stopped = true;
  });
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(std::max(0.0, o.stop_grace));
  while (!*stopped && InterruptCount() < 2 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (*stopped) {
    stopper.join();
    return false;
  }
  stopper.detach();
  std::cerr << "adapt-bag: the work in flight did not finish "
            << (InterruptCount() >= 2 ? std::string("before the second interrupt")
                                      : "within --stop-grace " + Fixed(o.stop_grace, 1) + " s")
            << "; writing what is done without it\n";
  return true;
}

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

// Tries to write one output, recording it as written or failed.
void Attempt(RunRecord* r, const std::string& path, const std::function<void()>& write) {
  try {
    write();
    r->written.push_back(path);
  } catch (const std::exception& e) {
    r->failed.push_back(path + " (" + e.what() + ")");
    std::cerr << "adapt-bag: could not write " << path << ": " << e.what() << "\n";
  }
}

// keyframes.csv, map.ply and adapted.pt; what fits is kept.
void WriteOutputs(const AdaptBagOptions& o, MappingPipeline& pipeline, const KeyframeWriter& writer,
                  RunRecord* r) {
  const fs::path out(o.out);
  r->weights_path = (out / "adapted.pt").string();
  r->map_path = (out / "map.ply").string();
  r->csv_path = (out / "keyframes.csv").string();
  r->summary_path = (out / "summary.json").string();
  const std::vector<std::string> rows = writer.rows();
  Attempt(r, r->csv_path, [&] {
    WriteFileAtomically(
        r->csv_path,
        [&](std::ostream& s) {
          s << KeyframeWriter::Header() << "\n";
          for (const std::string& row : rows) s << row << "\n";
        },
        false);
  });
  Attempt(r, r->map_path, [&] { pipeline.SaveMap(r->map_path); });
  Attempt(r, r->weights_path, [&] { pipeline.SaveWeights(r->weights_path); });
  r->stats = pipeline.stats();
  r->map_points = PlyVertexCount(r->map_path);
}

// How well the published depth agreed with itself across windows (no ground truth needed).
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

// One scoring pass: `weights` over the whole bag again with the run's configuration, adaptation
// off, no map, every frame (block), scored against the bag's depth like the run itself. Its
// keyframe files and keyframes.csv go to OUTDIR/<name>/. Returns its summary.json entry (null
// metrics when no keyframe was scored); *interrupted tells whether Ctrl-C cut it short.
json ScorePass(const AdaptBagOptions& o, const RunRecord& r, const std::string& weights,
               const std::string& name, bool* interrupted, SelfConsistencyScore* consistency) {
  MappingPipelineConfig config = r.config;
  config.model_path = weights;
  config.adaptation.enabled = false;
  config.adaptation.audit = false;
  config.integrate_map = false;
  config.queue_policy = "block";
  const fs::path dir = fs::path(o.out) / name;
  for (const char* sub : {"depth", "confidence", "depth_vis", "confidence_vis"}) {
    CreateDirectories((dir / sub).string());
  }
  BagFrames frames({o.bag, o.image_topic, o.camera_info_topic, o.depth_topic, o.world_frame,
                    o.camera_frame, o.depth_max_dt, o.limit});
  MappingPipeline pipeline(config);
  auto writer = std::make_unique<KeyframeWriter>(dir, false, &pipeline);
  pipeline.SetOutputCallback([w = writer.get()](const KeyframeOutput& k) { w->Push(k); });
  struct StopGuard {
    MappingPipeline& pipeline;
    ~StopGuard() { pipeline.Stop(); }
  } stop_guard{pipeline};
  InterruptWatcher watcher([&pipeline] { pipeline.RequestStop(); });
  pipeline.Start();
  AdaptBagOptions pass = o;
  pass.realtime_factor = 0;
  FeedCounts n;
  const double wall_s = FeedBag(pass, frames, pipeline, &n, "adapt-bag (" + name + ")");
  *interrupted = Interrupted();
  StopPipeline(o, pipeline, *interrupted);
  writer->Finish();
  const std::string csv = (dir / "keyframes.csv").string();
  const std::vector<std::string> rows = writer->rows();
  WriteFileAtomically(
      csv,
      [&](std::ostream& s) {
        s << KeyframeWriter::Header() << "\n";
        for (const std::string& row : rows) s << row << "\n";
      },
      false);
  const int64_t scored = writer->keyframes_with_gt();
  *consistency = writer->self_consistency();
  json pass_json = {
      {"weights", weights},
      {"interrupted", *interrupted},
      {"wall_seconds", wall_s},
      {"keyframes_inferred", pipeline.stats().inferences},
      {"depth_metrics", scored > 0 ? MetricsJson(writer->metrics(), scored) : json(nullptr)},
      {"self_consistency", SelfConsistencyJson(writer->self_consistency())},
      {"keyframes_csv", csv},
      {"depth", (dir / "depth").string()},
      {"confidence", (dir / "confidence").string()}};
  return pass_json;
}

// `from`, whole, as `to` (written atomically).
void CopyFileAtomically(const std::string& from, const std::string& to) {
  WriteFileAtomically(to, [&](std::ostream& s) {
    std::ifstream in(from, std::ios::binary);
    if (!in) throw InputError(from, "cannot be read again to copy it to " + to);
    s << in.rdbuf();
  });
}

// The check of adapted.pt against the start weights (JudgeAdaptedWeights). Weights that fail it
// are moved to adapted_rejected.pt and adapted.pt becomes a copy of the start checkpoint, unless
// --keep-adapted; either way summary.json "saved_weights" says what was decided and why.
void CheckSavedWeights(const AdaptBagOptions& o, bool changed, RunRecord* r) {
  if (!changed) {
    r->saved_weights = {{"checked", false},
                        {"saved", "adapted"},
                        {"reason", "no update was accepted: adapted.pt holds the start weights"}};
    return;
  }
  const SavedWeightsVerdict v =
      JudgeAdaptedWeights(r->initial_consistency, r->final_consistency, o.consistency_tolerance);
  r->saved_weights = {{"checked", true},
                      {"passed", v.keep_adapted},
                      {"start_mean_error", v.start_error},
                      {"adapted_mean_error", v.adapted_error},
                      {"change", v.change},
                      {"start_within_3", v.start_within_3},
                      {"adapted_within_3", v.adapted_within_3},
                      {"within_3_change", v.within_3_change},
                      {"tolerance", o.consistency_tolerance},
                      {"reason", v.reason}};
  if (v.keep_adapted || o.keep_adapted) {
    r->saved_weights["saved"] = "adapted";
    return;
  }
  // adapted.pt is never missing: the adapted weights are first given a second name (a hard
  // link, else a copy), then the start weights replace adapted.pt atomically.
  const std::string rejected = (fs::path(o.out) / "adapted_rejected.pt").string();
  try {
    std::error_code ec;
    fs::remove(rejected, ec);
    fs::create_hard_link(r->weights_path, rejected, ec);
    if (ec) CopyFileAtomically(r->weights_path, rejected);
  } catch (const std::exception& e) {
    r->failed.push_back(rejected + " (the adapted weights failed the check, but could not be " +
                        "kept under this name: " + e.what() + "; " + r->weights_path +
                        " still holds them)");
    r->saved_weights["saved"] = "adapted";
    return;
  }
  r->written.push_back(rejected);
  r->saved_weights["rejected"] = rejected;
  if (r->final_pass.is_object()) r->final_pass["weights"] = rejected;
  try {
    CopyFileAtomically(r->config.model_path, r->weights_path);
    r->saved_weights["saved"] = "start";
  } catch (const std::exception& e) {
    r->failed.push_back(r->weights_path + " (the adapted weights failed the check, and the start " +
                        "weights could not replace them: " + e.what() + "; it still holds the " +
                        "adapted weights, as does " + rejected + ")");
    r->saved_weights["saved"] = "adapted";
  }
}

// A scoring pass's AbsRel, NaN when it scored nothing.
double PassAbsRel(const json& pass) {
  if (!pass.is_object() || !pass["depth_metrics"].is_object() ||
      pass["depth_metrics"]["abs_rel"].is_null()) {
    return std::nan("");
  }
  return pass["depth_metrics"]["abs_rel"].get<double>();
}

// The final weights' AbsRel relative to the initial weights' (-0.05: 5 % lower), NaN unless both
// passes scored.
double FinalAgainstInitial(const RunRecord& r) {
  const double final_abs_rel = PassAbsRel(r.final_pass);
  const double initial_abs_rel = PassAbsRel(r.initial_pass);
  if (!(initial_abs_rel > 0) || !std::isfinite(final_abs_rel)) return std::nan("");
  return final_abs_rel / initial_abs_rel - 1;
}

// A scoring pass on the console: its AbsRel, delta and coverage.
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

json SummaryJson(const AdaptBagOptions& o, const MappingPipeline& pipeline,
                 const KeyframeWriter& writer, const RunRecord& r) {
  const fs::path out(o.out);
  const PipelineStats& stats = r.stats;
  const AdaptationStats& a = stats.adaptation;
  const FeedCounts& n = r.n;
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
      {"frames",
       {{"images", n.images},
        {"read", n.read},
        {"fed", n.fed},
        {"without_pose", n.without_pose},
        {"rejected", n.rejected},
        {"with_gt", n.with_gt},
        {"pose_jumps", stats.pose_jumps},
        {"last_pose_jump", stats.last_pose_jump},
        {"frames_per_second", n.read / std::max(r.wall_s, 1e-9)}}},
      {"keyframes",
       {{"selected", stats.keyframes},
        {"inferred", stats.inferences},
        {"dropped", stats.keyframes_dropped},
        {"without_neighbours", stats.keyframes_without_neighbours},
        {"withheld", stats.keyframes_withheld},
        {"last_withheld", stats.last_withheld},
        {"ranges_fitted", stats.ranges_fitted},
        {"ranges_wide", stats.ranges_wide},
        {"written", writer.written()},
        {"per_second", stats.inferences / std::max(r.wall_s, 1e-9)},
        {"mean_inference_ms", stats.mean_inference_ms}}},
      {"adaptation",
       {{"enabled", r.config.adaptation.enabled},
        {"state", a.state},
        {"budget", r.config.adaptation.budget},
        {"window_size", {a.window_width, a.window_height}},
        {"steps", a.steps},
        {"steps_per_second", a.steps / std::max(r.wall_s, 1e-9)},
        {"accepted_updates", a.accepted_updates},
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
          {"served_abs_rel", a.target_served_abs_rel}}},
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
        {"last_event", a.last_event}}},
      {"depth_metrics",
       gt_keyframes > 0 ? MetricsJson(writer.metrics(), gt_keyframes) : json(nullptr)},
      {"prequential", gt_keyframes > 0 ? PrequentialJson(writer.scored()) : json(nullptr)},
      {"map",
       {{"points", r.map_points},
        {"voxels", stats.map.voxels},
        {"keyframes", stats.map.keyframes},
        {"points_integrated", stats.map.points_integrated}}},
      {"outputs",
       {{"weights", r.weights_path},
        {"map", r.map_path},
        {"keyframes_csv", r.csv_path},
        {"summary", r.summary_path},
        {"depth", (out / "depth").string()},
        {"confidence", (out / "confidence").string()},
        {"depth_gt", gt_keyframes > 0 ? json((out / "depth_gt").string()) : json(nullptr)},
        {"depth_vis", (out / "depth_vis").string()},
        {"confidence_vis", (out / "confidence_vis").string()},
        {"images", o.no_images ? json(nullptr) : json((out / "images").string())}}}};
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
  if (!n.first_without_pose.empty()) summary["frames"]["first_without_pose"] = n.first_without_pose;
  if (r.tf.invalid > 0) {
    summary["frames"]["invalid_transforms"] = r.tf.invalid;
    summary["frames"]["first_invalid_transform"] = r.tf.first_invalid;
  }
  if (!n.first_rejected.empty()) summary["frames"]["first_rejected"] = n.first_rejected;
  if (!writer.error().empty()) summary["write_error"] = writer.error();
  if (!stats.last_error.empty()) summary["keyframes"]["last_error"] = stats.last_error;
  if (!r.failed.empty()) summary["not_written"] = r.failed;
  return summary;
}

// The summary on stdout: what was read, inferred, adapted and scored, and what was written.
void PrintSummary(const AdaptBagOptions& o, const MappingPipeline& pipeline,
                  const KeyframeWriter& writer, const RunRecord& r, const json& summary) {
  const PipelineStats& stats = r.stats;
  const AdaptationStats& a = stats.adaptation;
  const FeedCounts& n = r.n;
  const double wall_s = r.wall_s;
  const DepthMetrics metrics = writer.metrics();
  const int64_t gt_keyframes = writer.keyframes_with_gt();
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
  std::cout << "\n"
            << "  adaptation: " << (r.config.adaptation.enabled ? a.state : std::string("off"))
            << ", " << a.steps << " steps (" << Fixed(a.mean_step_ms, 0) << " ms each), "
            << a.accepted_updates << " accepted, " << a.rejected_updates << " rejected ("
            << a.rejected_inconsistent << " inconsistent, " << a.rejected_moved
            << " moved too much, " << a.rejected_map << " against the map), " << a.rollbacks
            << " rollbacks, " << a.reverts << " reverts, loss " << a.loss << " (running "
            << a.loss_running << "), weights version " << a.weights_version << "\n";
  if (r.config.adaptation.selftrain_weight > 0) {
    std::cout << "  self-training: " << a.target_windows << " windows with targets from the map, "
              << Fixed(100 * a.target_coverage, 1) << " % of their depth grid on average";
    if (a.target_audited_pixels > 0) {
      std::cout << "; targets' AbsRel against the ground truth " << Fixed(a.target_abs_rel, 4)
                << " (the served depth over all pixels of those windows: "
                << Fixed(a.target_served_abs_rel, 4) << ")";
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
  } else if (r.has_depth && n.with_gt == 0) {
    std::cout << "  depth vs ground truth: no frame had matching ground truth (" << n.gt_unmatched
              << " frames without a depth message within --depth-max-dt " << o.depth_max_dt
              << " s)\n";
  } else if (r.has_depth) {
    std::cout << "  depth vs ground truth: none scored (" << n.with_gt
              << " frames had ground truth, but no keyframe with it was inferred)\n";
  }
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
  std::cout << "  map: " << r.map_points << " points (" << stats.map.voxels << " voxels)\n"
            << "  wrote " << r.weights_path << ", " << r.map_path << ", " << r.csv_path << ", "
            << r.summary_path << " and " << writer.written() << " keyframe(s) under " << o.out
            << "/{depth,confidence,depth_vis,confidence_vis" << (o.no_images ? "" : ",images")
            << "}/\n";
  if (!writer.error().empty()) {
    std::cout << "  warning: some keyframe files could not be written: " << writer.error() << "\n";
  }
}

void RunAdaptBag(AdaptBagOptions& o) {
  // Stamps are only compared here, but parts of tf2 read the clock: wall time, no master.
  ros::Time::init();
  if (!(o.realtime_factor >= 0) || !std::isfinite(o.realtime_factor)) {
    throw InputError("--realtime-factor",
                     "must be > 0 (1 = the bag's own timing), or 0 = as "
                     "fast as possible");
  }
  if (!(o.depth_max_dt >= 0) || !std::isfinite(o.depth_max_dt)) {
    throw InputError("--depth-max-dt", "must be >= 0 seconds");
  }
  if (o.world_frame.empty()) throw InputError("--world-frame", "must not be empty");

  RunRecord r;
  // The configuration first: a typo in --set should not wait for a large bag to be indexed.
  std::string config_note;
  r.config = LoadConfig(o, &r.config_path, &config_note);
  BagFrames frames({o.bag, o.image_topic, o.camera_info_topic, o.depth_topic, o.world_frame,
                    o.camera_frame, o.depth_max_dt, o.limit});
  r.tf = frames.tf();
  r.has_depth = frames.has_depth();
  std::cerr << "adapt-bag: " << frames.Describe() << "\n"
            << "  config: " << config_note << "\n";
  // The guard's decisions are audited against the bag's depth when results do not depend on
  // timing (every frame): two extra forward passes per held-out window and check.
  if (r.has_depth && o.realtime_factor <= 0 && r.config.adaptation.enabled &&
      r.config.adaptation.guard) {
    r.config.adaptation.audit = r.audit_guard = true;
  }
  PrepareOutput(o);
  MappingPipeline pipeline(r.config);
  std::cerr << "  checkpoint " << r.config.model_path << ", device " << pipeline.device_name()
            << ", adaptation " << (r.config.adaptation.enabled ? "on" : "off") << ", "
            << (o.realtime_factor > 0
                    ? "real time x" + Fixed(o.realtime_factor, 2) + " (drop_oldest)"
                    : std::string("every frame (block)"))
            << "\n";
  auto writer = std::make_unique<KeyframeWriter>(fs::path(o.out), !o.no_images, &pipeline);
  pipeline.SetOutputCallback([w = writer.get()](const KeyframeOutput& k) { w->Push(k); });
  // Destroyed before the writer: whatever way this function ends, no callback can reach a
  // writer that is gone.
  struct StopGuard {
    MappingPipeline& pipeline;
    ~StopGuard() { pipeline.Stop(); }
  } stop_guard{pipeline};
  InstallInterruptHandler();
  // Ctrl-C must not wait for granted adaptation steps or queued keyframes (seconds each on a
  // CPU): the stop request releases a feeder blocked in AddFrame and a Flush alike, and pauses
  // the adapter, which keeps the serving weights the guard last accepted.
  InterruptWatcher watcher([&pipeline] { pipeline.RequestStop(); });
  pipeline.Start();

  r.wall_s = FeedBag(o, frames, pipeline, &r.n);
  r.interrupted = Interrupted();
  if (r.interrupted) {
    std::cerr << "adapt-bag: interrupted: adaptation paused, writing the weights, map and logs "
                 "so far\n";
  }
  r.abandoned = StopPipeline(o, pipeline, r.interrupted);
  writer->Finish();
  WriteOutputs(o, pipeline, *writer, &r);
  // The saved weights over the whole bag again, and the start weights when adaptation changed
  // them (or on request): scored against the bag's depth when it has some, and checked without
  // it, by how well each one's depth agrees across views. Weights that agree less than the
  // start weights did are not saved as adapted.pt (CheckSavedWeights).
  bool pass_interrupted = false;
  if (!r.interrupted && r.failed.empty() && r.config.adaptation.enabled && !o.no_final_pass) {
    const bool changed = r.stats.adaptation.accepted_updates > 0;
    r.final_pass =
        ScorePass(o, r, r.weights_path, "final_weights", &pass_interrupted, &r.final_consistency);
    if ((changed || o.score_initial) && !pass_interrupted) {
      r.initial_pass = ScorePass(o, r, r.config.model_path, "initial_weights", &pass_interrupted,
                                 &r.initial_consistency);
    }
    if (!pass_interrupted) {
      CheckSavedWeights(o, changed, &r);
    } else {
      r.saved_weights = {
          {"checked", false},
          {"saved", "adapted"},
          {"reason", "the scoring passes were interrupted: adapted.pt is unchecked"}};
    }
  } else if (!r.interrupted && r.failed.empty() && r.config.adaptation.enabled) {
    r.saved_weights = {{"checked", false},
                       {"saved", "adapted"},
                       {"reason", "--no-final-pass: adapted.pt is unchecked"}};
  }
  const json summary = SummaryJson(o, pipeline, *writer, r);
  Attempt(&r, r.summary_path, [&] {
    WriteFileAtomically(
        r.summary_path, [&](std::ostream& s) { s << summary.dump(2) << "\n"; }, false);
  });
  PrintSummary(o, pipeline, *writer, r, summary);

  if (!r.failed.empty()) {
    std::string what, kept;
    for (const auto& f : r.failed) what += (what.empty() ? "" : "; ") + f;
    for (const auto& w : r.written) kept += (kept.empty() ? "" : ", ") + w;
    throw InputError(o.out, "could not write " + what + (kept.empty() ? "" : "; written: " + kept) +
                                ". Free space (or choose another -o) and rerun with --force");
  }
  if (!r.stats.last_error.empty()) {
    std::cout << "  warning: a keyframe failed in the pipeline: " << r.stats.last_error << "\n";
  }
  if (r.n.fed == 0 && !r.interrupted) {
    throw InputError(o.bag, "no image could be used (" + std::to_string(r.n.without_pose) +
                                " without a pose, " + std::to_string(r.n.rejected) +
                                " rejected); see the messages above");
  }
  if (r.interrupted || pass_interrupted) {
    std::cout.flush();
    std::cerr.flush();
    // Everything is written. A worker still in flight is not joined: the process ends here.
    if (r.abandoned) std::_Exit(130);
    std::exit(130);  // the shell's code for "stopped by Ctrl-C", as amvs train
  }
}

void ListKeys() {
  MappingPipelineConfig defaults;
  std::cout << "Keys of config/default.yaml and --set (built-in defaults):\n"
            << ConfigToYamlText(MappingPipelineConfigFields(), defaults);
}

void AddAdaptBagCommand(CLI::App& parent) {
  auto o = std::make_shared<AdaptBagOptions>();
  auto list_keys = std::make_shared<bool>(false);
  CLI::App* cmd = parent.add_subcommand(
      "adapt-bag",
      "Run the mapping pipeline with online adaptation over a ROS bag: adapted "
      "weights, map, per-keyframe depth, log");
  cmd->footer(kAdaptBagFooter);
  cmd->add_option("bag", o->bag, "Bag file to read");
  cmd->add_option("-o,--out", o->out, "Output folder (created if missing)");
  cmd->add_flag("--force", o->force, "Replace the results of an earlier run in OUTDIR");
  cmd->add_option("--image-topic", o->image_topic, "Image topic")->capture_default_str();
  cmd->add_option("--camera-info-topic", o->camera_info_topic, "CameraInfo topic")
      ->capture_default_str();
  cmd->add_option("--depth-topic", o->depth_topic,
                  "Ground-truth depth topic for scoring ('' = none)")
      ->capture_default_str();
  cmd->add_option("--depth-max-dt", o->depth_max_dt,
                  "Largest stamp difference between an image and its ground truth (s)")
      ->capture_default_str();
  cmd->add_option("--world-frame", o->world_frame, "Fixed frame the poses are looked up in")
      ->capture_default_str();
  cmd->add_option("--camera-frame", o->camera_frame,
                  "Camera (optical) frame to look up (default: each image's header.frame_id)");
  cmd->add_option("--config", o->config, "Pipeline config YAML (default: config/default.yaml)");
  // One value per --set, so that `--set a=1 BAG` leaves BAG to the positional.
  cmd->add_option("--set", o->sets, "key=value over the config (repeatable: --set a=1 --set b=2)")
      ->allow_extra_args(false);
  cmd->add_option("-c,--checkpoint", o->checkpoint,
                  "Weights to start from (default: models/adaptive_mvs_default.pt)");
  cmd->add_flag("--no-adapt", o->no_adapt, "Inference and map only, weights stay as loaded");
  cmd->add_option("--device", o->device, "auto | cpu | cuda | cuda:N (default: the config's)");
  cmd->add_option("--threads", o->threads,
                  "Intra-op threads of inference and of adaptation each (0 = all cores; "
                  "default: the config's)");
  cmd->add_option("--realtime-factor", o->realtime_factor,
                  "Feed frames at X times the bag's timing, dropping what the network cannot "
                  "keep up with (0 = every frame, as fast as possible)")
      ->capture_default_str();
  cmd->add_option("--limit", o->limit, "Only the first K images (0 = all)");
  cmd->add_option("--stop-grace", o->stop_grace,
                  "Seconds the keyframe and adaptation step in flight get after Ctrl-C or "
                  "SIGTERM before what is done is written without them")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 3600.0));
  cmd->add_flag("--no-images", o->no_images, "Do not write images/");
  cmd->add_flag("--no-final-pass", o->no_final_pass,
                "Skip the second pass that scores the saved weights over the whole bag "
                "(final_weights/), and with it the check of the saved weights");
  cmd->add_flag("--score-initial", o->score_initial,
                "Also score the start weights with the same pass (initial_weights/), to "
                "compare the saved weights with them in one run");
  cmd->add_flag("--keep-adapted", o->keep_adapted,
                "Save the adapted weights as adapted.pt even when they agree less across views "
                "than the start weights (the check is still made and reported)");
  cmd->add_option("--consistency-tolerance", o->consistency_tolerance,
                  "The check of the saved weights: how much the mean disagreement of their "
                  "depth across views may rise over the start weights', and their share of "
                  "pixels within 3 % fall (relative: 0.05 = 5 %; negative demands a gain)")
      ->capture_default_str()
      ->check(CLI::Range(-0.9, 1.0));
  cmd->add_flag("--list-keys", *list_keys, "Print the config keys with their defaults and exit");
  cmd->callback([o, list_keys]() {
    if (*list_keys) return ListKeys();
    if (o->bag.empty())
      throw InputError("adapt-bag",
                       "give the bag to read (amvs adapt-bag "
                       "BAG -o OUTDIR; see --help)");
    if (o->out.empty()) throw InputError("-o", "give the output folder (-o OUTDIR)");
    RunAdaptBag(*o);
  });
}

const CommandRegistration kRegistration(91, AddAdaptBagCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
