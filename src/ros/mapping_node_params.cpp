#include "adaptive_mvs/ros/mapping_node_params.h"

#include <cmath>
#include <cstdlib>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/text_values.h"
#include "adaptive_mvs/ros/conversions.h"

namespace adaptive_mvs_ros {
using adaptive_mvs::InputError;

namespace {

// One check of a node parameter: the error names it as ROS does, "~name".
void Require(bool ok, const std::string& name, const std::string& what) {
  adaptive_mvs::RequireField(ok, "~" + name, what);
}

}  // namespace

void MappingNodeParams::Validate() const {
  const adaptive_mvs::ConfigFieldNamer name(MappingNodeParamsFields(), *this);
  Require(!world_frame.empty(), name(world_frame), "must not be empty (e.g. world, map, odom)");
  Require(camera_frame != world_frame, name(camera_frame), "must differ from world_frame");
  Require(pose_source == "tf" || pose_source == "pose" || pose_source == "odometry",
          name(pose_source),
          "must be tf, pose (geometry_msgs/PoseStamped) or odometry "
          "(nav_msgs/Odometry), not '" +
              pose_source + "'");
  Require(pose_source == "tf" || !pose_topic.empty(), name(pose_topic),
          "must name the pose topic when pose_source is " + pose_source);
  Require(std::isfinite(pose_tolerance) && pose_tolerance >= 0, name(pose_tolerance),
          "must be >= 0 seconds");
  Require(std::isfinite(tf_wait_timeout) && tf_wait_timeout >= 0 && tf_wait_timeout <= 60,
          name(tf_wait_timeout), "must be 0..60 seconds");
  Require(max_frames_waiting_for_tf >= 1 && max_frames_waiting_for_tf <= 1000,
          name(max_frames_waiting_for_tf), "must be 1..1000 frames");
  Require(std::isfinite(map_publish_rate) && map_publish_rate >= 0 && map_publish_rate <= 100,
          name(map_publish_rate), "must be 0..100 Hz (0 = never)");
  Require(
      std::isfinite(status_publish_rate) && status_publish_rate >= 0 && status_publish_rate <= 100,
      name(status_publish_rate), "must be 0..100 Hz (0 = one message per keyframe only)");
  Require(std::isfinite(diagnostics_rate) && diagnostics_rate >= 0 && diagnostics_rate <= 100,
          name(diagnostics_rate), "must be 0..100 Hz (0 = none)");
  Require(!map_path.empty(), name(map_path), "must name the PLY file ~save_map writes");
  Require(!weights_path.empty(), name(weights_path), "must name the .pt file ~save_weights writes");
  Require(image_queue_size >= 1 && image_queue_size <= 100, name(image_queue_size),
          "must be 1..100 messages");
  Require(!image_transport.empty(), name(image_transport), "must name a transport (e.g. raw)");
}

const std::vector<adaptive_mvs::ConfigField<MappingNodeParams>>& MappingNodeParamsFields() {
  static const std::vector<adaptive_mvs::ConfigField<MappingNodeParams>> fields = [] {
    using adaptive_mvs::MakeConfigField;
    using P = MappingNodeParams;
    return std::vector<adaptive_mvs::ConfigField<P>>{
        MakeConfigField("world_frame", "fixed frame of the poses and of ~map", &P::world_frame),
        MakeConfigField("camera_frame", "optical frame of the camera (empty = the image's)",
                        &P::camera_frame),
        MakeConfigField("pose_source", "tf | pose | odometry", &P::pose_source),
        MakeConfigField("pose_topic", "topic of the camera pose (pose_source pose|odometry)",
                        &P::pose_topic),
        MakeConfigField("pose_tolerance", "s: nearest pose message at most this far in time",
                        &P::pose_tolerance),
        MakeConfigField("tf_wait_timeout", "s a frame waits for its pose", &P::tf_wait_timeout),
        MakeConfigField("max_frames_waiting_for_tf", "frames waiting for their pose at most",
                        &P::max_frames_waiting_for_tf),
        MakeConfigField("map_publish_rate", "Hz of ~map (0 = never)", &P::map_publish_rate),
        MakeConfigField("status_publish_rate", "Hz of ~adaptation besides one per keyframe",
                        &P::status_publish_rate),
        MakeConfigField("diagnostics_rate", "Hz of /diagnostics (0 = none)", &P::diagnostics_rate),
        MakeConfigField("map_path", "PLY that ~save_map and shutdown write", &P::map_path),
        MakeConfigField("weights_path", "checkpoint that ~save_weights and shutdown write",
                        &P::weights_path),
        MakeConfigField("save_on_shutdown", "save map and changed weights when stopping",
                        &P::save_on_shutdown),
        MakeConfigField("image_queue_size", "subscriber queue of image + camera_info",
                        &P::image_queue_size),
        MakeConfigField("image_transport", "raw | compressed | ...", &P::image_transport),
    };
  }();
  return fields;
}

const std::vector<std::string>& NodeParameterNames() {
  static const std::vector<std::string> names =
      adaptive_mvs::ConfigFieldNames(MappingNodeParamsFields());
  return names;
}

bool ReadParamText(const ros::NodeHandle& pnh, const std::string& name, std::string* text) {
  XmlRpc::XmlRpcValue value;
  if (!pnh.getParam(name, value)) return false;
  try {
    *text = XmlRpcValueToText(value);
  } catch (const InputError& e) {
    throw InputError("parameter " + pnh.resolveName(name), e.what());
  }
  return true;
}

MappingNodeParams ReadNodeParams(const ros::NodeHandle& pnh) {
  MappingNodeParams p;
  ReadParams(pnh, MappingNodeParamsFields(), &p);
  p.map_path = ExpandUserPath(p.map_path);
  p.weights_path = ExpandUserPath(p.weights_path);
  try {
    p.Validate();
  } catch (const InputError& e) {
    throw InputError("parameters of " + pnh.getNamespace(), e.what());
  }
  return p;
}

void ReadPipelineConfig(const ros::NodeHandle& pnh, adaptive_mvs::MappingPipelineConfig* config) {
  ReadParams(pnh, adaptive_mvs::MappingPipelineConfigFields(), config);
  config->model_path = ExpandUserPath(config->model_path);
  config->adaptation.snapshot_path = ExpandUserPath(config->adaptation.snapshot_path);
  try {
    config->Validate();
  } catch (const InputError& e) {
    throw InputError("parameters of " + pnh.getNamespace(), e.what());
  }
}

std::string ExpandUserPath(const std::string& path) {
  if (path.size() < 2 || path.compare(0, 2, "~/") != 0) return path;
  const char* home = std::getenv("HOME");
  if (!home || !*home) return path;
  return std::string(home) + path.substr(1);
}

}  // namespace adaptive_mvs_ros
