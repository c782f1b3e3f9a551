// The whole mapping node minus ROS (docs/MAPPING_PIPELINE.md): frames -> keyframe selection ->
// windows (reference + N neighbours) -> inference worker (depth, confidence, per-keyframe cloud)
// -> incremental map; in parallel, adaptation windows -> OnlineAdapter -> new weights swapped
// into inference between two forward passes. The ROS node and `amvs adapt-bag` both drive this
// one class.
//
// Threads: AddFrame is cheap and never waits for the network in the "drop_oldest" policy (the
// live node); the inference worker and the adapter's worker run on their own threads. Every
// public method is thread-safe unless it says otherwise. LibTorch stays out of this header.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/fusion/incremental_map.h"
#include "adaptive_mvs/fusion/point_cloud.h"
#include "adaptive_mvs/learn/online_adapter_config.h"
#include "adaptive_mvs/pipeline/depth_range.h"
#include "adaptive_mvs/pipeline/keyframe_selector.h"

namespace adaptive_mvs {

struct WeightSet;

struct PipelineOutputConfig {
  // The network predicts at a quarter of its input size (a half with the refinement,
  // MvsNetConfig::refine). The published grid has stride 4 / upsample_factor of the input, but
  // never coarser than the network's (OutputStride, pipeline/depth_upsampling.h): depth and
  // confidence are resampled to it, "bilinear", or "guided" (joint bilateral: edges of the
  // reference image keep depth edges sharp). 1 = the network's grid.
  std::string upsample = "bilinear";  // bilinear | guided
  int upsample_factor = 1;            // 1 | 2 | 4
  double depth_min_confidence = 0.0;  // published depth is invalid below this confidence
  double cloud_min_confidence = 0.5;  // per-keyframe cloud: points above this confidence
  void Validate() const;
};

// The fields of PipelineOutputConfig (depth_upsample*, *_min_confidence): YAML keys, flags, ROS
// parameters, and the names its Validate gives.
const std::vector<ConfigField<PipelineOutputConfig>>& PipelineOutputConfigFields();

struct MappingPipelineConfig {
  std::string model_path;       // checkpoint; empty = must be set by the caller
  std::string device = "auto";  // auto | cpu | cuda | cuda:N
  int inference_threads = 0;    // intra-op threads of the inference worker (CPU); 0 = all cores
  // Frames are scaled down (never up) to fit max_input_width x max_input_height, then cropped
  // to multiples of 32: the network's input size.
  int max_input_width = 320;
  int max_input_height = 256;
  // Depth hypotheses; 0 / empty = what the checkpoint was trained with. Their range per window:
  // depth_range (below); depth_min / depth_max, when set, fix it.
  int num_depths = 0;
  std::string depth_sampling;  // uniform_depth | inverse_depth
  double depth_min = 0;
  double depth_max = 0;
  DepthRangeConfig depth_range;
  // Keyframes waiting for inference; "drop_oldest" drops (and counts) the oldest when full,
  // "block" makes AddFrame wait (offline replay: nothing is lost).
  int inference_queue_size = 2;
  std::string queue_policy = "drop_oldest";
  bool integrate_map = true;
  // Inference through the fast network (model/fused_mvs_net.h: fused, depth-sliced cost volume
  // and oneDNN 3D kernels, rebuilt when the serving weights change); false = the reference
  // forward.
  bool fast_inference = true;
  KeyframeSelectorConfig keyframes;
  WindowConfig windows;
  OnlineAdapterConfig adaptation;
  IncrementalMapConfig map;
  PipelineOutputConfig output;

