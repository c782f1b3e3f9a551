// The mapping node as a nodelet (adaptive_mvs/MappingNodelet): images from a camera nodelet in
// the same manager arrive without serialisation.
#include <nodelet/nodelet.h>

#include <exception>
#include <memory>
#include <pluginlib/class_list_macros.hpp>

#include "adaptive_mvs/ros/mapping_node_ros.h"

namespace adaptive_mvs_ros {

class MappingNodelet : public nodelet::Nodelet {
 public:
  ~MappingNodelet() override { node_.reset(); }

 private:
  void onInit() override {
    try {
      // Multi-threaded queues: services and timers do not wait behind the image callback.
      node_ = std::make_unique<MappingNodeRos>(getMTNodeHandle(), getMTPrivateNodeHandle());
    } catch (const std::exception& e) {
      NODELET_FATAL_STREAM("cannot start: " << e.what());
      // The manager answers the load request with this error; `nodelet load` then exits.
      throw;
    }
  }

  std::unique_ptr<MappingNodeRos> node_;
};

}  // namespace adaptive_mvs_ros

PLUGINLIB_EXPORT_CLASS(adaptive_mvs_ros::MappingNodelet, nodelet::Nodelet)
