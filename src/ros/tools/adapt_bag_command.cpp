// `amvs adapt-bag`: runs the mapping pipeline (inference, online self-supervised adaptation,
// incremental map) over a recorded bag, read directly with the rosbag API (no ROS master), and
// writes the adapted weights, the map, per-keyframe depth and a log a person can plot.
#include <rosbag/bag.h>
#include <rosbag/exceptions.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2/buffer_core.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/visualization.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/mapping_node_params.h"
#include "bag_tool_common.h"
#include "commands.h"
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
  double stop_grace = 10;  // s the work in flight gets after an interrupt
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
  adapted.pt                  the serving weights at the end (load with -c / model_path)
  map.ply                     the incremental map (binary PLY, x y z rgb confidence views)
  depth/<keyframe>.pfm        depth, metres, 0 = invalid, at the output resolution
  confidence/<keyframe>.pfm   photometric confidence in [0, 1]
  depth_vis/, confidence_vis/ colour-mapped PNGs of both
  images/<keyframe>.png       the reference image at the network's input size
  keyframes.csv               one row per keyframe: stamp, inference ms, weights version,
                              adaptation steps / loss / guard decisions, metrics vs GT
  summary.json                counts, rates, adaptation figures, depth metrics over all
                              keyframes with GT (AbsRel, MAE, RMSE, delta<1.25), map size,
                              the path of every output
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

std::string Id(int64_t id) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%06lld", static_cast<long long>(id));
  return buffer;
}

// config/default.yaml beside the folders the default weights are looked for in (the source
// tree's, then the installed share folder's); empty when there is none.
std::string DefaultConfigPath(std::string* looked) {
  std::stringstream dirs(AMVS_MODEL_DIRS);
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const fs::path path = fs::path(dir).parent_path() / "config" / "default.yaml";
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

struct TopicInfo {
  std::string type;
  uint32_t messages = 0;
};

std::map<std::string, TopicInfo> BagTopics(const rosbag::Bag& bag) {
  std::map<std::string, TopicInfo> topics;
  rosbag::View all(bag);
  for (const rosbag::ConnectionInfo* c : all.getConnections()) topics[c->topic].type = c->datatype;
  for (auto& [topic, info] : topics) {
    info.messages = rosbag::View(bag, rosbag::TopicQuery(topic)).size();
  }
  return topics;
}

std::string TopicsOfType(const std::map<std::string, TopicInfo>& topics, const std::string& type) {
  std::string list;
  for (const auto& [topic, info] : topics) {
    if (info.type == type) list += (list.empty() ? "" : ", ") + topic;
  }
  return list.empty() ? "none" : list;
}

void RequireTopic(const std::map<std::string, TopicInfo>& topics, const std::string& bag,
                  const std::string& topic, const std::string& type, const std::string& flag) {
  const auto it = topics.find(topic);
  if (it == topics.end() || it->second.messages == 0) {
    throw InputError(bag, "has no messages on " + topic + " (" + flag + "); its " + type +
                              " topics: " + TopicsOfType(topics, type) + ". Give " + flag +
                              " TOPIC");
  }
  if (it->second.type != type) {
    throw InputError(bag,
                     topic + " holds " + it->second.type + ", not " + type + " (" + flag + ")");
  }
}

struct TfSummary {
  size_t dynamic = 0, statics = 0;
  std::set<std::string> frames;
  size_t invalid = 0;         // NaN / Inf values or a non-unit quaternion: left out
  std::string first_invalid;  // which, and why
};

// Why a transform cannot be a pose (empty if it can).
std::string InvalidTransformReason(const geometry_msgs::TransformStamped& t) {
  const auto& p = t.transform.translation;
  const auto& q = t.transform.rotation;
  if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))) {
    return "translation is not finite";
  }
  if (!(std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z) && std::isfinite(q.w))) {
    return "rotation quaternion is not finite";
  }
  const double norm = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
  if (std::abs(norm - 1) > 1e-3) {
    return "rotation quaternion has norm " + Fixed(norm, 4) + ", not 1";
  }
  return "";
}

// Every transform of the bag, so that an image's pose can be interpolated from transforms
// recorded after it as well.
TfSummary LoadTransforms(const rosbag::Bag& bag, tf2::BufferCore* buffer) {
  TfSummary s;
  rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{"/tf", "/tf_static"}));
  for (const rosbag::MessageInstance& m : view) {
    const auto tf = m.instantiate<tf2_msgs::TFMessage>();
    if (!tf) continue;
    const bool is_static = m.getTopic() == "/tf_static";
    for (const auto& t : tf->transforms) {
      const std::string why = InvalidTransformReason(t);
      if (!why.empty()) {
        if (s.invalid++ == 0) {
          s.first_invalid = t.header.frame_id + " <- " + t.child_frame_id + " at " +
                            Fixed(t.header.stamp.toSec(), 6) + " s on " + m.getTopic() + ": " +
                            why;
        }
        continue;
      }
      // setTransform prints (through console_bridge) and refuses bad ones; we only count.
      if (buffer->setTransform(t, "bag", is_static)) {
        ++(is_static ? s.statics : s.dynamic);
        s.frames.insert(t.header.frame_id);
        s.frames.insert(t.child_frame_id);
      }
    }
  }
  return s;
}

