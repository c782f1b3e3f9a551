#include "adaptive_mvs/ros/mapping_node_ros.h"

#include <sensor_msgs/PointCloud2.h>

#include <algorithm>
#include <boost/make_shared.hpp>
#include <sstream>
#include <utility>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/status_messages.h"

namespace adaptive_mvs_ros {
using adaptive_mvs::InputError;
using adaptive_mvs::StampText;

namespace {

// Retry period of the frames waiting for their pose; small against tf_wait_timeout.
constexpr double kRetryPeriod = 0.01;
// Status is checked this often so that a keyframe's status follows it closely, without calling
// into the pipeline from its own inference thread.
constexpr double kStatusPollPeriod = 0.05;
constexpr double kWarnPeriod = 5.0;  // seconds between repeated warnings of one kind

// "frame@sec.nsec", as the warnings name a frame.
std::string FrameName(const FrameInput& in) {
  return in.frame_id + "@" + StampText(ToStampNs(in.stamp));
}

}  // namespace

MappingNodeRos::MappingNodeRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh), pnh_(pnh), it_(nh), pit_(pnh) {
  params_ = ReadNodeParams(pnh_);
  input_rules_ = {StripSlash(params_.camera_frame), "~camera_frame"};
  pending_ = std::make_unique<adaptive_mvs::PoseWaitQueue<PendingFrame>>(
      static_cast<size_t>(std::max(1, params_.max_frames_waiting_for_tf)), params_.tf_wait_timeout);
  pending_handlers_ = PendingHandlers();
  pending_lookup_ = [this](const PendingFrame& f, adaptive_mvs::StampNs) {
    return poses_->Lookup(f.input.frame_id, f.input.stamp);
  };
  adaptive_mvs::MappingPipelineConfig config;
  ReadPipelineConfig(pnh_, &config);
  if (config.queue_policy == "block") {
    ROS_WARN_STREAM(pnh_.getNamespace()
                    << ": queue_policy block makes the image callback wait for inference; live "
                       "cameras want drop_oldest (offline replay: use amvs adapt-bag)");
  }
  // Throws for a missing or corrupt model file, naming it.
  pipeline_ = std::make_unique<adaptive_mvs::MappingPipeline>(config);
  pipeline_->SetOutputCallback(
      [this](const adaptive_mvs::KeyframeOutput& output) { OnOutput(output); });
  poses_ = std::make_unique<PoseSource>(nh_, params_, pnh_.getNamespace());
  Advertise();
  pipeline_->Start();
  StartTimers();
  const image_transport::TransportHints hints(params_.image_transport, ros::TransportHints(), pnh_);
  camera_sub_ = it_.subscribeCamera("image", params_.image_queue_size,
                                    &MappingNodeRos::ImageCallback, this, hints);

  const auto& c = pipeline_->config();
  ROS_INFO_STREAM(pnh_.getNamespace()
                  << ": model " << c.model_path << " on " << pipeline_->device_name()
                  << ", input at most " << c.max_input_width << "x" << c.max_input_height
                  << ", adaptation " << (c.adaptation.enabled ? "on" : "off") << "; images "
                  << camera_sub_.getTopic() << " + " << camera_sub_.getInfoTopic() << ", pose from "
                  << poses_->Describe());
}

void MappingNodeRos::Advertise() {
  // image_transport pairs an image with the camera_info beside it (".../camera_info" in the
  // same namespace), so ~depth/camera_info belongs to ~depth/image; ~depth carries the same
  // image for consumers that only want the picture (rviz, rostopic).
  depth_pub_ = pit_.advertise("depth", 2);
  depth_camera_pub_ = pit_.advertiseCamera("depth/image", 2);
  confidence_pub_ = pit_.advertise("confidence", 2);
  cloud_pub_ = pnh_.advertise<sensor_msgs::PointCloud2>("cloud", 2);
  map_pub_ = pnh_.advertise<sensor_msgs::PointCloud2>("map", 1, /*latch=*/true);
  status_pub_ = pnh_.advertise<adaptive_mvs::AdaptationStatus>("adaptation", 10);
  diagnostics_pub_ = nh_.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  save_map_srv_ = pnh_.advertiseService("save_map", &MappingNodeRos::SaveMap, this);
  save_weights_srv_ = pnh_.advertiseService("save_weights", &MappingNodeRos::SaveWeights, this);
  reset_adaptation_srv_ =
      pnh_.advertiseService("reset_adaptation", &MappingNodeRos::ResetAdaptation, this);
  clear_map_srv_ = pnh_.advertiseService("clear_map", &MappingNodeRos::ClearMap, this);
  set_adaptation_srv_ =
      pnh_.advertiseService("set_adaptation", &MappingNodeRos::SetAdaptation, this);
}

