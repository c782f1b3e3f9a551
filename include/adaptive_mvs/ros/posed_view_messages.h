// The messages of one posed camera view, as a camera driver and a localisation publish them:
// tf (the pose), image + camera_info, and optionally ground-truth depth + its camera_info. One
// writer for everything that replays a dataset as ROS messages (dataset_player, amvs make-bag).
#pragma once

#include <geometry_msgs/TransformStamped.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>

#include "adaptive_mvs/data/multi_view_sample.h"

namespace adaptive_mvs_ros {

// parent <- child at `stamp`, with the quaternion's w >= 0 (q and -q are the same rotation;
// w >= 0 gives the values people know, e.g. the optical rotation (-0.5, 0.5, -0.5, 0.5)).
geometry_msgs::TransformStamped StampedTransform(const Eigen::Isometry3d& T_parent_child,
                                                 const ros::Time& stamp, const std::string& parent,
                                                 const std::string& child);

// Intrinsics of a ground-truth depth map of another size than its image (MVSNet's DTU training
// depths are a quarter of the image): the convention MultiViewSample documents.
adaptive_mvs::PinholeCamera DepthCamera(const adaptive_mvs::ViewData& view, const cv::Mat& depth);

struct PosedViewMessages {
  geometry_msgs::TransformStamped pose;
  sensor_msgs::Image image;  // rgb8
  sensor_msgs::CameraInfo info;
  bool has_depth = false;
  sensor_msgs::Image depth;  // 32FC1 metres, NaN = invalid (REP 118)
  sensor_msgs::CameraInfo depth_info;
};

// `header` (stamp, camera frame, seq) goes on image, depth and both camera_infos; the pose is
// world_frame <- pose_frame (T_world_pose) at the same stamp. `depth_gt` empty: no depth.
PosedViewMessages MakePosedViewMessages(const adaptive_mvs::ViewData& view, const cv::Mat& depth_gt,
                                        const std_msgs::Header& header,
                                        const std::string& world_frame,
                                        const std::string& pose_frame,
                                        const Eigen::Isometry3d& T_world_pose);

}  // namespace adaptive_mvs_ros
