// mapping_node: dense depth and a fused map from a moving camera (MappingNodeRos); topics,
// parameters and services in docs/ROS_API.md.
#include <ros/ros.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <exception>
#include <memory>
#include <thread>

#include "adaptive_mvs/ros/mapping_node_ros.h"

namespace {

std::atomic<bool> g_stop_requested{false};

// Until the node runs (waiting for the master, loading the model) a signal ends it as roscpp's
// own handler would: nothing is mapped yet, so there is nothing to save.
void OnSignalDuringStartup(int) { ros::requestShutdown(); }

void OnStopSignal(int) { g_stop_requested = true; }

}  // namespace

int main(int argc, char** argv) {
  // SIGINT (Ctrl-C, roslaunch) and SIGTERM (kill, systemd, docker stop) end the node through
  // its own shutdown: the map and the weights are saved (~save_on_shutdown) while the node is
  // still connected, so that what it reports about them reaches the console and /rosout
  // (roscpp's shutdown silences rosconsole). A shutdown request from the master (rosnode kill)
  // ends it the same way.
  ros::init(argc, argv, "mapping_node", ros::init_options::NoSigintHandler);
  std::signal(SIGINT, OnSignalDuringStartup);
  std::signal(SIGTERM, OnSignalDuringStartup);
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
  std::signal(SIGINT, OnStopSignal);
  std::signal(SIGTERM, OnStopSignal);
  while (!g_stop_requested && ros::ok()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  spinner.stop();
  node.reset();  // saves map and weights (~save_on_shutdown) after the callbacks have stopped
  ros::shutdown();
  return 0;
}
