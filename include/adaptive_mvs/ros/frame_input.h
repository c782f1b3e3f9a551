// The input rules that a live camera (mapping_node) and a recorded one (`amvs adapt-bag`) share:
// which frame an image was taken in, when, and which camera_info calibrates it. Both call
// DecideFrameInput, so a bag and a live camera are treated the same.
#pragma once

#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <Eigen/Geometry>
#include <string>

#include "adaptive_mvs/common/stamp.h"
#include "adaptive_mvs/pipeline/keyframe_selector.h"

namespace adaptive_mvs_ros {

adaptive_mvs::StampNs ToStampNs(const ros::Time& t);
ros::Time ToRosTime(adaptive_mvs::StampNs ns);

// A frame id as tf2 names frames: without leading '/'.
std::string StripSlash(std::string frame_id);

struct FrameInputRules {
  // Overrides every image's header.frame_id when set (~camera_frame, --camera-frame).
  std::string camera_frame;
  // How the user sets camera_frame, for messages ("~camera_frame", "--camera-frame").
  std::string camera_frame_option = "~camera_frame";
};

struct FrameInput {
  std::string frame_id;  // camera_frame or the image's frame_id, without leading '/'
  ros::Time stamp;       // the image's stamp; its arrival time when the header has none (zero)
  bool stamp_from_arrival = false;
};

// The frame id and stamp of `image`, which arrived (was received, or recorded into a bag) at
// `arrival`. `info` is the camera_info paired with it (null: none was); it must carry the
// image's header stamp, as image_transport pairs them. Throws adaptive_mvs::InputError for an
// image without a frame id (naming the option that gives one) and for a missing or unpaired
// camera_info.
FrameInput DecideFrameInput(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo* info,
                            const ros::Time& arrival, const FrameInputRules& rules);

// The pipeline's Frame from an image, its camera_info, the decided input and the pose.
// Throws InputError as ImageToRgbFloat and CameraInfoToPinhole do.
adaptive_mvs::Frame MessagesToFrame(const sensor_msgs::Image& image,
                                    const sensor_msgs::CameraInfo& info, const FrameInput& input,
                                    const Eigen::Isometry3d& T_world_cam);

}  // namespace adaptive_mvs_ros
