// `amvs adapt-bag`'s keyframe outputs: depth and confidence maps (PFM and colour-mapped PNG),
// the reference image, one keyframes.csv row each, and the depth metrics against the bag's
// ground truth, written on a thread of their own so that the pipeline's inference worker never
// waits for the disk.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "adaptive_mvs/pipeline/self_consistency.h"

namespace adaptive_mvs::tools {

// A keyframe id as a file name: "000042".
std::string KeyframeFileId(int64_t id);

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
  // Writes under `out` (its depth/, confidence/, depth_vis/, confidence_vis/ and, with
  // write_images, images/ folders must exist); each row reads `pipeline`'s stats.
  KeyframeWriter(const std::filesystem::path& out, bool write_images,
                 const MappingPipeline* pipeline);
  ~KeyframeWriter();

  // Queues a keyframe (the pipeline's output callback; returns at once).
  void Push(const KeyframeOutput& k);
  // Writes what is queued, then ends the thread.
  void Finish();

  // The keyframes.csv rows written so far (Header() first), the metrics pooled over every
  // keyframe with ground truth, those keyframes in order, and the first write error.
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
  // How well the published depth agrees with itself across each window (no ground truth):
  // complete after Finish().
  const SelfConsistencyScore& self_consistency() const { return consistency_; }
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
  void Loop();
  void Write(const KeyframeOutput& k);

  const std::filesystem::path out_;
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
  SelfConsistencyScore consistency_;  // the writer thread's only
  int64_t written_ = 0;
  std::string error_;
  std::thread thread_;
};

}  // namespace adaptive_mvs::tools