void MappingNodeRos::StartTimers() {
  // Wall-clock (steady) timers: under /use_sim_time the clock stops with the bag, but services
  // (clear_map) and late subscribers still expect a fresh map and status.
  last_status_ = ros::SteadyTime::now();
  const auto every = [this](double rate, auto callback) {
    return pnh_.createSteadyTimer(ros::WallDuration(1.0 / rate), callback, this);
  };
  retry_timer_ = every(1.0 / kRetryPeriod, &MappingNodeRos::RetryTimerCallback);
  status_timer_ = every(1.0 / kStatusPollPeriod, &MappingNodeRos::StatusTimerCallback);
  if (params_.map_publish_rate > 0) {
    map_timer_ = every(params_.map_publish_rate, &MappingNodeRos::MapTimerCallback);
  }
  if (params_.diagnostics_rate > 0) {
    diagnostics_timer_ = every(params_.diagnostics_rate, &MappingNodeRos::DiagnosticsTimerCallback);
  }
}

MappingNodeRos::~MappingNodeRos() {
  shutting_down_ = true;
  camera_sub_.shutdown();
  if (poses_) poses_->Shutdown();
  for (ros::SteadyTimer* t : {&retry_timer_, &status_timer_, &map_timer_, &diagnostics_timer_}) {
    t->stop();
  }
  if (!pipeline_) return;
  pipeline_->Stop();
  if (params_.save_on_shutdown) SaveOnShutdown();
  pipeline_.reset();
}

MappingNodeRos::Counters MappingNodeRos::counters() const {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  return counters_;
}

// ---------------------------------------------------------------------------------------------
// Input

void MappingNodeRos::ImageCallback(const sensor_msgs::ImageConstPtr& image,
                                   const sensor_msgs::CameraInfoConstPtr& info) {
  if (shutting_down_ || !AcceptEncoding(*image)) return;
  FrameInput input;
  try {
    input = DecideFrameInput(*image, info.get(), ros::Time::now(), input_rules_);
  } catch (const InputError& e) {
    Reject(e.what());
    return;
  }
  const ros::SteadyTime now = ros::SteadyTime::now();
  std::lock_guard<std::mutex> lock(pending_mutex_);
  // The queue stays bounded however long the pose is missing: the oldest frame goes first.
  const adaptive_mvs::StampNs stamp = ToStampNs(input.stamp);
  pending_->Push({image, info, std::move(input)}, stamp, now.toSec(), pending_handlers_);
  ProcessPendingLocked(now);
}

bool MappingNodeRos::AcceptEncoding(const sensor_msgs::Image& image) {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  ++counters_.frames_received;
  if (IsSupportedEncoding(image.encoding)) return true;
  ++counters_.frames_unsupported;
  const int64_t n = ++unsupported_encodings_[image.encoding];
  std::ostringstream message;
  message << pnh_.getNamespace() << ": refusing images with encoding '" << image.encoding << "' on "
          << camera_sub_.getTopic() << " (" << n
          << " so far); publish a camera image: " << SupportedEncodingsText();
  // The first image of each encoding is always named; repeats are throttled.
  if (n == 1) {
    ROS_WARN_STREAM(message.str());
  } else {
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, message.str());
  }
  return false;
}

void MappingNodeRos::Reject(const std::string& why) {
  // Bad input (InputError) never stops the node: it is counted and reported.
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++counters_.frames_rejected;
    last_input_error_ = why;
  }
  ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace() << ": refusing a frame: " << why);
}

