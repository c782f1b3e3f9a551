// Where the mapping node's camera poses come from, behind one lookup: tf (world_frame <- the
// image's frame at its stamp) or a pose topic (geometry_msgs/PoseStamped or nav_msgs/Odometry,
// the nearest message in time within pose_tolerance).
#pragma once

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <ros/node_handle.h>
#include <ros/subscriber.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <memory>
#include <mutex>
#include <string>

#include "adaptive_mvs/pipeline/pose_matching.h"
#include "adaptive_mvs/ros/mapping_node_params.h"

namespace adaptive_mvs_ros {

class PoseSource {
 public:
  // Starts listening: a tf listener on its own thread, or a subscriber of params.pose_topic
  // (resolved in `nh`). `name` prefixes the warnings (the node's namespace).
  PoseSource(ros::NodeHandle nh, const MappingNodeParams& params, std::string name);
  ~PoseSource();
  PoseSource(const PoseSource&) = delete;
  PoseSource& operator=(const PoseSource&) = delete;

  // The pose of `frame_id` in world_frame at `stamp`. Thread-safe.
  adaptive_mvs::PoseLookup Lookup(const std::string& frame_id, const ros::Time& stamp);
  // "tf (world -> image frame_id)" or "pose on /topic", for the node's start line.
  std::string Describe() const;
  // Stops the subscriber (shutdown: no callback after this).
  void Shutdown();

 private:
  void OnPose(const geometry_msgs::PoseStampedConstPtr& msg);
  void OnOdometry(const nav_msgs::OdometryConstPtr& msg);
  void Add(const std_msgs::Header& header, const geometry_msgs::Pose& pose);

  ros::NodeHandle nh_;
  MappingNodeParams params_;
  std::string name_;
  bool from_tf_ = true;
  tf2_ros::Buffer tf_buffer_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  ros::Subscriber sub_;
  std::mutex mutex_;  // history_
  adaptive_mvs::PoseHistory history_;
};

}  // namespace adaptive_mvs_ros