  // Throws InputError naming the field and the valid values.
  void Validate() const;
};

// Every field with its name in config/default.yaml and as a ROS parameter.
const std::vector<ConfigField<MappingPipelineConfig>>& MappingPipelineConfigFields();
// Applies a YAML mapping of field names (config/default.yaml); InputError names file and key.
// Keys in `other_keys` (the ROS node's own parameters, which share the file) are skipped.
void LoadMappingPipelineConfigYaml(const std::string& path, MappingPipelineConfig* config,
                                   const std::vector<std::string>& other_keys = {});

struct KeyframeOutput {
  int64_t keyframe_id = -1;
  StampNs stamp_ns = 0;  // the keyframe's Frame::stamp_ns
  std::string frame_id;
  cv::Mat depth;         // CV_32FC1 metres, 0 = invalid, at the output resolution
  cv::Mat confidence;    // CV_32FC1 in [0, 1], same size
  PinholeCamera camera;  // of the depth map
  cv::Mat image;         // CV_32FC3 RGB reference at the network's input size
  cv::Mat depth_gt;      // the frame's ground truth at the output resolution (nearest), if any
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  PointCloud cloud;  // camera frame, points with confidence > cloud_min_confidence
  std::vector<int64_t> neighbour_ids;
  // This window's hypotheses (increasing); depth_min / depth_max = front / back.
  std::vector<double> depth_hypotheses;
  double depth_min = 0, depth_max = 0;
  // How they were chosen: "scene" (fitted), "checkpoint", "fixed", or "checkpoint (<why the
  // scene mode could not fit>)".
  std::string depth_range_source;
  double parallax_deg = 0;  // largest triangulation angle to a neighbour at the scene depth
  double scene_depth = 0;   // the depth it was measured at
  // Non-empty: why no depth is published for this window (depth 0 and confidence 0 everywhere,
  // no cloud, not in the map); e.g. too little parallax.
  std::string withheld;
  double inference_ms = 0;
  int64_t weights_version = 0;  // serving weights that produced it
  IntegrationResult map_update;
};

struct PipelineStats {
  int64_t frames_received = 0;
  int64_t frames_rejected = 0;  // bad input (AddFrame threw)
  int64_t keyframes = 0;
  int64_t keyframes_dropped = 0;             // inference queue full (drop_oldest)
  int64_t keyframes_without_neighbours = 0;  // no usable neighbour yet: not inferred
  int64_t keyframes_withheld = 0;            // windows without enough parallax: no depth published
  std::string last_withheld;                 // why the last one was withheld
  // Windows whose hypotheses were fitted to the scene, and those that fell back to the
  // checkpoint's range in the scene mode (no history yet, or the view moved away from it).
  int64_t ranges_fitted = 0;
  int64_t ranges_wide = 0;
  double last_depth_min = 0, last_depth_max = 0;  // of the last window
  std::string last_depth_range_source;
  int64_t inferences = 0;
  double last_inference_ms = 0;
  double mean_inference_ms = 0;
  int queued = 0;  // keyframes waiting for inference
  IncrementalMapStats map;
  AdaptationStats adaptation;
  int64_t weights_version = 0;  // the inference worker's
  std::string last_error;       // the last keyframe that failed in the worker, and why
  // Pose jumps (pose_jump_max_speed): frames that started a new segment, and the last one.
  int64_t pose_jumps = 0;
  std::string last_pose_jump;
};

class MappingPipeline {
 public:
  using Config = MappingPipelineConfig;
  using OutputCallback = std::function<void(const KeyframeOutput&)>;
  using WeightsCallback = std::function<void(std::shared_ptr<const WeightSet>)>;

  // Validates the config and loads the model; throws InputError saying which file and why.
  explicit MappingPipeline(Config config);
  ~MappingPipeline();  // Stop()

  // Called on the inference worker thread for every inferred keyframe. Set before Start.
  void SetOutputCallback(OutputCallback cb);
  // Called on the adapter's thread for every weight set it publishes (tests, logging).
  void SetWeightsCallback(WeightsCallback cb);
  void Start();
  void Stop();  // joins the workers; queued keyframes are dropped
  // Asks the workers to stop after the keyframe and adaptation step in flight and pauses
  // adaptation, without waiting (safe from any thread): a feeder blocked in AddFrame and a
  // Flush return at once, queued keyframes are dropped. Stop() still joins the workers.
  void RequestStop();

  // Takes a frame. Returns true when it became a keyframe. Throws InputError for a bad frame
  // before changing any state.
  bool AddFrame(const Frame& frame);
  // Waits until every queued keyframe is inferred and every granted adaptation step taken.
  void Flush();

  IncrementalMap& map();
  void SaveMap(const std::string& path) const;      // PLY, atomically
  void SaveWeights(const std::string& path) const;  // serving weights, atomically
  void SetAdaptationEnabled(bool enabled);
  bool adaptation_enabled() const;
  void ResetAdaptation();
  // Runs the adapter's guard check now on the steps taken since the last one (none: nothing
  // happens), so that the end of a replay is judged too. Waits for a step in progress.
  void CheckAdaptationNow();
  // The guard's decisions with their ground-truth audit (adaptation.audit; scored replays).
  std::vector<GuardDecision> guard_decisions() const;
  void ClearMap();
  PipelineStats stats() const;
  const Config& config() const;
  std::string device_name() const;
  int input_width() const;  // network input size (known after the first keyframe; 0 before)
  int input_height() const;

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace adaptive_mvs
