#include "adaptive_mvs/ros/frame_input.h"

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/ros/conversions.h"

namespace adaptive_mvs_ros {
using adaptive_mvs::InputError;

adaptive_mvs::StampNs ToStampNs(const ros::Time& t) {
  return static_cast<adaptive_mvs::StampNs>(t.toNSec());
}

ros::Time ToRosTime(adaptive_mvs::StampNs ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(ns));
  return t;
}

std::string StripSlash(std::string frame_id) {
  while (!frame_id.empty() && frame_id.front() == '/') frame_id.erase(0, 1);
  return frame_id;
}

FrameInput DecideFrameInput(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo* info,
                            const ros::Time& arrival, const FrameInputRules& rules) {
  FrameInput in;
  in.stamp_from_arrival = image.header.stamp.isZero();
  in.stamp = in.stamp_from_arrival ? arrival : image.header.stamp;
  const std::string what = "image at " + adaptive_mvs::StampText(ToStampNs(in.stamp)) + " s";
  in.frame_id = StripSlash(rules.camera_frame.empty() ? image.header.frame_id : rules.camera_frame);
  if (in.frame_id.empty()) {
    throw InputError(what, "has an empty header.frame_id; set " + rules.camera_frame_option +
                               " to the camera's frame");
  }
  if (info == nullptr) {
    throw InputError(what, "has no camera_info with its stamp " +
                               adaptive_mvs::StampText(ToStampNs(image.header.stamp)) +
                               " (a camera driver publishes one beside each image)");
  }
  if (info->header.stamp != image.header.stamp) {
    throw InputError(what, "is paired with a camera_info stamped " +
                               adaptive_mvs::StampText(ToStampNs(info->header.stamp)) +
                               "; image and camera_info must carry the same stamp");
  }
  return in;
}

adaptive_mvs::Frame MessagesToFrame(const sensor_msgs::Image& image,
                                    const sensor_msgs::CameraInfo& info, const FrameInput& input,
                                    const Eigen::Isometry3d& T_world_cam) {
  adaptive_mvs::Frame frame;
  frame.stamp_ns = ToStampNs(input.stamp);
  frame.frame_id = input.frame_id;
  frame.image = ImageToRgbFloat(image);
  frame.camera = CameraInfoToPinhole(info, frame.image.cols, frame.image.rows);
  frame.T_world_cam = T_world_cam;
  return frame;
}

}  // namespace adaptive_mvs_ros
