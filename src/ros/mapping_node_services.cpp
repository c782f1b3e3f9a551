// The mapping node's services and its shutdown save: the ROS side of the save rules
// (adaptive_mvs/pipeline/save_rules.h). Failures are answered or logged, never thrown.
#include <iostream>
#include <string>

#include "adaptive_mvs/pipeline/save_rules.h"
#include "adaptive_mvs/ros/mapping_node_ros.h"

namespace adaptive_mvs_ros {

void MappingNodeRos::SaveOnShutdown() {
  // When roscpp has already shut down (the master's or `rosnode kill`'s shutdown request),
  // rosconsole prints nothing any more: what happens to the user's map and weights then goes to
  // stderr, so that a failed save is never silent. Nothing to keep from a node that never
  // mapped or adapted: earlier files stay.
  const std::string name = pnh_.getNamespace();
  const auto report = [&name](bool error, const std::string& text) {
    if (!ros::ok()) {
      std::cerr << (error ? "[ERROR] " : "[ INFO] ") << name << ": " << text << std::endl;
    } else if (error) {
      ROS_ERROR_STREAM(name << ": " << text);
    } else {
      ROS_INFO_STREAM(name << ": " << text);
    }
  };
  try {
    const adaptive_mvs::SaveResult r = SaveMapUnlessEmpty(*pipeline_, params_.map_path);
    if (r.saved) report(false, r.message);
  } catch (const std::exception& e) {
    report(true, std::string("could not save the map on shutdown: ") + e.what());
  }
  try {
    const adaptive_mvs::SaveResult r = SaveServingWeights(*pipeline_, params_.weights_path, true);
    if (r.saved) report(false, r.message);
  } catch (const std::exception& e) {
    report(true, std::string("could not save the weights on shutdown: ") + e.what());
  }
}

// Services: failures are answered (success false, message), never thrown at the caller.

namespace {

// Runs `act` (which returns the answer's message); an exception becomes "<failure>: what".
template <typename Response, typename Act>
bool Answer(Response& res, const std::string& failure, Act act) {
  try {
    res.message = act();
    res.success = true;
  } catch (const std::exception& e) {
    res.success = false;
    res.message = failure + ": " + e.what();
  }
  return true;
}

}  // namespace

bool MappingNodeRos::SaveMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  bool saved = false;
  Answer(res, "could not save the map", [&] {
    const adaptive_mvs::SaveResult r = SaveMapUnlessEmpty(*pipeline_, params_.map_path);
    saved = r.saved;
    return r.message;
  });
  if (res.success && !saved) {
    // Right after a start or ~clear_map: an empty map must not replace a map saved earlier.
    res.success = false;
    ROS_WARN_STREAM(ros::this_node::getName() << ": " << res.message);
    return true;
  }
  RecordSave(res.success ? "" : res.message);
  return true;
}

bool MappingNodeRos::SaveWeights(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  Answer(res, "could not save the weights",
         [&] { return SaveServingWeights(*pipeline_, params_.weights_path, false).message; });
  RecordSave(res.success ? "" : res.message);
  return true;
}

void MappingNodeRos::RecordSave(const std::string& error) {
  if (!error.empty()) ROS_ERROR_STREAM(ros::this_node::getName() << ": " << error);
  std::lock_guard<std::mutex> lock(counters_mutex_);
  if (!error.empty()) ++counters_.saves_failed;
  last_save_error_ = error;  // empty again after a save that worked
}

bool MappingNodeRos::ResetAdaptation(std_srvs::Trigger::Request&,
                                     std_srvs::Trigger::Response& res) {
  Answer(res, "could not reset the adaptation", [&] {
    pipeline_->ResetAdaptation();
    return "adaptation reset to the weights of " + pipeline_->config().model_path;
  });
  status_dirty_ = true;
  return true;
}

bool MappingNodeRos::ClearMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  Answer(res, "could not clear the map", [&] {
    pipeline_->ClearMap();
    return std::string("map cleared");
  });
  map_changed_ = true;
  return true;
}

bool MappingNodeRos::SetAdaptation(std_srvs::SetBool::Request& req,
                                   std_srvs::SetBool::Response& res) {
  Answer(res, "could not switch the adaptation", [&] {
    pipeline_->SetAdaptationEnabled(req.data);
    return std::string(req.data ? "adaptation on" : "adaptation paused");
  });
  status_dirty_ = true;
  return true;
}

}  // namespace adaptive_mvs_ros
