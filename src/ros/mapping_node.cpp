// mapping_node: dense depth and a fused map from a moving camera (MappingNodeRos); topics,
// parameters and services in docs/ROS_API.md.
#include <ros/ros.h>

#include <csignal>
#include <exception>
#include <memory>

#include "adaptive_mvs/ros/mapping_node_ros.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "mapping_node");
  // A file-size limit (ulimit -f, a quota) makes a save fail with EFBIG, answered and counted
  // on /diagnostics like a full disk, instead of ending the node with SIGXFSZ.
  std::signal(SIGXFSZ, SIG_IGN);
  ros::NodeHandle nh, pnh("~");
  std::unique_ptr<adaptive_mvs_ros::MappingNodeRos> node;
  try {
    node = std::make_unique<adaptive_mvs_ros::MappingNodeRos>(nh, pnh);
  } catch (const std::exception& e) {
    ROS_FATAL_STREAM(ros::this_node::getName() << ": cannot start: " << e.what());
    return 1;
  }
  // Two threads: a slow service call (saving a large map) does not hold up the images, and
  // the image callback never waits for inference (the pipeline's own threads do that).
  ros::AsyncSpinner spinner(2);
  spinner.start();
  ros::waitForShutdown();
  spinner.stop();
  node.reset();  // saves map and weights (~save_on_shutdown) after the callbacks have stopped
  return 0;
}
