// Parameters of the mapping node. The pipeline's own settings come from the field table of
// MappingPipelineConfig (MappingPipelineConfigFields()); the node adds the few that only make
// sense with ROS (frames, pose source, publishing, services). config/default.yaml holds both
// kinds, so tools that read that file as a pipeline config skip NodeParameterNames().
#pragma once

#include <ros/node_handle.h>

#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"

namespace adaptive_mvs_ros {

struct MappingNodeParams {
  std::string world_frame = "world";
  std::string camera_frame;  // empty = the image header's frame_id
  // Where the camera pose comes from: "tf" (world_frame -> camera frame at the image stamp),
  // "pose" (geometry_msgs/PoseStamped on pose_topic) or "odometry" (nav_msgs/Odometry). A pose
  // message gives T_world_cam of the camera frame, in world_frame.
  std::string pose_source = "tf";
  std::string pose_topic = "pose";
  double pose_tolerance = 0.05;  // s: the nearest pose message must be at most this far in time
  // Frames whose pose is not there yet wait (at most max_frames_waiting_for_tf of them, the
  // oldest is dropped) up to tf_wait_timeout seconds, then are dropped and counted.
  double tf_wait_timeout = 0.5;
  int max_frames_waiting_for_tf = 10;
  double map_publish_rate = 1.0;     // Hz; 0 = never publish ~map (services still work)
  double status_publish_rate = 2.0;  // Hz of ~adaptation besides one per keyframe; 0 = per keyframe
  double diagnostics_rate = 1.0;     // Hz of /diagnostics; 0 = none
  std::string map_path = "~/.ros/adaptive_mvs_map.ply";
  std::string weights_path = "~/.ros/adaptive_mvs_weights.pt";
  bool save_on_shutdown = true;         // save map and adapted weights when the node stops
  int image_queue_size = 2;             // subscriber queue of image + camera_info
  std::string image_transport = "raw";  // read by image_transport itself (TransportHints)

  // Throws adaptive_mvs::InputError naming the parameter.
  void Validate() const;
};

// The node's own parameters (not pipeline fields), in config/default.yaml order: the same
// field table mechanism as the pipeline's and the tools' configs.
const std::vector<adaptive_mvs::ConfigField<MappingNodeParams>>& MappingNodeParamsFields();
// Their names.
const std::vector<std::string>& NodeParameterNames();

// One parameter of `pnh` as text (the parsers of YAML and the command line then read it, so that
// "0.5" given as a string or 1 given as an int for a double are read alike), or false when it
// is not set. Throws InputError naming the parameter for a value of no usable type.
bool ReadParamText(const ros::NodeHandle& pnh, const std::string& name, std::string* text);

// Sets every field of `config` whose parameter `pnh` has (the others keep their values).
// Throws InputError naming the parameter ("parameter /ns/name: ...").
template <typename Config>
void ReadParams(const ros::NodeHandle& pnh,
                const std::vector<adaptive_mvs::ConfigField<Config>>& fields, Config* config) {
  for (const auto& field : fields) {
    std::string text;
    if (!ReadParamText(pnh, field.name, &text)) continue;
    try {
      field.set(*config, text);
    } catch (const adaptive_mvs::InputError& e) {
      throw adaptive_mvs::InputError("parameter " + pnh.resolveName(field.name), e.what());
    }
  }
}

// Reads every node parameter present in `pnh` (others keep their defaults) and validates.
// Throws InputError naming the parameter and what it should be.
MappingNodeParams ReadNodeParams(const ros::NodeHandle& pnh);

// Fills `config` from the parameters of `pnh` named after MappingPipelineConfigFields() (absent
// ones keep the value in `config`), then validates it. Throws InputError naming the parameter.
void ReadPipelineConfig(const ros::NodeHandle& pnh, adaptive_mvs::MappingPipelineConfig* config);

// "~/..." -> $HOME/...; other paths unchanged.
std::string ExpandUserPath(const std::string& path);

}  // namespace adaptive_mvs_ros
