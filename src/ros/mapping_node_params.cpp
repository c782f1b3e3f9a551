#include "adaptive_mvs/ros/mapping_node_params.h"

#include <cmath>
#include <cstdlib>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/text_values.h"
#include "adaptive_mvs/ros/conversions.h"

namespace adaptive_mvs_ros {
using adaptive_mvs::InputError;

namespace {

void Require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw InputError("~" + name, what);
}

// One parameter as text (the same parsers as YAML and the command line), or false when absent.
bool GetParamText(const ros::NodeHandle& pnh, const std::string& name, std::string* text) {
  XmlRpc::XmlRpcValue value;
  if (!pnh.getParam(name, value)) return false;
  try {
    *text = XmlRpcValueToText(value);
  } catch (const InputError& e) {
    throw InputError(pnh.resolveName(name), e.what());
  }
  return true;
}

}  // namespace

void MappingNodeParams::Validate() const {
  Require(!world_frame.empty(), "world_frame", "must not be empty (e.g. world, map, odom)");
  Require(camera_frame != world_frame, "camera_frame", "must differ from world_frame");
  Require(pose_source == "tf" || pose_source == "pose" || pose_source == "odometry", "pose_source",
          "must be tf, pose (geometry_msgs/PoseStamped) or odometry "
          "(nav_msgs/Odometry), not '" +
              pose_source + "'");
  Require(pose_source == "tf" || !pose_topic.empty(), "pose_topic",
          "must name the pose topic when pose_source is " + pose_source);
  Require(std::isfinite(pose_tolerance) && pose_tolerance >= 0, "pose_tolerance",
          "must be >= 0 seconds");
  Require(std::isfinite(tf_wait_timeout) && tf_wait_timeout >= 0 && tf_wait_timeout <= 60,
          "tf_wait_timeout", "must be 0..60 seconds");
  Require(max_frames_waiting_for_tf >= 1 && max_frames_waiting_for_tf <= 1000,
          "max_frames_waiting_for_tf", "must be 1..1000 frames");
  Require(std::isfinite(map_publish_rate) && map_publish_rate >= 0 && map_publish_rate <= 100,
          "map_publish_rate", "must be 0..100 Hz (0 = never)");
  Require(
      std::isfinite(status_publish_rate) && status_publish_rate >= 0 && status_publish_rate <= 100,
      "status_publish_rate", "must be 0..100 Hz (0 = one message per keyframe only)");
  Require(std::isfinite(diagnostics_rate) && diagnostics_rate >= 0 && diagnostics_rate <= 100,
          "diagnostics_rate", "must be 0..100 Hz (0 = none)");
  Require(!map_path.empty(), "map_path", "must name the PLY file ~save_map writes");
  Require(!weights_path.empty(), "weights_path", "must name the .pt file ~save_weights writes");
  Require(image_queue_size >= 1 && image_queue_size <= 100, "image_queue_size",
          "must be 1..100 messages");
  Require(!image_transport.empty(), "image_transport", "must name a transport (e.g. raw)");
}

const std::vector<std::string>& NodeParameterNames() {
  static const std::vector<std::string> names = {"world_frame",
                                                 "camera_frame",
                                                 "pose_source",
                                                 "pose_topic",
                                                 "pose_tolerance",
                                                 "tf_wait_timeout",
                                                 "max_frames_waiting_for_tf",
                                                 "map_publish_rate",
                                                 "status_publish_rate",
                                                 "diagnostics_rate",
                                                 "map_path",
                                                 "weights_path",
                                                 "save_on_shutdown",
                                                 "image_queue_size",
                                                 "image_transport"};
  return names;
}

MappingNodeParams ReadNodeParams(const ros::NodeHandle& pnh) {
  MappingNodeParams p;
  // Through the same text parsers as the pipeline's fields, so that e.g. "0.5" given as a
  // string or 1 given as an int for a double are read the same everywhere.
  auto text = [&](const std::string& name, std::string* out) {
    std::string t;
    if (GetParamText(pnh, name, &t)) *out = adaptive_mvs::TrimSpaces(t);
  };
  auto real = [&](const std::string& name, double* out) {
    std::string t;
    if (GetParamText(pnh, name, &t)) *out = adaptive_mvs::ParseDoubleValue(t, "~" + name);
  };
  auto integer = [&](const std::string& name, int* out) {
    std::string t;
    if (!GetParamText(pnh, name, &t)) return;
    const int64_t v = adaptive_mvs::ParseIntValue(t, "~" + name);
    Require(v >= -(1LL << 31) && v < (1LL << 31), name, "is out of range: " + t);
    *out = static_cast<int>(v);
  };
  auto boolean = [&](const std::string& name, bool* out) {
    std::string t;
    if (GetParamText(pnh, name, &t)) *out = adaptive_mvs::ParseBoolValue(t, "~" + name);
  };
  text("world_frame", &p.world_frame);
  text("camera_frame", &p.camera_frame);
  text("pose_source", &p.pose_source);
  text("pose_topic", &p.pose_topic);
  real("pose_tolerance", &p.pose_tolerance);
  real("tf_wait_timeout", &p.tf_wait_timeout);
  integer("max_frames_waiting_for_tf", &p.max_frames_waiting_for_tf);
  real("map_publish_rate", &p.map_publish_rate);
  real("status_publish_rate", &p.status_publish_rate);
  real("diagnostics_rate", &p.diagnostics_rate);
  text("map_path", &p.map_path);
  text("weights_path", &p.weights_path);
  boolean("save_on_shutdown", &p.save_on_shutdown);
  integer("image_queue_size", &p.image_queue_size);
  text("image_transport", &p.image_transport);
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
  for (const auto& field : adaptive_mvs::MappingPipelineConfigFields()) {
    std::string text;
    if (!GetParamText(pnh, field.name, &text)) continue;
    try {
      field.set(*config, text);
    } catch (const InputError& e) {
      throw InputError("parameter " + pnh.resolveName(field.name), e.what());
    }
  }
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
