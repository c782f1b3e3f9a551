#include "bag_frames.h"

#include <rosbag/exceptions.h>
#include <tf2/buffer_core.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/frame_input.h"
#include "bag_tool_common.h"

namespace adaptive_mvs::tools {
namespace {

std::map<std::string, TopicInfo> BagTopics(const rosbag::Bag& bag) {
  std::map<std::string, TopicInfo> topics;
  rosbag::View all(bag);
  for (const rosbag::ConnectionInfo* c : all.getConnections()) topics[c->topic].type = c->datatype;
  for (auto& [topic, info] : topics) {
    info.messages = rosbag::View(bag, rosbag::TopicQuery(topic)).size();
  }
  return topics;
}

std::string TopicsOfType(const std::map<std::string, TopicInfo>& topics, const std::string& type) {
  std::string list;
  for (const auto& [topic, info] : topics) {
    if (info.type == type) list += (list.empty() ? "" : ", ") + topic;
  }
  return list.empty() ? "none" : list;
}

void RequireTopic(const std::map<std::string, TopicInfo>& topics, const std::string& bag,
                  const std::string& topic, const std::string& type, const std::string& flag) {
  const auto it = topics.find(topic);
  if (it == topics.end() || it->second.messages == 0) {
    throw InputError(bag, "has no messages on " + topic + " (" + flag + "); its " + type +
                              " topics: " + TopicsOfType(topics, type) + ". Give " + flag +
                              " TOPIC");
  }
  if (it->second.type != type) {
    throw InputError(bag,
                     topic + " holds " + it->second.type + ", not " + type + " (" + flag + ")");
  }
}

// Why a transform cannot be a pose (empty if it can).
std::string InvalidTransformReason(const geometry_msgs::TransformStamped& t) {
  const auto& p = t.transform.translation;
  const auto& q = t.transform.rotation;
  if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))) {
    return "translation is not finite";
  }
  if (!(std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z) && std::isfinite(q.w))) {
    return "rotation quaternion is not finite";
  }
  const double norm = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
  if (std::abs(norm - 1) > 1e-3) {
    return "rotation quaternion has norm " + Fixed(norm, 4) + ", not 1";
  }
  return "";
}

// Every transform of the bag, so that an image's pose can be interpolated from transforms
// recorded after it as well.
TfSummary LoadTransforms(const rosbag::Bag& bag, tf2::BufferCore* buffer) {
  TfSummary s;
  rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{"/tf", "/tf_static"}));
  for (const rosbag::MessageInstance& m : view) {
    const auto tf = m.instantiate<tf2_msgs::TFMessage>();
    if (!tf) continue;
    const bool is_static = m.getTopic() == "/tf_static";
    for (const auto& t : tf->transforms) {
      const std::string why = InvalidTransformReason(t);
      if (!why.empty()) {
        if (s.invalid++ == 0) {
          s.first_invalid = t.header.frame_id + " <- " + t.child_frame_id + " at " +
                            Fixed(t.header.stamp.toSec(), 6) + " s on " + m.getTopic() + ": " + why;
        }
        continue;
      }
      // setTransform prints (through console_bridge) and refuses bad ones; we only count.
      if (buffer->setTransform(t, "bag", is_static)) {
        ++(is_static ? s.statics : s.dynamic);
        s.frames.insert(t.header.frame_id);
        s.frames.insert(t.child_frame_id);
      }
    }
  }
  return s;
}

}  // namespace

DepthMatcher::DepthMatcher(const rosbag::Bag& bag, const std::string& topic, double max_dt)
    : view_(bag, rosbag::TopicQuery(topic)), it_(view_.begin()), max_dt_(max_dt) {}

sensor_msgs::Image::ConstPtr DepthMatcher::Match(double stamp) {
  const auto stamp_of = [](const sensor_msgs::Image::ConstPtr& m) {
    return m->header.stamp.toSec();
  };
  while (it_ != view_.end() && (pending_.empty() || stamp_of(pending_.back()) <= stamp + max_dt_)) {
    if (auto m = it_->instantiate<sensor_msgs::Image>()) pending_.push_back(m);
    ++it_;
  }
  while (!pending_.empty() && stamp_of(pending_.front()) < stamp - max_dt_) pending_.pop_front();
  sensor_msgs::Image::ConstPtr best;
  double best_dt = max_dt_;
  for (const auto& m : pending_) {
    const double dt = std::abs(stamp_of(m) - stamp);
    if (dt <= best_dt) {
      best = m;
      best_dt = dt;
    }
  }
  return best;
}

