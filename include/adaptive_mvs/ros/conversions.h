// Conversions between ROS messages and the core's types. Nothing here knows about networks,
// geometry algorithms or fusion: it only translates, and refuses bad input with a message that
// says what was wrong (adaptive_mvs::InputError).
#pragma once

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/Transform.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_msgs/Header.h>
#include <xmlrpcpp/XmlRpcValue.h>

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>

#include "adaptive_mvs/fusion/point_cloud.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs_ros {

// Image encodings the mapping node accepts: every one cv_bridge converts to RGB: colour (rgb,
// bgr, rgba, bgra; 8 or 16 bit), mono (8 or 16 bit, replicated to three channels), Bayer
// (debayered) and yuv422. Returns CV_32FC3 RGB in [0, 1] (16-bit images at their 16 bits).
// Throws InputError naming the encoding for anything else (depth and other numeric images), and
// for a message whose data size does not match its step and size.
cv::Mat ImageToRgbFloat(const sensor_msgs::Image& msg);
bool IsSupportedEncoding(const std::string& encoding);
// The accepted encodings in a few words, for messages.
std::string SupportedEncodingsText();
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
// Any CV_32FC1 image (e.g. confidence in [0, 1]) as a 32FC1 message, values unchanged.
sensor_msgs::Image FloatImageToMsg(const cv::Mat& image, const std_msgs::Header& header);
// Inverse of DepthToImageMsg; also accepts 16UC1 in millimetres (0 = invalid), as OpenNI
// drivers publish. Returns CV_32FC1 metres with 0 = invalid (the core's convention).
cv::Mat ImageMsgToDepth(const sensor_msgs::Image& msg);

// PointCloud2 with fields x, y, z (float32), rgb (float32 holding 0x00RRGGBB, as PCL and rviz
// read it) and confidence (float32), unorganised (height 1), dense. A cloud without colours is
// grey, one without confidence gets 1. Throws InputError for inconsistent attribute arrays.
sensor_msgs::PointCloud2 PointCloudToMsg(const adaptive_mvs::PointCloud& cloud,
                                         const std_msgs::Header& header);
// Inverse of PointCloudToMsg (x, y, z required; rgb and confidence read when present); for
// tests and tools. Throws InputError naming a missing or non-float32 field.
adaptive_mvs::PointCloud MsgToPointCloud(const sensor_msgs::PointCloud2& msg);

// A parameter value as the text the core's config parsers read (the same as a YAML scalar or
// a command-line flag): booleans "true"/"false", numbers in shortest round-trip form, strings
// as they are, arrays of numbers as "[a, b]". Throws InputError for a struct, binary value or
// a nested / non-numeric array.
std::string XmlRpcValueToText(const XmlRpc::XmlRpcValue& value);

}  // namespace adaptive_mvs_ros