// One keyframe that has ground truth, scored with the weights it was inferred with: the
// pipeline adds a keyframe's windows to the adapter only after its inference, so no keyframe is
// scored by weights adapted on it (prequential scoring).
struct ScoredKeyframe {
  int64_t keyframe = 0;
  double stamp = 0;
  int64_t weights_version = 0;
  DepthMetricsAccumulator sums;  // this keyframe's pixels, pooled into halves at the end
  DepthMetrics metrics;
};

// Keyframes pass from the inference worker's callback to this thread, which writes their files
// and log rows: the callback returns at once, and pipeline.stats() is read off the worker.
class KeyframeWriter {
 public:
  KeyframeWriter(const fs::path& out, bool write_images, const MappingPipeline* pipeline)
      : out_(out), write_images_(write_images), pipeline_(pipeline) {
    thread_ = std::thread([this] { Loop(); });
  }
  ~KeyframeWriter() { Finish(); }

  void Push(const KeyframeOutput& k) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      queue_.push_back(k);
    }
    cv_.notify_all();
  }
  // Writes what is queued, then ends the thread.
  void Finish() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

  std::vector<std::string> rows() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return rows_;
  }
  DepthMetrics metrics() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return all_.Result();
  }
  std::vector<ScoredKeyframe> scored() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return scored_;
  }
  int64_t keyframes_with_gt() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return with_gt_;
  }
  int64_t written() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return written_;
  }
  std::string error() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return error_;
  }

  static std::string Header() {
    return "keyframe,stamp,frame_id,neighbours,inference_ms,weights_version,adaptation_steps,"
           "loss,loss_running,accepted,rejected,rollbacks,holdout_error_serving,"
           "holdout_error_candidate,map_kept_pixels,map_voxels,gt_pixels,coverage,abs_rel,mae,"
           "rmse,delta_125,depth_min,depth_max,depth_range,parallax_deg,scene_depth,withheld";
  }

 private:
  void Loop() {
    while (true) {
      KeyframeOutput k;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return done_ || !queue_.empty(); });
        if (queue_.empty()) return;
        k = std::move(queue_.front());
        queue_.pop_front();
      }
      try {
        Write(k);
      } catch (const std::exception& e) {
        // One unwritable keyframe must not end the run; the summary reports the first error.
        std::lock_guard<std::mutex> lock(mutex_);
        if (error_.empty()) error_ = e.what();
      }
    }
  }

  void Write(const KeyframeOutput& k) {
    const std::string id = Id(k.keyframe_id);
    WritePfm((out_ / "depth" / (id + ".pfm")).string(), k.depth);
    WritePfm((out_ / "confidence" / (id + ".pfm")).string(), k.confidence);
    WriteImageAtomically((out_ / "depth_vis" / (id + ".png")).string(),
                         ColorizeDepth(k.depth, k.depth_min, k.depth_max));
    WriteImageAtomically((out_ / "confidence_vis" / (id + ".png")).string(),
                         ColorizeConfidence(k.confidence));
    if (write_images_) {
      WriteImageAtomically((out_ / "images" / (id + ".png")).string(), RgbFloatToBgr8(k.image));
    }
    const PipelineStats stats = pipeline_->stats();
    const AdaptationStats& a = stats.adaptation;
    std::ostringstream row;
    row.precision(10);
    row << k.keyframe_id << "," << Fixed(k.stamp, 6) << "," << k.frame_id << ","
        << k.neighbour_ids.size() << "," << Fixed(k.inference_ms, 2) << "," << k.weights_version
        << "," << a.steps << "," << a.loss << "," << a.loss_running << "," << a.accepted_updates
        << "," << a.rejected_updates << "," << a.rollbacks << "," << a.holdout_error_serving << ","
        << a.holdout_error_candidate << "," << k.map_update.kept_pixels << "," << stats.map.voxels;
    const bool has_gt = !k.depth_gt.empty() && k.depth_gt.size() == k.depth.size();
    DepthMetrics m;
    if (has_gt) m = ComputeDepthMetrics(k.depth, k.depth_gt);
    if (has_gt && m.gt_pixels > 0 && m.pixels > 0) {
      row << "," << m.gt_pixels << "," << m.coverage << "," << m.abs_rel << "," << m.mae << ","
          << m.rmse << "," << m.delta_125;
    } else if (has_gt && m.gt_pixels > 0) {  // nothing published (withheld): no error to score
      row << "," << m.gt_pixels << ",0,,,,";
    } else {
      row << ",,,,,,";
    }
    // The window's hypotheses, how they were chosen, and its parallax (text fields quoted: the
    // reasons hold commas).
    auto quoted = [](std::string t) {
      for (size_t i = 0; (i = t.find('"', i)) != std::string::npos; i += 2) t.insert(i, "\"");
      return "\"" + t + "\"";
    };
    row << "," << k.depth_min << "," << k.depth_max << "," << quoted(k.depth_range_source) << ","
        << Fixed(k.parallax_deg, 3) << "," << Fixed(k.scene_depth, 3) << ","
        << quoted(k.withheld);
    std::lock_guard<std::mutex> lock(mutex_);
    if (has_gt && m.gt_pixels > 0) {
      all_.Add(k.depth, k.depth_gt, cv::Mat(), "keyframe " + id);
      ScoredKeyframe scored;
      scored.keyframe = k.keyframe_id;
      scored.stamp = k.stamp;
      scored.weights_version = k.weights_version;
      scored.metrics = m;
      scored.sums.Add(k.depth, k.depth_gt, cv::Mat(), "keyframe " + id);
      scored_.push_back(std::move(scored));
      ++with_gt_;
    }
    rows_.push_back(row.str());
    ++written_;
  }

  const fs::path out_;
  const bool write_images_;
  const MappingPipeline* pipeline_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<KeyframeOutput> queue_;
  bool done_ = false;
  std::vector<std::string> rows_;
  DepthMetricsAccumulator all_;
  std::vector<ScoredKeyframe> scored_;
  int64_t with_gt_ = 0;
  int64_t written_ = 0;
  std::string error_;
  std::thread thread_;
};

