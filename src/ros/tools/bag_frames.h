// The input side of `amvs adapt-bag`: a recorded bag read with the rosbag API (no master) as a
// sequence of posed `Frame`s. Opening checks the topics, loads every transform and camera_info
// and says clearly what is missing; each image then gets its pose from tf, the camera_info
// nearest in time and, when the bag has depth, the depth map within max_depth_dt as ground
// truth.
#pragma once

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <set>
#include <string>

#include "adapt_bag_report.h"
#include "adaptive_mvs/pipeline/keyframe_selector.h"

namespace tf2 {
class BufferCore;
}

namespace adaptive_mvs::tools {

struct BagFramesOptions {
  std::string bag;
  std::string image_topic, camera_info_topic;
  std::string depth_topic;  // empty or absent from the bag: no ground truth
  std::string world_frame;
  std::string camera_frame;  // empty = each image's header.frame_id
  double depth_max_dt = 0.005;
  size_t limit = 0;  // 0 = every image
};

struct TopicInfo {
  std::string type;
  uint32_t messages = 0;
};

// Ground-truth depth messages in stamp order, matched to images as they come: the bag is read
// once, and only the depth maps near the current image are held.
class DepthMatcher {
 public:
  DepthMatcher(const rosbag::Bag& bag, const std::string& topic, double max_dt);
  // The depth message nearest to `stamp` within max_dt, or null. Stamps must not decrease.
  sensor_msgs::Image::ConstPtr Match(double stamp);

 private:
  rosbag::View view_;
  rosbag::View::iterator it_;
  double max_dt_;
  std::deque<sensor_msgs::Image::ConstPtr> pending_;
};

class BagFrames {
 public:
  // Opens and indexes the bag. Throws InputError naming the file, topic, frame or flag when the
  // bag is unreadable, lacks images, camera_info or transforms, or names no such frame.
  explicit BagFrames(const BagFramesOptions& options);
  ~BagFrames();

  // The next image as a Frame with its pose, camera and (with depth) ground truth. Images
  // without a pose or with malformed messages are skipped and counted in `counts`. False after
  // the last image (or the limit).
  bool Next(Frame* frame, FeedCounts* counts);

  bool has_depth() const { return depth_ != nullptr; }
  double seconds() const { return seconds_; }
  int64_t images() const { return images_; }
  const TfSummary& tf() const { return tf_; }
  // One paragraph for the log: duration, messages per topic, transforms, ground truth.
  std::string Describe() const;

 private:
  BagFramesOptions o_;
  rosbag::Bag bag_;
  std::map<std::string, TopicInfo> topics_;
  double seconds_ = 0;
  std::unique_ptr<tf2::BufferCore> buffer_;
  TfSummary tf_;
  std::string tf_frames_;  // for messages: "a, b, c"
  std::map<ros::Time, sensor_msgs::CameraInfo::ConstPtr> infos_;
  std::unique_ptr<DepthMatcher> depth_;
  std::unique_ptr<rosbag::View> view_;
  rosbag::View::iterator next_;
  int64_t images_ = 0;
  int64_t returned_ = 0;  // images read through Next
};

}  // namespace adaptive_mvs::tools
