#include "adaptive_mvs/ros/posed_view_messages.h"

#include "adaptive_mvs/ros/conversions.h"

namespace adaptive_mvs_ros {

geometry_msgs::TransformStamped StampedTransform(const Eigen::Isometry3d& T_parent_child,
                                                 const ros::Time& stamp, const std::string& parent,
                                                 const std::string& child) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = stamp;
  t.header.frame_id = parent;
  t.child_frame_id = child;
  t.transform = IsometryToTransform(T_parent_child);
  geometry_msgs::Quaternion& q = t.transform.rotation;
  if (q.w < 0) {
    q.x = -q.x;
    q.y = -q.y;
    q.z = -q.z;
    q.w = -q.w;
  }
  return t;
}

adaptive_mvs::PinholeCamera DepthCamera(const adaptive_mvs::ViewData& view, const cv::Mat& depth) {
  const adaptive_mvs::PinholeCamera& cam = view.camera;
  if (depth.cols == cam.width() && depth.rows == cam.height()) return cam;
  if (cam.width() % depth.cols == 0 && cam.width() / depth.cols == cam.height() / depth.rows &&
      cam.height() % depth.rows == 0) {
    return cam.ScaledForStride(cam.width() / depth.cols);
  }
  return cam.Resized(depth.cols, depth.rows);
}

PosedViewMessages MakePosedViewMessages(const adaptive_mvs::ViewData& view, const cv::Mat& depth_gt,
                                        const std_msgs::Header& header,
                                        const std::string& world_frame,
                                        const std::string& pose_frame,
                                        const Eigen::Isometry3d& T_world_pose) {
  PosedViewMessages m;
  m.pose = StampedTransform(T_world_pose, header.stamp, world_frame, pose_frame);
  m.image = RgbFloatToImageMsg(view.image, header);
  m.info = PinholeToCameraInfo(view.camera, header);
  if (!depth_gt.empty()) {
    m.has_depth = true;
    m.depth = DepthToImageMsg(depth_gt, header);
    m.depth_info = PinholeToCameraInfo(DepthCamera(view, depth_gt), header);
  }
  return m;
}

}  // namespace adaptive_mvs_ros