// Ground-truth depth messages in stamp order, matched to images as they come: the bag is read
// once, and only the depth maps near the current image are held.
class DepthMatcher {
 public:
  DepthMatcher(const rosbag::Bag& bag, const std::string& topic, double max_dt)
      : view_(bag, rosbag::TopicQuery(topic)), it_(view_.begin()), max_dt_(max_dt) {}

  sensor_msgs::Image::ConstPtr Match(double stamp) {
    while (it_ != view_.end() && (pending_.empty() || Stamp(pending_.back()) <= stamp + max_dt_)) {
      if (auto m = it_->instantiate<sensor_msgs::Image>()) pending_.push_back(m);
      ++it_;
    }
    while (!pending_.empty() && Stamp(pending_.front()) < stamp - max_dt_) pending_.pop_front();
    sensor_msgs::Image::ConstPtr best;
    double best_dt = max_dt_;
    for (const auto& m : pending_) {
      const double dt = std::abs(Stamp(m) - stamp);
      if (dt <= best_dt) {
        best = m;
        best_dt = dt;
      }
    }
    return best;
  }

 private:
  static double Stamp(const sensor_msgs::Image::ConstPtr& m) { return m->header.stamp.toSec(); }
  rosbag::View view_;
  rosbag::View::iterator it_;
  double max_dt_;
  std::deque<sensor_msgs::Image::ConstPtr> pending_;
};

