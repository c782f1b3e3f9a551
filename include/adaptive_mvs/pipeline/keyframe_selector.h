// Frames, keyframe selection and the choice of a keyframe's neighbours (its window).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <string>
#include <utility>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/stamp.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"
#include "adaptive_mvs/geometry/view_selection.h"

namespace adaptive_mvs {

// One posed camera image as it arrives.
struct Frame {
  StampNs stamp_ns = 0;  // increasing (going back once: a bag started over)
  std::string frame_id;  // the camera's frame name; passed through to the outputs
  cv::Mat image;         // CV_32FC3 RGB in [0, 1]
  PinholeCamera camera;  // at image resolution
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  cv::Mat depth_gt;  // optional CV_32FC1 metres (0 = invalid) at image resolution, for scoring

  // Throws InputError(source, ...) for a wrong image type, a camera of another size, a pose
  // that is not finite or not a rotation, or a ground truth of the wrong type / size.
  void Check(const std::string& source) const;
};

struct KeyframeSelectorConfig {
  // A frame becomes a keyframe when the camera moved at least min_translation (metres) or turned
  // at least min_rotation_deg since the last keyframe, and at least min_interval seconds passed
  // (a frame stamped before the last keyframe, time having gone back, counts as passed).
  double min_translation = 0.05;
  double min_rotation_deg = 5.0;
  double min_interval = 0.0;
  // Pose sanity: a frame whose pose moved faster than max_speed (m/s) or turned faster than
  // max_angular_speed (deg/s) since the previous frame (a relocalisation, an odometry reset, a
  // wrong frame) starts a new segment: it and the frames after it are never paired with the
  // keyframes before it (no window, no consistency test, no loss view across the jump), so the
  // map keeps what was built and mapping resumes from the new pose. Stamps closer than 10 ms
  // count as 10 ms. map_reset_on_jump: the map is cleared at a jump instead. 0 = off.
  double pose_jump_max_speed = 10.0;
  double pose_jump_max_angular_speed = 720.0;
  bool map_reset_on_jump = false;
  void Validate() const;  // throws InputError naming the field
};

// The fields of KeyframeSelectorConfig (keyframe_*): YAML keys, flags, ROS parameters, and the
// names its Validate gives.
const std::vector<ConfigField<KeyframeSelectorConfig>>& KeyframeSelectorConfigFields();

// Not thread-safe (the pipeline calls it under its own lock).
class KeyframeSelector {
 public:
  using Config = KeyframeSelectorConfig;
  explicit KeyframeSelector(Config config = {});
  // Whether `frame` is a keyframe; if so it becomes the one the next frames are compared with.
  bool Accept(const Frame& frame);
  void Reset() { has_last_ = false; }
  const Config& config() const { return config_; }

 private:
  Config config_;
  bool has_last_ = false;
  Eigen::Isometry3d last_T_world_cam_ = Eigen::Isometry3d::Identity();
  StampNs last_stamp_ = 0;
};

struct WindowConfig {
  int inference_neighbours = 4;   // N at test time (paper: 4)
  int adaptation_neighbours = 2;  // N for the self-supervised steps (paper: 2)
  // Candidate neighbours whose centre is closer to the reference than min_baseline (no parallax)
  // or further than max_baseline (little overlap) are skipped (metres).
  double min_baseline = 0.03;
  double max_baseline = 1.0;
  // Depth at which overlap is measured until the network has predicted one (then the median
  // predicted depth of the latest keyframe is used).
  double scene_depth = 2.0;
  int max_keyframes = 32;  // keyframes kept as neighbour candidates (oldest dropped first)
  // A window where half of the reference's view or more triangulates the scene depth under
  // this angle (degrees; MeasureWindowParallax: each pixel's angle with its best neighbour, 0
  // where no neighbour sees it) publishes no depth: without parallax every depth explains the
  // images alike, and the network's answer is a guess. 0 = off.
  double min_parallax_deg = 1.0;
  ViewSelectionConfig view_selection;
  void Validate() const;
};

// The fields of WindowConfig (inference_neighbours, min_baseline, ...): YAML keys, flags, ROS
// parameters, and the names its Validate gives.
const std::vector<ConfigField<WindowConfig>>& WindowConfigFields();

// A candidate neighbour: its pose and camera.
struct PosedView {
  int64_t id = -1;
  PinholeCamera camera;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};

// The best (up to) `n` neighbours of `reference` among `candidates` by PoseScore at
// `scene_depth`, skipping candidates outside the baseline limits; (index into candidates,
// score), best first. Thread-safe (pure).
std::vector<std::pair<int, double>> SelectNeighbours(const PosedView& reference,
                                                     const std::vector<PosedView>& candidates,
                                                     int n, double scene_depth,
                                                     const WindowConfig& config);

}  // namespace adaptive_mvs
