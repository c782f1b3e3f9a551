// The mapping node as a class, shared by the executable (mapping_node) and the nodelet
// (adaptive_mvs/MappingNodelet). It only translates: image + camera_info + pose -> Frame ->
// MappingPipeline, and the pipeline's outputs -> depth, confidence, clouds, map, status,
// diagnostics. The pipeline owns the threads that run the network; no callback here waits for
// inference or adaptation. Parameters, topics and services: docs/ROS_API.md.
#pragma once

#include <image_transport/image_transport.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_srvs/SetBool.h>
#include <std_srvs/Trigger.h>

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "adaptive_mvs/pipeline/health.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "adaptive_mvs/pipeline/pose_matching.h"
#include "adaptive_mvs/ros/frame_input.h"
#include "adaptive_mvs/ros/mapping_node_params.h"
#include "adaptive_mvs/ros/pose_source.h"

namespace adaptive_mvs_ros {

class MappingNodeRos {
 public:
  // Reads and validates the parameters of `pnh`, loads the model and starts the pipeline.
  // Throws adaptive_mvs::InputError (bad parameter, missing or corrupt model file) with a
  // message that names the parameter or file; nothing is advertised then.
  // `nh` resolves the input topics (image, camera_info, the pose topic); outputs and services
  // live in `pnh`.
  MappingNodeRos(ros::NodeHandle nh, ros::NodeHandle pnh);
  // Stops the inputs and the pipeline, then saves map and weights if ~save_on_shutdown.
  ~MappingNodeRos();

  MappingNodeRos(const MappingNodeRos&) = delete;
  MappingNodeRos& operator=(const MappingNodeRos&) = delete;

  // Counters of the ROS side (the pipeline keeps its own). Thread-safe.
  using Counters = adaptive_mvs::NodeInputCounters;
  Counters counters() const;

 private:
  // A frame whose pose is not known yet (waiting in pending_).
  struct PendingFrame {
    sensor_msgs::ImageConstPtr image;
    sensor_msgs::CameraInfoConstPtr info;
    FrameInput input;  // frame id (of the lookup and the outputs) and stamp
  };

  void Advertise();
  void StartTimers();
  void ImageCallback(const sensor_msgs::ImageConstPtr& image,
                     const sensor_msgs::CameraInfoConstPtr& info);
  // Counts the image; false (warned, counted) for an encoding the node cannot read.
  bool AcceptEncoding(const sensor_msgs::Image& image);
  // Counts a refused frame and warns (throttled).
  void Reject(const std::string& why);
  // Sends every pending frame whose pose is known, drops those that waited too long.
  // Caller holds pending_mutex_.
  void ProcessPendingLocked(ros::SteadyTime now);
  // What happens to pending frames: sent, out of order, dropped (pending_mutex_ held). Built
  // once, in the constructor, into pending_handlers_.
  adaptive_mvs::PoseWaitQueue<PendingFrame>::Handlers PendingHandlers();
  void SendFrame(const PendingFrame& pending, const Eigen::Isometry3d& T_world_cam);
  void WarnOfPipelineEvents();  // callback threads
  void RetryTimerCallback(const ros::SteadyTimerEvent&);

  void OnOutput(const adaptive_mvs::KeyframeOutput& output);  // pipeline's inference thread
  void PublishStatus();
  void StatusTimerCallback(const ros::SteadyTimerEvent&);
  void MapTimerCallback(const ros::SteadyTimerEvent&);
  void DiagnosticsTimerCallback(const ros::SteadyTimerEvent&);
  adaptive_mvs::HealthInputs CollectHealthInputs();
  void SaveOnShutdown();  // mapping_node_services.cpp, with the services

  bool SaveMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool SaveWeights(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  // Counts a failed save (error: what the service answered) for /diagnostics; "" = it worked.
  void RecordSave(const std::string& error);
  bool ResetAdaptation(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool ClearMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool SetAdaptation(std_srvs::SetBool::Request& req, std_srvs::SetBool::Response& res);

  ros::NodeHandle nh_, pnh_;
  MappingNodeParams params_;
  FrameInputRules input_rules_;
  std::unique_ptr<adaptive_mvs::MappingPipeline> pipeline_;
  std::unique_ptr<PoseSource> poses_;

  image_transport::ImageTransport it_, pit_;
  image_transport::CameraSubscriber camera_sub_;
  image_transport::Publisher depth_pub_, confidence_pub_;
  image_transport::CameraPublisher depth_camera_pub_;
  ros::Publisher cloud_pub_, map_pub_, status_pub_, diagnostics_pub_;
  ros::ServiceServer save_map_srv_, save_weights_srv_, reset_adaptation_srv_, clear_map_srv_,
      set_adaptation_srv_;
  ros::SteadyTimer retry_timer_, status_timer_, map_timer_, diagnostics_timer_;

  mutable std::mutex pending_mutex_;  // pending_, drops_
  std::unique_ptr<adaptive_mvs::PoseWaitQueue<PendingFrame>> pending_;
  adaptive_mvs::PoseWaitQueue<PendingFrame>::Handlers pending_handlers_;
  adaptive_mvs::PoseWaitQueue<PendingFrame>::Lookup pending_lookup_;
  adaptive_mvs::DroppedFramesReport drops_{5.0};  // frames dropped without a pose, warned of

  mutable std::mutex counters_mutex_;
  Counters counters_;
  std::map<std::string, int64_t> unsupported_encodings_;  // encoding -> frames (diagnostics)
  Counters diagnostics_last_;  // counters at the last diagnostics message
  adaptive_mvs::PipelineStats diagnostics_last_stats_;
  std::string last_input_error_;
  std::string last_save_error_;  // of the last save; empty when it worked

  std::atomic<bool> map_changed_{true};  // an empty map is published once, latched
  std::atomic<bool> map_published_once_{false};
  std::atomic<bool> status_dirty_{false};
  std::atomic<bool> shutting_down_{false};
  ros::SteadyTime last_status_;
  std::atomic<int64_t> pose_jumps_warned_{0};  // pose jumps already warned of
  std::atomic<int64_t> dropped_warned_{0};     // dropped keyframes already warned of
};

}  // namespace adaptive_mvs_ros
