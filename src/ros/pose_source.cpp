#include "adaptive_mvs/ros/pose_source.h"

#include <tf2/exceptions.h>

#include <utility>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/frame_input.h"

namespace adaptive_mvs_ros {
using adaptive_mvs::InputError;
using adaptive_mvs::PoseLookup;

namespace {
constexpr double kWarnPeriod = 5.0;  // seconds between repeated warnings of one kind
}  // namespace

PoseSource::PoseSource(ros::NodeHandle nh, const MappingNodeParams& params, std::string name)
    : nh_(nh),
      params_(params),
      name_(std::move(name)),
      from_tf_(params.pose_source == "tf"),
      history_(params.pose_tolerance) {
  if (from_tf_) {
    // Its own thread: transforms keep arriving while the callback threads are busy.
    tf_listener_ = std::make_unique<tf2_ros::TransformListener>(tf_buffer_, nh_, true);
  } else if (params_.pose_source == "pose") {
    sub_ = nh_.subscribe(params_.pose_topic, 50, &PoseSource::OnPose, this);
  } else {
    sub_ = nh_.subscribe(params_.pose_topic, 50, &PoseSource::OnOdometry, this);
  }
}

PoseSource::~PoseSource() { Shutdown(); }

void PoseSource::Shutdown() { sub_.shutdown(); }

std::string PoseSource::Describe() const {
  if (from_tf_) {
    return "tf (" + params_.world_frame + " -> " +
           (params_.camera_frame.empty() ? std::string("image frame_id") : params_.camera_frame) +
           ")";
  }
  return params_.pose_source + " on " + nh_.resolveName(params_.pose_topic);
}

void PoseSource::OnPose(const geometry_msgs::PoseStampedConstPtr& msg) {
  Add(msg->header, msg->pose);
}

void PoseSource::OnOdometry(const nav_msgs::OdometryConstPtr& msg) {
  Add(msg->header, msg->pose.pose);
}

void PoseSource::Add(const std_msgs::Header& header, const geometry_msgs::Pose& pose) {
  if (!header.frame_id.empty() && StripSlash(header.frame_id) != params_.world_frame) {
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, name_ << ": pose on " << sub_.getTopic()
                                                << " is in frame '" << header.frame_id
                                                << "', not ~world_frame '" << params_.world_frame
                                                << "'; using it as given");
  }
  Eigen::Isometry3d T;
  try {
    T = PoseToIsometry(pose);
  } catch (const InputError& e) {
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod,
                             name_ << ": ignoring pose on " << sub_.getTopic() << ": " << e.what());
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  history_.Add(ToStampNs(header.stamp), T);  // a stamp back in time starts the history over
}

PoseLookup PoseSource::Lookup(const std::string& frame_id, const ros::Time& stamp) {
  if (!from_tf_) {
    std::lock_guard<std::mutex> lock(mutex_);
    return history_.Nearest(ToStampNs(stamp), sub_.getTopic());
  }
  std::string error;
  if (!tf_buffer_.canTransform(params_.world_frame, frame_id, stamp, &error)) {
    return PoseLookup::Missing(error, false);
  }
  try {
    return PoseLookup::Found(TransformToIsometry(
        tf_buffer_.lookupTransform(params_.world_frame, frame_id, stamp).transform));
  } catch (const tf2::TransformException& e) {
    return PoseLookup::Missing(e.what(), false);
  } catch (const InputError& e) {  // a transform that is no rigid motion stays one
    return PoseLookup::Missing(e.what(), true);
  }
}

}  // namespace adaptive_mvs_ros
