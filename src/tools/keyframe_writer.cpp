#include "keyframe_writer.h"

#include <opencv2/core.hpp>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/visualization.h"
#include "adaptive_mvs/data/pfm.h"
#include "bag_tool_common.h"

namespace adaptive_mvs::tools {

std::string KeyframeFileId(int64_t id) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%06lld", static_cast<long long>(id));
  return buffer;
}

KeyframeWriter::KeyframeWriter(const std::filesystem::path& out, bool write_images,
                               const MappingPipeline* pipeline)
    : out_(out), write_images_(write_images), pipeline_(pipeline) {
  thread_ = std::thread([this] { Loop(); });
}

KeyframeWriter::~KeyframeWriter() { Finish(); }

void KeyframeWriter::Push(const KeyframeOutput& k) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(k);
  }
  cv_.notify_all();
}

void KeyframeWriter::Finish() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void KeyframeWriter::Loop() {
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

void KeyframeWriter::Write(const KeyframeOutput& k) {
  const std::string id = KeyframeFileId(k.keyframe_id);
  // Self-consistency needs no ground truth: each published depth against its window's. First,
  // so that a file that cannot be written leaves the score the same for every pass.
  if (k.withheld.empty() && !k.depth.empty()) {
    DepthView view;
    view.id = static_cast<int>(k.keyframe_id);
    view.depth = k.depth;
    view.camera = k.camera;
    view.T_world_cam = k.T_world_cam;
    try {
      consistency_.Add(k.keyframe_id, view, k.neighbour_ids);
    } catch (const std::exception& e) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (error_.empty()) error_ = "keyframe " + id + " (self-consistency): " + e.what();
    }
  }
  WritePfm((out_ / "depth" / (id + ".pfm")).string(), k.depth);
  WritePfm((out_ / "confidence" / (id + ".pfm")).string(), k.confidence);
  WriteImageAtomically((out_ / "depth_vis" / (id + ".png")).string(),
                       ColorizeDepth(k.depth, k.depth_min, k.depth_max));
  WriteImageAtomically((out_ / "confidence_vis" / (id + ".png")).string(),
                       ColorizeConfidence(k.confidence));
  if (write_images_) {
    WriteImageAtomically((out_ / "images" / (id + ".png")).string(), RgbFloatToBgr8(k.image));
  }
  const bool has_gt = !k.depth_gt.empty() && k.depth_gt.size() == k.depth.size();
  if (has_gt) {  // what the row's metrics compare against, for per-pixel analysis
    std::error_code ec;
    std::filesystem::create_directories(out_ / "depth_gt", ec);
    WritePfm((out_ / "depth_gt" / (id + ".pfm")).string(), k.depth_gt);
  }
  const PipelineStats stats = pipeline_->stats();
  const AdaptationStats& a = stats.adaptation;
  std::ostringstream row;
  row.precision(10);
  row << k.keyframe_id << "," << Fixed(StampSeconds(k.stamp_ns), 6) << "," << k.frame_id << ","
      << k.neighbour_ids.size() << "," << Fixed(k.inference_ms, 2) << "," << k.weights_version
      << "," << a.steps << "," << a.loss << "," << a.loss_running << "," << a.accepted_updates
      << "," << a.rejected_updates << "," << a.rollbacks << "," << a.holdout_error_serving << ","
      << a.holdout_error_candidate << "," << k.map_update.kept_pixels << "," << stats.map.voxels;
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
      << Fixed(k.parallax_deg, 3) << "," << Fixed(k.scene_depth, 3) << "," << quoted(k.withheld);
  std::lock_guard<std::mutex> lock(mutex_);
  if (has_gt && m.gt_pixels > 0) {
    all_.Add(k.depth, k.depth_gt, cv::Mat(), "keyframe " + id);
    ScoredKeyframe scored;
    scored.keyframe = k.keyframe_id;
    scored.stamp = StampSeconds(k.stamp_ns);
    scored.weights_version = k.weights_version;
    scored.metrics = m;
    scored.sums.Add(k.depth, k.depth_gt, cv::Mat(), "keyframe " + id);
    scored_.push_back(std::move(scored));
    ++with_gt_;
  }
  rows_.push_back(row.str());
  ++written_;
}

}  // namespace adaptive_mvs::tools