adaptive_mvs::PoseWaitQueue<MappingNodeRos::PendingFrame>::Handlers
MappingNodeRos::PendingHandlers() {
  adaptive_mvs::PoseWaitQueue<PendingFrame>::Handlers h;
  h.send = [this](const PendingFrame& f, const Eigen::Isometry3d& T) { SendFrame(f, T); };
  h.out_of_order = [this](const PendingFrame& f) {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++counters_.frames_out_of_order;
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                              << ": dropping frame " << FrameName(f.input)
                                              << ": not newer than the last frame mapped (its "
                                                 "pose came after a newer frame's)");
  };
  h.dropped = [this](const PendingFrame& f, const std::string& why) {
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      ++counters_.frames_without_pose;
      last_input_error_ = why == "waiting queue full"
                              ? "more than ~max_frames_waiting_for_tf frames waited for a pose"
                              : "no pose for " + f.input.frame_id + ": " + why;
    }
    drops_.Add(FrameName(f.input), why);
  };
  h.clock_jumped_back = [this](adaptive_mvs::StampNs last, adaptive_mvs::StampNs now) {
    ROS_WARN_STREAM(pnh_.getNamespace()
                    << ": ROS time jumped back from " << StampText(last) << " to " << StampText(now)
                    << " (bag restarted?); mapping on into the same map (~clear_map empties it)");
  };
  return h;
}

void MappingNodeRos::ProcessPendingLocked(ros::SteadyTime now) {
  pending_->Process(now.toSec(), ToStampNs(ros::Time::now()), pending_lookup_, pending_handlers_);
  // One warning per period names the frames dropped since the last one.
  std::string names, why;
  if (drops_.Due(now.toSec(), &names, &why)) {
    ROS_WARN_STREAM(pnh_.getNamespace()
                    << ": dropped frame(s) without a pose in '" << params_.world_frame
                    << "' within ~tf_wait_timeout " << params_.tf_wait_timeout << " s:" << names
                    << (why.empty() ? std::string() : " (" + why + ")") << "; "
                    << counters().frames_without_pose << " so far");
  }
}

void MappingNodeRos::SendFrame(const PendingFrame& pending, const Eigen::Isometry3d& T_world_cam) {
  try {
    pipeline_->AddFrame(MessagesToFrame(*pending.image, *pending.info, pending.input, T_world_cam));
    WarnOfPipelineEvents();
  } catch (const std::exception& e) {
    Reject("frame " + FrameName(pending.input) + ": " + e.what());
  }
}

// A pose jump (pose_jump_max_speed) or keyframes dropped (inference slower than the keyframe
// rate) since the last frame: throttled warnings; /diagnostics and ~adaptation carry the counts.
void MappingNodeRos::WarnOfPipelineEvents() {
  const adaptive_mvs::PipelineStats s = pipeline_->stats();
  if (pose_jumps_warned_.exchange(s.pose_jumps) != s.pose_jumps) {
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace() << ": " << s.last_pose_jump);
  }
  if (dropped_warned_.exchange(s.keyframes_dropped) != s.keyframes_dropped) {
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod,
                             pnh_.getNamespace()
                                 << ": " << s.keyframes_dropped
                                 << " keyframe(s) dropped so far: inference is slower than the "
                                    "keyframe rate (lower max_input_width/height or num_depths, "
                                    "or raise keyframe_min_translation)");
  }
}

void MappingNodeRos::RetryTimerCallback(const ros::SteadyTimerEvent&) {
  if (shutting_down_) return;
  std::lock_guard<std::mutex> lock(pending_mutex_);
  if (!pending_->empty() || !drops_.empty()) ProcessPendingLocked(ros::SteadyTime::now());
}

// ---------------------------------------------------------------------------------------------
// Output

