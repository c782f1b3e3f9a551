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

#include "adapt_bag_report.h"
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
const char* kAdaptBagFooter = R"(Reads (topics as `amvs make-bag` writes them by default):
  --image-topic         sensor_msgs/Image (colour, mono, Bayer or yuv422; 8 or 16 bit), rectified
  --camera-info-topic   sensor_msgs/CameraInfo with the image's stamp (no distortion)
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
  adapted_rejected.pt         adapted weights whose depth does not agree better across views
                              than the start weights' (--consistency-min-gain,
                              --consistency-tolerance): adapted.pt is then a copy of the start
                              checkpoint (summary.json "saved_weights"; --keep-adapted saves
                              them as adapted.pt instead)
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
  StampNs first_stamp = -1;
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
      if (first_stamp < 0) first_stamp = frame.stamp_ns;
      const double due = StampSeconds(frame.stamp_ns - first_stamp) / o.realtime_factor;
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
      JudgeAdaptedWeights(r->initial_consistency, r->final_consistency, o.consistency_tolerance,
                          o.consistency_min_gain);
  r->saved_weights = {{"checked", true},
                      {"passed", v.keep_adapted},
                      {"start_mean_error", v.start_error},
                      {"adapted_mean_error", v.adapted_error},
                      {"change", v.change},
                      {"start_within_3", v.start_within_3},
                      {"adapted_within_3", v.adapted_within_3},
                      {"within_3_change", v.within_3_change},
                      {"tolerance", o.consistency_tolerance},
                      {"min_gain", o.consistency_min_gain},
                      {"error_limit", v.error_limit},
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

void ValidateRunOptions(const AdaptBagOptions& o) {
  if (!(o.realtime_factor >= 0) || !std::isfinite(o.realtime_factor)) {
    throw InputError("--realtime-factor",
                     "must be > 0 (1 = the bag's own timing), or 0 = as "
                     "fast as possible");
  }
  if (!(o.depth_max_dt >= 0) || !std::isfinite(o.depth_max_dt)) {
    throw InputError("--depth-max-dt", "must be >= 0 seconds");
  }
  if (o.world_frame.empty()) throw InputError("--world-frame", "must not be empty");
}

// The saved weights over the whole bag again, and the start weights when adaptation changed
// them (or on request): scored against the bag's depth when it has some, and checked without
// it, by how well each one's depth agrees across views. Weights that agree less than the start
// weights did are not saved as adapted.pt (CheckSavedWeights). Returns whether Ctrl-C cut a
// pass short.
bool RunScoringPasses(const AdaptBagOptions& o, RunRecord* rec) {
  RunRecord& r = *rec;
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
  return pass_interrupted;
}

// Failed outputs, an unusable bag and an interrupt end the run with their exit status.
void FinishRun(const AdaptBagOptions& o, const RunRecord& r, bool pass_interrupted) {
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

void RunAdaptBag(AdaptBagOptions& o) {
  // Stamps are only compared here, but parts of tf2 read the clock: wall time, no master.
  ros::Time::init();
  ValidateRunOptions(o);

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
  const bool pass_interrupted = RunScoringPasses(o, &r);
  const json summary = SummaryJson(o, pipeline, *writer, r);
  Attempt(&r, r.summary_path, [&] {
    WriteFileAtomically(
        r.summary_path, [&](std::ostream& s) { s << summary.dump(2) << "\n"; }, false);
  });
  PrintSummary(o, pipeline, *writer, r, summary);

  FinishRun(o, r, pass_interrupted);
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
                "Save the adapted weights as adapted.pt even when they fail the check (they do not "
                "agree better across views than the start weights; the check is still made "
                "and reported)");
  cmd->add_option("--consistency-min-gain", o->consistency_min_gain,
                  "The check of the saved weights: how much lower the mean disagreement of "
                  "their depth across views must be than the start weights' (relative: 0.01 = "
                  "1 %; 0: it may rise by --consistency-tolerance)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.9));
  cmd->add_option("--consistency-tolerance", o->consistency_tolerance,
                  "The check of the saved weights: how much their share of pixels within 3 % "
                  "of their neighbours may fall below the start weights' (relative: 0.05 = 5 "
                  "%; negative demands a gain), and with --consistency-min-gain 0 how much "
                  "their mean disagreement may rise")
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