// Runs `on_interrupt` once, on its own thread, when Ctrl-C arrives while it exists.
class InterruptWatcher {
 public:
  explicit InterruptWatcher(std::function<void()> on_interrupt)
      : thread_([this, f = std::move(on_interrupt)] {
          while (!done_) {
            if (Interrupted()) {
              f();
              return;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
          }
        }) {}
  ~InterruptWatcher() {
    done_ = true;
    thread_.join();
  }

 private:
  std::atomic<bool> done_{false};
  std::thread thread_;
};

struct FeedCounts {
  int64_t images = 0;  // in the bag (up to --limit)
  int64_t read = 0;
  int64_t fed = 0;
  int64_t keyframes = 0;
  int64_t without_pose = 0;
  int64_t rejected = 0;  // bad image / camera_info / depth, or refused by the pipeline
  int64_t with_gt = 0;
  int64_t gt_unmatched = 0;
  std::string first_without_pose, first_rejected;
};

// Errors over no pixel (every window withheld) are no score: null, not a perfect 0.
json MetricsJson(const DepthMetrics& m, int64_t keyframes) {
  auto v = [&](double x) { return m.pixels > 0 ? json(x) : json(nullptr); };
  return {{"keyframes", keyframes},      {"gt_pixels", m.gt_pixels},  {"pixels", m.pixels},
          {"coverage", m.coverage},      {"abs_rel", v(m.abs_rel)},   {"mae", v(m.mae)},
          {"rmse", v(m.rmse)},           {"sq_rel", v(m.sq_rel)},     {"log_rmse", v(m.log_rmse)},
          {"delta_105", v(m.delta_105)}, {"delta_110", v(m.delta_110)},
          {"delta_125", v(m.delta_125)}};
}

// The guard's audited decisions: counts by outcome and every decision (summary.json).
json GuardAuditJson(const std::vector<GuardDecision>& decisions) {
  int64_t counts[2][2] = {{0, 0}, {0, 0}};  // [accepted][candidate better]
  json list = json::array();
  for (const GuardDecision& d : decisions) {
    const bool better = d.abs_rel_candidate < d.abs_rel_serving;
    ++counts[d.accepted][better];
    list.push_back({{"step", d.step},
                    {"accepted", d.accepted},
                    {"photometric_serving", d.photometric_serving},
                    {"photometric_candidate", d.photometric_candidate},
                    {"abs_rel_serving", d.abs_rel_serving},
                    {"abs_rel_candidate", d.abs_rel_candidate},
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
  for (const GuardDecision& d : decisions) gt_lower += d.photometric_ground_truth < d.photometric_serving;
  return {{"decisions", static_cast<int64_t>(decisions.size())},
          {"accepted_better", counts[1][1]},
          {"accepted_worse", counts[1][0]},
          {"rejected_better", counts[0][1]},
          {"rejected_worse", counts[0][0]},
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
  for (const char* file : {"summary.json", "adapted.pt", "map.ply", "keyframes.csv"}) {
    fs::remove(out / file, ec);
  }
  for (const char* sub : {"depth", "confidence", "depth_vis", "confidence_vis", "images"}) {
    if (fs::is_directory(out / sub, ec)) {
      for (const auto& e : fs::directory_iterator(out / sub, ec)) {
        if (e.is_regular_file(ec)) fs::remove(e.path(), ec);
      }
    }
  }
  for (const char* sub : {"depth", "confidence", "depth_vis", "confidence_vis", "images"}) {
    if (o.no_images && std::string(sub) == "images") continue;
    CreateDirectories((out / sub).string());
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

  // The configuration first: a typo in --set should not wait for a large bag to be indexed.
  MappingPipelineConfig config;
  std::string config_path = o.config;
  std::string config_note;
  if (config_path.empty()) {
    std::string looked;
    config_path = DefaultConfigPath(&looked);
    if (config_path.empty()) {
      config_note = "built-in defaults (no config/default.yaml at:" + looked + ")";
    }
  } else if (!fs::is_regular_file(config_path)) {
    throw InputError(config_path, "--config file does not exist");
  }
  if (!config_path.empty()) {
    LoadMappingPipelineConfigYaml(config_path, &config, adaptive_mvs_ros::NodeParameterNames());
    config_note = config_path;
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
  // The guard's decisions are audited against the bag's depth when results do not depend on
  // timing (every frame): two extra forward passes per held-out window and check.
  bool audit_guard = false;

  // The bag.
  if (!fs::is_regular_file(o.bag)) {
    throw InputError(o.bag, "bag file does not exist");
  }
  rosbag::Bag bag;
  try {
    bag.open(o.bag, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw InputError(o.bag, std::string("is not a readable ROS bag (") + e.what() +
                                "); `rosbag reindex` repairs one whose recording was cut off");
  }
  const auto topics = BagTopics(bag);
  RequireTopic(topics, o.bag, o.image_topic, "sensor_msgs/Image", "--image-topic");
  RequireTopic(topics, o.bag, o.camera_info_topic, "sensor_msgs/CameraInfo", "--camera-info-topic");
  const bool has_depth = !o.depth_topic.empty() && topics.count(o.depth_topic) &&
                         topics.at(o.depth_topic).type == "sensor_msgs/Image" &&
                         topics.at(o.depth_topic).messages > 0;

  rosbag::View whole(bag);
  const double bag_seconds = (whole.getEndTime() - whole.getBeginTime()).toSec();
  // Keep every transform: lookups go back to the first image, long after later ones arrived.
  tf2::BufferCore buffer(ros::Duration(bag_seconds + 60.0));
  const TfSummary tf = LoadTransforms(bag, &buffer);
  if (tf.invalid > 0) {
    std::cerr << "adapt-bag: " << tf.invalid << " transform(s) of the bag left out as invalid; "
              << "first: " << tf.first_invalid << "\n";
  }
  if (tf.dynamic + tf.statics == 0) {
    if (tf.invalid > 0) {
      throw InputError(o.bag, "every transform on /tf and /tf_static is invalid (" +
                                  std::to_string(tf.invalid) + "; first: " + tf.first_invalid +
                                  "): fix the poses the bag was recorded with");
    }
    throw InputError(o.bag,
                     "has no transforms on /tf or /tf_static: adapt-bag takes each "
                     "image's pose from tf (record /tf and /tf_static with the images, or "
                     "write the bag with `amvs make-bag`)");
  }
  std::string tf_frames;
  for (const std::string& f : tf.frames) tf_frames += (tf_frames.empty() ? "" : ", ") + f;
  for (const auto& [frame, flag] : {std::make_pair(o.world_frame, "--world-frame"),
                                    std::make_pair(o.camera_frame, "--camera-frame")}) {
    if (!frame.empty() && !tf.frames.count(frame)) {
      throw InputError(
          flag, "'" + frame + "' is not a frame of the bag's tf (its frames: " + tf_frames + ")");
    }
  }
  std::map<ros::Time, sensor_msgs::CameraInfo::ConstPtr> infos;
  for (const rosbag::MessageInstance& m :
       rosbag::View(bag, rosbag::TopicQuery(o.camera_info_topic))) {
    if (auto info = m.instantiate<sensor_msgs::CameraInfo>()) infos[info->header.stamp] = info;
  }
  std::cerr << "adapt-bag: " << o.bag << ": " << Fixed(bag_seconds, 1) << " s, "
            << topics.at(o.image_topic).messages << " images on " << o.image_topic << ", "
            << infos.size() << " camera_info, " << tf.dynamic << " + " << tf.statics
            << " static transforms (" << tf.frames.size()
            << " frames), ground truth: " << (has_depth ? o.depth_topic : std::string("none"))
            << "\n"
            << "  config: " << config_note << "\n";
  if (!o.depth_topic.empty() && !has_depth && o.depth_topic != kDefaultDepthTopic) {
    std::cerr << "  note: no sensor_msgs/Image on --depth-topic " << o.depth_topic
              << ": no depth metrics (depth topics here: "
              << TopicsOfType(topics, "sensor_msgs/Image") << ")\n";
  }

  if (has_depth && o.realtime_factor <= 0 && config.adaptation.enabled &&
      config.adaptation.guard) {
    config.adaptation.audit = audit_guard = true;
  }
  PrepareOutput(o);
  const fs::path out(o.out);
  MappingPipeline pipeline(config);
  std::cerr << "  checkpoint " << config.model_path << ", device " << pipeline.device_name()
            << ", adaptation " << (config.adaptation.enabled ? "on" : "off") << ", "
            << (o.realtime_factor > 0
                    ? "real time x" + Fixed(o.realtime_factor, 2) + " (drop_oldest)"
                    : std::string("every frame (block)"))
            << "\n";
  auto writer = std::make_unique<KeyframeWriter>(out, !o.no_images, &pipeline);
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

  FeedCounts n;
  rosbag::View images(bag, rosbag::TopicQuery(o.image_topic));
  n.images = o.limit > 0 ? std::min<int64_t>(o.limit, images.size()) : images.size();
  std::unique_ptr<DepthMatcher> depth;
  if (has_depth) depth = std::make_unique<DepthMatcher>(bag, o.depth_topic, o.depth_max_dt);
  ProgressLine progress;
  const auto t0 = std::chrono::steady_clock::now();
  double first_stamp = -1;
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  auto progress_text = [&] {
    const PipelineStats s = pipeline.stats();
    const double t = elapsed();
    const double rate = n.read / std::max(t, 1e-9);
    return "adapt-bag: frame " + std::to_string(n.read) + "/" + std::to_string(n.images) +
           ", keyframes " + std::to_string(s.keyframes) + " (" + std::to_string(s.inferences) +
           " inferred), steps " + std::to_string(s.adaptation.steps) + ", " + Fixed(rate, 2) +
           " frames/s, ETA " + HumanSeconds((n.images - n.read) / std::max(rate, 1e-9));
  };
  for (const rosbag::MessageInstance& m : images) {
    if (Interrupted() || (o.limit > 0 && n.read >= static_cast<int64_t>(o.limit))) break;
    const auto msg = m.instantiate<sensor_msgs::Image>();
    if (!msg) continue;
    ++n.read;
    const ros::Time stamp = msg->header.stamp.isZero() ? m.getTime() : msg->header.stamp;
    const std::string frame_id = o.camera_frame.empty() ? msg->header.frame_id : o.camera_frame;
    try {
      if (frame_id.empty()) {
        throw InputError("image at " + Fixed(stamp.toSec(), 6),
                         "has an empty header.frame_id; give --camera-frame");
      }
      Eigen::Isometry3d T_world_cam;
      try {
        T_world_cam = adaptive_mvs_ros::TransformToIsometry(
            buffer.lookupTransform(o.world_frame, frame_id, stamp).transform);
      } catch (const tf2::TransformException& e) {
        ++n.without_pose;
        if (n.first_without_pose.empty()) {
          n.first_without_pose = "image at " + Fixed(stamp.toSec(), 6) + " s: no transform " +
                                 o.world_frame + " <- " + frame_id + ": " + e.what() +
                                 " (tf frames in the bag: " + tf_frames + ")";
          if (tf.invalid > 0) {
            n.first_without_pose += "; " + std::to_string(tf.invalid) +
                                    " invalid transform(s) were left out, first: " +
                                    tf.first_invalid;
          }
        }
        continue;
      }
      auto info = infos.lower_bound(stamp);  // the camera_info nearest in time
      if (info == infos.end() ||
          (info != infos.begin() &&
           (stamp - std::prev(info)->first).toSec() < (info->first - stamp).toSec())) {
        info = std::prev(info);
      }
      Frame frame = adaptive_mvs_ros::MessagesToFrame(*msg, *info->second, frame_id,
                                                      stamp.toSec(), T_world_cam);
      if (depth) {
        if (const auto d = depth->Match(frame.stamp)) {
          cv::Mat gt = adaptive_mvs_ros::ImageMsgToDepth(*d);
          if (gt.size() != frame.image.size()) gt = ResampleDepthNearest(gt, frame.image.size());
          frame.depth_gt = gt;
          ++n.with_gt;
        } else {
          ++n.gt_unmatched;
        }
      }
      if (o.realtime_factor > 0) {
        // Frames arrive as they were recorded (scaled), whether or not the network keeps up.
        if (first_stamp < 0) first_stamp = frame.stamp;
        const double due = (frame.stamp - first_stamp) / o.realtime_factor;
        while (!Interrupted() && elapsed() < due) {
          std::this_thread::sleep_for(
              std::chrono::duration<double>(std::min(0.05, std::max(0.0, due - elapsed()))));
        }
      }
      if (pipeline.AddFrame(frame)) ++n.keyframes;
      ++n.fed;
    } catch (const InputError& e) {
      ++n.rejected;
      if (n.first_rejected.empty()) n.first_rejected = e.what();
    }
    progress.Update(progress_text());
  }
  if (Interrupted()) {
    progress.Update(progress_text(), true);
    progress.Finish();
  } else {
    progress.Update(progress_text() + ", finishing the queued work", true);
    pipeline.Flush();
    // The last steps since the guard's previous check are judged too, so they can reach
    // adapted.pt.
    pipeline.CheckAdaptationNow();
    progress.Update(progress_text(), true);
    progress.Finish();
  }
  const bool interrupted = Interrupted();
  if (interrupted) {
    std::cerr << "adapt-bag: interrupted: adaptation paused, writing the weights, map and logs "
                 "so far\n";
  }
  const double wall_s = elapsed();

  // Stopped first: the keyframe in flight is finished, fused into the map and logged, so the
  // files and the figures below describe the same state. After an interrupt it gets
  // --stop-grace seconds (a window at the largest sizes takes minutes on a CPU): past them, or
  // at a second interrupt, what is done is written without it and the process ends without
  // joining the workers.
  bool abandoned = false;
  if (!interrupted) {
    pipeline.Stop();
  } else {
    auto stopped = std::make_shared<std::atomic<bool>>(false);
    std::thread stopper([&pipeline, stopped] {
      pipeline.Stop();
      *stopped = true;
    });
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration<double>(std::max(0.0, o.stop_grace));
    while (!*stopped && InterruptCount() < 2 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (*stopped) {
      stopper.join();
    } else {
      abandoned = true;
      stopper.detach();
      std::cerr << "adapt-bag: the work in flight did not finish "
                << (InterruptCount() >= 2 ? std::string("before the second interrupt")
                                          : "within --stop-grace " + Fixed(o.stop_grace, 1) +
                                                " s")
                << "; writing what is done without it\n";
    }
  }
  writer->Finish();
  const std::string weights_path = (out / "adapted.pt").string();
  const std::string map_path = (out / "map.ply").string();
  // Each output is tried even when an earlier one fails (a full disk): what fits is kept, and
  // the error at the end names what was not written.
  std::vector<std::string> failed, written;
  auto attempt = [&](const std::string& path, const std::function<void()>& write) {
    try {
      write();
      written.push_back(path);
    } catch (const std::exception& e) {
      failed.push_back(path + " (" + e.what() + ")");
      std::cerr << "adapt-bag: could not write " << path << ": " << e.what() << "\n";
    }
  };
  const std::string csv_path = (out / "keyframes.csv").string();
  const std::vector<std::string> rows = writer->rows();
  attempt(csv_path, [&] {
    WriteFileAtomically(
        csv_path,
        [&](std::ostream& s) {
          s << KeyframeWriter::Header() << "\n";
          for (const std::string& r : rows) s << r << "\n";
        },
        false);
  });
  attempt(map_path, [&] { pipeline.SaveMap(map_path); });
  attempt(weights_path, [&] { pipeline.SaveWeights(weights_path); });
  const PipelineStats stats = pipeline.stats();

  const AdaptationStats& a = stats.adaptation;
  const DepthMetrics metrics = writer->metrics();
  const int64_t gt_keyframes = writer->keyframes_with_gt();
  const int64_t map_points = PlyVertexCount(map_path);
  json summary = {
      {"bag", o.bag},
      {"config", config_path},
      {"checkpoint", config.model_path},
      {"device", pipeline.device_name()},
      {"input_size", {pipeline.input_width(), pipeline.input_height()}},
      {"queue_policy", config.queue_policy},
      {"realtime_factor", o.realtime_factor},
      {"interrupted", interrupted},
      {"in_flight_abandoned", abandoned},
      {"wall_seconds", wall_s},
      {"frames",
       {{"images", n.images},
        {"read", n.read},
        {"fed", n.fed},
        {"without_pose", n.without_pose},
        {"rejected", n.rejected},
        {"with_gt", n.with_gt},
        {"frames_per_second", n.read / std::max(wall_s, 1e-9)}}},
      {"keyframes",
       {{"selected", stats.keyframes},
        {"inferred", stats.inferences},
        {"dropped", stats.keyframes_dropped},
        {"without_neighbours", stats.keyframes_without_neighbours},
        {"withheld", stats.keyframes_withheld},
        {"last_withheld", stats.last_withheld},
        {"ranges_fitted", stats.ranges_fitted},
        {"ranges_wide", stats.ranges_wide},
        {"written", writer->written()},
        {"per_second", stats.inferences / std::max(wall_s, 1e-9)},
        {"mean_inference_ms", stats.mean_inference_ms}}},
      {"adaptation",
       {{"enabled", config.adaptation.enabled},
        {"state", a.state},
        {"budget", config.adaptation.budget},
        {"window_size", {a.window_width, a.window_height}},
        {"steps", a.steps},
        {"steps_per_second", a.steps / std::max(wall_s, 1e-9)},
        {"accepted_updates", a.accepted_updates},
        {"rejected_updates", a.rejected_updates},
        {"rollbacks", a.rollbacks},
        {"dropped_steps", a.dropped_steps},
        {"loss", a.loss},
        {"loss_running", a.loss_running},
        {"holdout_error_serving", a.holdout_error_serving},
        {"holdout_error_candidate", a.holdout_error_candidate},
        {"mean_step_ms", a.mean_step_ms},
        {"weights_version", a.weights_version},
        {"skipped_windows", a.skipped_windows},
        {"last_event", a.last_event}}},
      {"depth_metrics", gt_keyframes > 0 ? MetricsJson(metrics, gt_keyframes) : json(nullptr)},
      {"prequential", gt_keyframes > 0 ? PrequentialJson(writer->scored()) : json(nullptr)},
      {"map",
       {{"points", map_points},
        {"voxels", stats.map.voxels},
        {"keyframes", stats.map.keyframes},
        {"points_integrated", stats.map.points_integrated}}},
      {"outputs",
       {{"weights", weights_path},
        {"map", map_path},
        {"keyframes_csv", csv_path},
        {"summary", (out / "summary.json").string()},
        {"depth", (out / "depth").string()},
        {"confidence", (out / "confidence").string()},
        {"depth_vis", (out / "depth_vis").string()},
        {"confidence_vis", (out / "confidence_vis").string()},
        {"images", o.no_images ? json(nullptr) : json((out / "images").string())}}}};
  if (audit_guard) summary["guard_audit"] = GuardAuditJson(pipeline.guard_decisions());
  if (!n.first_without_pose.empty()) summary["frames"]["first_without_pose"] = n.first_without_pose;
  if (tf.invalid > 0) {
    summary["frames"]["invalid_transforms"] = tf.invalid;
    summary["frames"]["first_invalid_transform"] = tf.first_invalid;
  }
  if (!n.first_rejected.empty()) summary["frames"]["first_rejected"] = n.first_rejected;
  if (!writer->error().empty()) summary["write_error"] = writer->error();
  if (!stats.last_error.empty()) summary["keyframes"]["last_error"] = stats.last_error;
  if (!failed.empty()) summary["not_written"] = failed;
  attempt((out / "summary.json").string(), [&] {
    WriteFileAtomically((out / "summary.json").string(),
                        [&](std::ostream& s) { s << summary.dump(2) << "\n"; }, false);
  });

  std::cout << "amvs adapt-bag summary" << (interrupted ? " (interrupted)" : "") << "\n"
            << "  frames: " << n.read << " of " << n.images << " read, " << n.fed << " fed";
  if (n.without_pose > 0) std::cout << ", " << n.without_pose << " skipped without a pose";
  if (n.rejected > 0) std::cout << ", " << n.rejected << " rejected";
  std::cout << " in " << Fixed(wall_s, 1) << " s (" << Fixed(n.read / std::max(wall_s, 1e-9), 2)
            << " frames/s)\n";
  if (!n.first_without_pose.empty()) {
    std::cout << "    first without a pose: " << n.first_without_pose << "\n"
              << (tf.invalid > 0
                      ? "    (the bag's tf holds invalid transforms: NaN values or non-unit "
                        "quaternions; fix the poses it was recorded with)\n"
                      : "    (check --world-frame and the image frame_id, or that /tf covers "
                        "the image stamps)\n");
  }
  if (!n.first_rejected.empty()) std::cout << "    first rejected: " << n.first_rejected << "\n";
  std::cout << "  keyframes: " << stats.keyframes << " selected, " << stats.inferences
            << " inferred (" << Fixed(stats.inferences / std::max(wall_s, 1e-9), 2)
            << " per second), " << stats.keyframes_without_neighbours << " without neighbours, "
            << stats.keyframes_withheld << " withheld (no parallax), " << stats.keyframes_dropped
            << " dropped; mean inference "
            << Fixed(stats.mean_inference_ms, 1) << " ms at " << pipeline.input_width() << "x"
            << pipeline.input_height() << " on " << pipeline.device_name() << "\n"
            << "  depth hypotheses: "
            << (config.depth_min > 0 && config.depth_max > 0 ? "fixed"
                                                              : config.depth_range.mode);
  if (stats.ranges_fitted + stats.ranges_wide > 0) {
    std::cout << ", " << stats.ranges_fitted << " windows fitted to the scene, "
              << stats.ranges_wide << " over the checkpoint's range";
  }
  if (!stats.last_withheld.empty()) std::cout << "; last withheld: " << stats.last_withheld;
  std::cout << "\n"
            << "  adaptation: " << (config.adaptation.enabled ? a.state : std::string("off"))
            << ", " << a.steps << " steps (" << Fixed(a.mean_step_ms, 0) << " ms each), "
            << a.accepted_updates << " accepted, " << a.rejected_updates << " rejected, "
            << a.rollbacks << " rollbacks, loss " << a.loss << " (running " << a.loss_running
            << "), weights version " << a.weights_version << "\n";
  if (audit_guard) {
    const json& g = summary["guard_audit"];
    std::cout << "  guard audit (held-out windows vs ground truth): " << g["decisions"].get<int64_t>()
              << " decisions; accepted " << g["accepted_better"].get<int64_t>() << " better + "
              << g["accepted_worse"].get<int64_t>() << " worse, rejected "
              << g["rejected_worse"].get<int64_t>() << " worse + "
              << g["rejected_better"].get<int64_t>() << " better; the ground truth's error "
              << "is lower than the served depth's at " << g["ground_truth_scores_lower"].get<int64_t>()
              << " of them\n";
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
  } else if (has_depth && n.with_gt == 0) {
    std::cout << "  depth vs ground truth: no frame had matching ground truth (" << n.gt_unmatched
              << " frames without a depth message within --depth-max-dt " << o.depth_max_dt
              << " s)\n";
  } else if (has_depth) {
    std::cout << "  depth vs ground truth: none scored (" << n.with_gt
              << " frames had ground truth, but no keyframe with it was inferred)\n";
  }
  std::cout << "  map: " << map_points << " points (" << stats.map.voxels << " voxels)\n"
            << "  wrote " << weights_path << ", " << map_path << ", " << csv_path << ", "
            << (out / "summary.json").string() << " and " << writer->written()
            << " keyframe(s) under " << o.out << "/{depth,confidence,depth_vis,confidence_vis"
            << (o.no_images ? "" : ",images") << "}/\n";
  if (!writer->error().empty()) {
    std::cout << "  warning: some keyframe files could not be written: " << writer->error() << "\n";
  }
  if (!failed.empty()) {
    std::string what, kept;
    for (const auto& f : failed) what += (what.empty() ? "" : "; ") + f;
    for (const auto& w : written) kept += (kept.empty() ? "" : ", ") + w;
    throw InputError(o.out, "could not write " + what + (kept.empty() ? "" : "; written: " + kept) +
                                ". Free space (or choose another -o) and rerun with --force");
  }
  if (!stats.last_error.empty()) {
    std::cout << "  warning: a keyframe failed in the pipeline: " << stats.last_error << "\n";
  }
  if (n.fed == 0 && !interrupted) {
    throw InputError(o.bag, "no image could be used (" + std::to_string(n.without_pose) +
                                " without a pose, " + std::to_string(n.rejected) +
                                " rejected); see the messages above");
  }
  if (interrupted) {
    std::cout.flush();
    std::cerr.flush();
    // Everything is written. A worker still in flight is not joined: the process ends here.
    if (abandoned) std::_Exit(130);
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
