// Conversions between ROS messages and the core's types. Nothing here knows about networks,
// geometry algorithms or fusion: it only translates, and refuses bad input with a message that
// says what was wrong (adaptive_mvs::InputError).
#pragma once

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/Transform.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>

#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs_ros {

// Image encodings the mapping node accepts: rgb8, bgr8, rgba8, bgra8, mono8 (replicated to
// three channels). Returns CV_32FC3 RGB in [0, 1]. Throws InputError naming the encoding for
// anything else, and for a message whose data size does not match its step and size.
cv::Mat ImageToRgbFloat(const sensor_msgs::Image& msg);
bool IsSupportedEncoding(const std::string& encoding);
// CV_32FC3 RGB in [0, 1] -> rgb8 image message.
sensor_msgs::Image RgbFloatToImageMsg(const cv::Mat& rgb, const std_msgs::Header& header);

// Intrinsics from K of a CameraInfo, for an image of image_width x image_height. A camera_info
// of another size with the same aspect ratio is rescaled; a different aspect ratio, an empty K
// or non-zero distortion (the node needs rectified images) is refused.
adaptive_mvs::PinholeCamera CameraInfoToPinhole(const sensor_msgs::CameraInfo& info,
                                                int image_width, int image_height);
sensor_msgs::CameraInfo PinholeToCameraInfo(const adaptive_mvs::PinholeCamera& camera,
                                            const std_msgs::Header& header);

Eigen::Isometry3d TransformToIsometry(const geometry_msgs::Transform& t);
Eigen::Isometry3d PoseToIsometry(const geometry_msgs::Pose& p);
geometry_msgs::Transform IsometryToTransform(const Eigen::Isometry3d& T);

// REP 118 depth image: 32FC1, metres, NaN where invalid. `depth` is CV_32FC1 in metres with
// 0, negative or non-finite values meaning invalid.
sensor_msgs::Image DepthToImageMsg(const cv::Mat& depth, const std_msgs::Header& header);
// Inverse of DepthToImageMsg; also accepts 16UC1 in millimetres (0 = invalid), as OpenNI
// drivers publish. Returns CV_32FC1 metres with 0 = invalid (the core's convention).
cv::Mat ImageMsgToDepth(const sensor_msgs::Image& msg);

}  // namespace adaptive_mvs_ros