BagFrames::BagFrames(const BagFramesOptions& options) : o_(options) {
  if (!std::filesystem::is_regular_file(o_.bag)) {
    throw InputError(o_.bag, "bag file does not exist");
  }
  try {
    bag_.open(o_.bag, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw InputError(o_.bag, std::string("is not a readable ROS bag (") + e.what() +
                                 "); `rosbag reindex` repairs one whose recording was cut off");
  }
  topics_ = BagTopics(bag_);
  RequireTopic(topics_, o_.bag, o_.image_topic, "sensor_msgs/Image", "--image-topic");
  RequireTopic(topics_, o_.bag, o_.camera_info_topic, "sensor_msgs/CameraInfo",
               "--camera-info-topic");
  const bool has_depth = !o_.depth_topic.empty() && topics_.count(o_.depth_topic) &&
                         topics_.at(o_.depth_topic).type == "sensor_msgs/Image" &&
                         topics_.at(o_.depth_topic).messages > 0;

  rosbag::View whole(bag_);
  seconds_ = (whole.getEndTime() - whole.getBeginTime()).toSec();
  // Keep every transform: lookups go back to the first image, long after later ones arrived.
  buffer_ = std::make_unique<tf2::BufferCore>(ros::Duration(seconds_ + 60.0));
  tf_ = LoadTransforms(bag_, buffer_.get());
  if (tf_.dynamic + tf_.statics == 0) {
    if (tf_.invalid > 0) {
      throw InputError(o_.bag, "every transform on /tf and /tf_static is invalid (" +
                                   std::to_string(tf_.invalid) + "; first: " + tf_.first_invalid +
                                   "): fix the poses the bag was recorded with");
    }
    throw InputError(o_.bag,
                     "has no transforms on /tf or /tf_static: adapt-bag takes each "
                     "image's pose from tf (record /tf and /tf_static with the images, or "
                     "write the bag with `amvs make-bag`)");
  }
  for (const std::string& f : tf_.frames) tf_frames_ += (tf_frames_.empty() ? "" : ", ") + f;
  for (const auto& [frame, flag] : {std::make_pair(o_.world_frame, "--world-frame"),
                                    std::make_pair(o_.camera_frame, "--camera-frame")}) {
    if (!frame.empty() && !tf_.frames.count(frame)) {
      throw InputError(
          flag, "'" + frame + "' is not a frame of the bag's tf (its frames: " + tf_frames_ + ")");
    }
  }
  for (const rosbag::MessageInstance& m :
       rosbag::View(bag_, rosbag::TopicQuery(o_.camera_info_topic))) {
    if (auto info = m.instantiate<sensor_msgs::CameraInfo>()) infos_[info->header.stamp] = info;
  }
  if (has_depth) depth_ = std::make_unique<DepthMatcher>(bag_, o_.depth_topic, o_.depth_max_dt);
  view_ = std::make_unique<rosbag::View>(bag_, rosbag::TopicQuery(o_.image_topic));
  next_ = view_->begin();
  const int64_t in_bag = view_->size();
  images_ = o_.limit > 0 ? std::min<int64_t>(o_.limit, in_bag) : in_bag;
}

BagFrames::~BagFrames() = default;

std::string BagFrames::Describe() const {
  std::string text = o_.bag + ": " + Fixed(seconds_, 1) + " s, " +
                     std::to_string(topics_.at(o_.image_topic).messages) + " images on " +
                     o_.image_topic + ", " + std::to_string(infos_.size()) + " camera_info, " +
                     std::to_string(tf_.dynamic) + " + " + std::to_string(tf_.statics) +
                     " static transforms (" + std::to_string(tf_.frames.size()) +
                     " frames), ground truth: " + (has_depth() ? o_.depth_topic : "none");
  if (tf_.invalid > 0) {
    text += "\n  " + std::to_string(tf_.invalid) +
            " transform(s) of the bag left out as invalid; first: " + tf_.first_invalid;
  }
  if (!o_.depth_topic.empty() && !has_depth() && o_.depth_topic != kDefaultDepthTopic) {
    text += "\n  note: no sensor_msgs/Image on --depth-topic " + o_.depth_topic +
            ": no depth metrics (depth topics here: " + TopicsOfType(topics_, "sensor_msgs/Image") +
            ")";
  }
  return text;
}

bool BagFrames::Next(Frame* frame, FeedCounts* n) {
  while (next_ != view_->end() && returned_ < images_) {
    const rosbag::MessageInstance& m = *next_;
    const auto msg = m.instantiate<sensor_msgs::Image>();
    const ros::Time bag_time = m.getTime();
    ++next_;
    if (!msg) continue;
    ++returned_;
    ++n->read;
    try {
      // The rules of the live node: the image's stamp (the record time when it has none), its
      // frame without a leading '/', the camera_info with the image's stamp.
      const auto info = infos_.find(msg->header.stamp);
      const adaptive_mvs_ros::FrameInput in = adaptive_mvs_ros::DecideFrameInput(
          *msg, info == infos_.end() ? nullptr : info->second.get(), bag_time,
          {adaptive_mvs_ros::StripSlash(o_.camera_frame), "--camera-frame"});
      Eigen::Isometry3d T_world_cam;
      try {
        T_world_cam = adaptive_mvs_ros::TransformToIsometry(
            buffer_->lookupTransform(o_.world_frame, in.frame_id, in.stamp).transform);
      } catch (const tf2::TransformException& e) {
        ++n->without_pose;
        if (n->first_without_pose.empty()) {
          n->first_without_pose = "image at " + Fixed(in.stamp.toSec(), 6) + " s: no transform " +
                                  o_.world_frame + " <- " + in.frame_id + ": " + e.what() +
                                  " (tf frames in the bag: " + tf_frames_ + ")";
          if (tf_.invalid > 0) {
            n->first_without_pose +=
                "; " + std::to_string(tf_.invalid) +
                " invalid transform(s) were left out, first: " + tf_.first_invalid;
          }
        }
        continue;
      }
      *frame = adaptive_mvs_ros::MessagesToFrame(*msg, *info->second, in, T_world_cam);
      if (depth_) {
        if (const auto d = depth_->Match(adaptive_mvs::StampSeconds(frame->stamp_ns))) {
          cv::Mat gt = adaptive_mvs_ros::ImageMsgToDepth(*d);
          if (gt.size() != frame->image.size()) gt = ResampleDepthNearest(gt, frame->image.size());
          frame->depth_gt = gt;
          ++n->with_gt;
        } else {
          ++n->gt_unmatched;
        }
      }
      return true;
    } catch (const InputError& e) {
      n->Reject(e.what());
    }
  }
  return false;
}

}  // namespace adaptive_mvs::tools