void MappingNodeRos::OnOutput(const adaptive_mvs::KeyframeOutput& output) {
  if (shutting_down_) return;
  try {
    std_msgs::Header header;
    header.stamp = ToRosTime(output.stamp_ns);
    header.frame_id = output.frame_id;
    if (depth_pub_.getNumSubscribers() > 0 || depth_camera_pub_.getNumSubscribers() > 0) {
      const sensor_msgs::ImagePtr depth =
          boost::make_shared<sensor_msgs::Image>(DepthToImageMsg(output.depth, header));
      if (depth_pub_.getNumSubscribers() > 0) depth_pub_.publish(depth);
      depth_camera_pub_.publish(depth, boost::make_shared<sensor_msgs::CameraInfo>(
                                           PinholeToCameraInfo(output.camera, header)));
    }
    if (confidence_pub_.getNumSubscribers() > 0) {
      confidence_pub_.publish(FloatImageToMsg(output.confidence, header));
    }
    if (cloud_pub_.getNumSubscribers() > 0) {
      cloud_pub_.publish(PointCloudToMsg(output.cloud, header));
    }
  } catch (const std::exception& e) {
    ROS_ERROR_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                               << ": could not publish keyframe "
                                               << output.keyframe_id << ": " << e.what());
  }
  map_changed_ = true;
  status_dirty_ = true;
}

void MappingNodeRos::PublishStatus() {
  status_pub_.publish(ToStatusMsg(pipeline_->stats(), counters(), pipeline_->adaptation_enabled(),
                                  ros::Time::now(), params_.world_frame));
  last_status_ = ros::SteadyTime::now();
}

void MappingNodeRos::StatusTimerCallback(const ros::SteadyTimerEvent&) {
  if (shutting_down_) return;
  const bool periodic =
      params_.status_publish_rate > 0 &&
      (ros::SteadyTime::now() - last_status_).toSec() >= 1.0 / params_.status_publish_rate;
  if (status_dirty_.exchange(false) || periodic) PublishStatus();
}

void MappingNodeRos::MapTimerCallback(const ros::SteadyTimerEvent&) {
  if (shutting_down_ || !map_changed_) return;
  // Latched: a later subscriber gets the last map, so a changed map waits for one (the flag
  // stays set) instead of paying a snapshot nobody reads.
  if (map_pub_.getNumSubscribers() == 0 && map_published_once_) return;
  map_changed_ = false;  // before the snapshot: a keyframe merged meanwhile sets it again
  std_msgs::Header header;
  header.stamp = ros::Time::now();
  header.frame_id = params_.world_frame;
  try {
    map_pub_.publish(PointCloudToMsg(pipeline_->map().SnapshotPoints(), header));
    map_published_once_ = true;
  } catch (const std::exception& e) {
    ROS_ERROR_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                               << ": could not publish the map: " << e.what());
  }
}

adaptive_mvs::HealthInputs MappingNodeRos::CollectHealthInputs() {
  adaptive_mvs::HealthInputs in;
  in.stats = pipeline_->stats();
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    in.counters = counters_;
    in.last_counters = diagnostics_last_;
    in.last_stats = diagnostics_last_stats_;
    diagnostics_last_ = counters_;
    diagnostics_last_stats_ = in.stats;
    for (const auto& [encoding, n] : unsupported_encodings_) {
      in.unsupported_encodings +=
          (in.unsupported_encodings.empty() ? "" : ", ") + encoding + ": " + std::to_string(n);
    }
    in.last_input_error = last_input_error_;
    in.last_save_error = last_save_error_;
  }
  {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    in.frames_waiting_for_pose = static_cast<int64_t>(pending_->size());
  }
  in.adaptation_enabled = pipeline_->adaptation_enabled();
  in.image_topic = camera_sub_.getTopic();
  in.pose_source = params_.pose_source;
  in.world_frame = params_.world_frame;
  in.device = pipeline_->device_name();
  in.input_size =
      std::to_string(pipeline_->input_width()) + "x" + std::to_string(pipeline_->input_height());
  in.map_path = params_.map_path;
  in.weights_path = params_.weights_path;
  return in;
}

void MappingNodeRos::DiagnosticsTimerCallback(const ros::SteadyTimerEvent&) {
  if (shutting_down_) return;
  const std::string name = ros::this_node::getName() == pnh_.getNamespace()
                               ? pnh_.getNamespace()
                               : ros::this_node::getName() + " " + pnh_.getNamespace();
  diagnostics_pub_.publish(
      ToDiagnostics(adaptive_mvs::AssessHealth(CollectHealthInputs()), name, ros::Time::now()));
}

}  // namespace adaptive_mvs_ros
