#include "adaptive_mvs/ros/mapping_node_ros.h"

#include <adaptive_mvs/AdaptationStatus.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2/exceptions.h>

#include <algorithm>
#include <boost/make_shared.hpp>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <utility>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/ros/conversions.h"

namespace adaptive_mvs_ros {
using adaptive_mvs::InputError;

namespace {

// Output stamps remembered: more than the keyframes that can be queued or in flight.
constexpr size_t kMaxStamps = 512;
// Retry period of the frames waiting for their pose; small against tf_wait_timeout.
constexpr double kRetryPeriod = 0.01;
// Status is checked this often so that a keyframe's status follows it closely, without calling
// into the pipeline from its own inference thread.
constexpr double kStatusPollPeriod = 0.05;
constexpr double kWarnPeriod = 5.0;  // seconds between repeated warnings of one kind

std::string StripSlash(std::string frame) {
  while (!frame.empty() && frame.front() == '/') frame.erase(0, 1);
  return frame;
}

std::string StampText(const ros::Time& t) {
  std::ostringstream s;
  s << t.sec << "." << std::setw(9) << std::setfill('0') << t.nsec;
  return s.str();
}

adaptive_mvs::StampNs Ns(const ros::Time& t) {
  return static_cast<adaptive_mvs::StampNs>(t.toNSec());
}

ros::Time FromNs(adaptive_mvs::StampNs ns) {
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(ns));
  return t;
}

void CreateParentDirectory(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (parent.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(parent, ec);
  if (ec) {
    throw InputError(path, "cannot create its folder " + parent.string() + ": " + ec.message());
  }
}

diagnostic_msgs::KeyValue Kv(const std::string& key, const std::string& value) {
  diagnostic_msgs::KeyValue kv;
  kv.key = key;
  kv.value = value;
  return kv;
}

uint32_t U32(int64_t v) { return static_cast<uint32_t>(std::clamp<int64_t>(v, 0, UINT32_MAX)); }

}  // namespace

MappingNodeRos::MappingNodeRos(ros::NodeHandle nh, ros::NodeHandle pnh)
    : nh_(nh), pnh_(pnh), it_(nh), pit_(pnh) {
  params_ = ReadNodeParams(pnh_);
  pending_ = std::make_unique<adaptive_mvs::PoseWaitQueue<PendingFrame>>(
      static_cast<size_t>(std::max(1, params_.max_frames_waiting_for_tf)), params_.tf_wait_timeout);
  poses_ = std::make_unique<adaptive_mvs::PoseHistory>(params_.pose_tolerance);
  pending_handlers_ = PendingHandlers();
  pending_lookup_ = [this](const PendingFrame& f, adaptive_mvs::StampNs) {
    return LookupPose(f.frame_id, f.image->header.stamp);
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

  if (params_.pose_source == "tf") {
    // Its own thread: transforms keep arriving while the callback threads are busy.
    tf_listener_ = std::make_unique<tf2_ros::TransformListener>(tf_buffer_, nh_, true);
  }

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

  pipeline_->Start();

  // Wall-clock (steady) timers: under /use_sim_time the clock stops with the bag, but services
  // (clear_map) and late subscribers still expect a fresh map and status.
  last_status_ = ros::SteadyTime::now();
  retry_timer_ = pnh_.createSteadyTimer(ros::WallDuration(kRetryPeriod),
                                        &MappingNodeRos::RetryTimerCallback, this);
  status_timer_ = pnh_.createSteadyTimer(ros::WallDuration(kStatusPollPeriod),
                                         &MappingNodeRos::StatusTimerCallback, this);
  if (params_.map_publish_rate > 0) {
    map_timer_ = pnh_.createSteadyTimer(ros::WallDuration(1.0 / params_.map_publish_rate),
                                        &MappingNodeRos::MapTimerCallback, this);
  }
  if (params_.diagnostics_rate > 0) {
    diagnostics_timer_ = pnh_.createSteadyTimer(ros::WallDuration(1.0 / params_.diagnostics_rate),
                                                &MappingNodeRos::DiagnosticsTimerCallback, this);
  }

  if (params_.pose_source == "pose") {
    pose_sub_ = nh_.subscribe(params_.pose_topic, 50, &MappingNodeRos::PoseCallback, this);
  } else if (params_.pose_source == "odometry") {
    pose_sub_ = nh_.subscribe(params_.pose_topic, 50, &MappingNodeRos::OdometryCallback, this);
  }
  const image_transport::TransportHints hints(params_.image_transport, ros::TransportHints(), pnh_);
  camera_sub_ = it_.subscribeCamera("image", params_.image_queue_size,
                                    &MappingNodeRos::ImageCallback, this, hints);

  const auto& c = pipeline_->config();
  ROS_INFO_STREAM(pnh_.getNamespace()
                  << ": model " << c.model_path << " on " << pipeline_->device_name()
                  << ", input at most " << c.max_input_width << "x" << c.max_input_height
                  << ", adaptation " << (c.adaptation.enabled ? "on" : "off") << "; images "
                  << camera_sub_.getTopic() << " + " << camera_sub_.getInfoTopic() << ", pose from "
                  << (params_.pose_source == "tf"
                          ? "tf (" + params_.world_frame + " -> " +
                                (params_.camera_frame.empty() ? std::string("image frame_id")
                                                              : params_.camera_frame) +
                                ")"
                          : params_.pose_source + " on " + nh_.resolveName(params_.pose_topic)));
}

MappingNodeRos::~MappingNodeRos() {
  shutting_down_ = true;
  camera_sub_.shutdown();
  pose_sub_.shutdown();
  retry_timer_.stop();
  status_timer_.stop();
  map_timer_.stop();
  diagnostics_timer_.stop();
  if (!pipeline_) return;
  pipeline_->Stop();
  // When roscpp has already shut down (the master's or `rosnode kill`'s shutdown request),
  // rosconsole prints nothing any more: what happens to the user's map and weights then goes to
  // stderr, so that a failed save is never silent.
  const std::string name = pnh_.getNamespace();
  const auto report = [&name](bool error, const std::string& text) {
    if (ros::ok()) {
      if (error) {
        ROS_ERROR_STREAM(name << ": " << text);
      } else {
        ROS_INFO_STREAM(name << ": " << text);
      }
    } else {
      std::cerr << (error ? "[ERROR] " : "[ INFO] ") << name << ": " << text << std::endl;
    }
  };
  if (params_.save_on_shutdown) {
    const adaptive_mvs::PipelineStats stats = pipeline_->stats();
    // Nothing to keep from a node that never mapped or adapted: leave earlier files alone.
    try {
      if (stats.map.voxels > 0) {
        CreateParentDirectory(params_.map_path);
        pipeline_->SaveMap(params_.map_path);
        report(false, "saved the map (" + std::to_string(stats.map.voxels) + " voxels) to " +
                          params_.map_path);
      }
    } catch (const std::exception& e) {
      report(true, std::string("could not save the map on shutdown: ") + e.what());
    }
    try {
      // Version 0 = still the weights of model_path (no accepted update, no reset).
      if (stats.adaptation.weights_version > 0) {
        CreateParentDirectory(params_.weights_path);
        pipeline_->SaveWeights(params_.weights_path);
        report(false, "saved the adapted weights (version " +
                          std::to_string(stats.adaptation.weights_version) + ") to " +
                          params_.weights_path);
      }
    } catch (const std::exception& e) {
      report(true, std::string("could not save the weights on shutdown: ") + e.what());
    }
  }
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
  if (shutting_down_) return;
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++counters_.frames_received;
    if (!IsSupportedEncoding(image->encoding)) {
      ++counters_.frames_unsupported;
      const int64_t n = ++unsupported_encodings_[image->encoding];
      std::ostringstream message;
      message << pnh_.getNamespace() << ": refusing images with encoding '" << image->encoding
              << "' on " << camera_sub_.getTopic() << " (" << n
              << " so far); publish a camera image: " << SupportedEncodingsText();
      // The first image of each encoding is always named; repeats are throttled.
      if (n == 1) {
        ROS_WARN_STREAM(message.str());
      } else {
        ROS_WARN_STREAM_THROTTLE(kWarnPeriod, message.str());
      }
      return;
    }
  }
  const std::string frame_id =
      StripSlash(params_.camera_frame.empty() ? image->header.frame_id : params_.camera_frame);
  if (frame_id.empty()) {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++counters_.frames_rejected;
    last_input_error_ = "image without frame_id";
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                              << ": image without header.frame_id: set "
                                                 "~camera_frame to the camera's frame");
    return;
  }
  const ros::SteadyTime now = ros::SteadyTime::now();
  std::lock_guard<std::mutex> lock(pending_mutex_);
  // The queue stays bounded however long the pose is missing: the oldest frame goes first.
  pending_->Push({image, info, frame_id}, Ns(image->header.stamp), now.toSec(), pending_handlers_);
  ProcessPendingLocked(now);
}

void MappingNodeRos::PoseCallback(const geometry_msgs::PoseStampedConstPtr& msg) {
  AddPose(msg->header, msg->pose);
}

void MappingNodeRos::OdometryCallback(const nav_msgs::OdometryConstPtr& msg) {
  AddPose(msg->header, msg->pose.pose);
}

void MappingNodeRos::AddPose(const std_msgs::Header& header, const geometry_msgs::Pose& pose) {
  if (!header.frame_id.empty() && StripSlash(header.frame_id) != params_.world_frame) {
    ROS_WARN_STREAM_THROTTLE(
        kWarnPeriod, pnh_.getNamespace() << ": pose on " << pose_sub_.getTopic() << " is in frame '"
                                         << header.frame_id << "', not ~world_frame '"
                                         << params_.world_frame << "'; using it as given");
  }
  Eigen::Isometry3d T;
  try {
    T = PoseToIsometry(pose);
  } catch (const InputError& e) {
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                              << ": ignoring pose on " << pose_sub_.getTopic()
                                              << ": " << e.what());
    return;
  }
  std::lock_guard<std::mutex> lock(poses_mutex_);
  poses_->Add(Ns(header.stamp), T);  // a stamp back in time starts the history over
}

adaptive_mvs::PoseLookup MappingNodeRos::LookupPose(const std::string& frame_id,
                                                    const ros::Time& stamp) {
  using adaptive_mvs::PoseLookup;
  if (params_.pose_source == "tf") {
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
  std::lock_guard<std::mutex> lock(poses_mutex_);
  return poses_->Nearest(Ns(stamp), pose_sub_.getTopic());
}

adaptive_mvs::PoseWaitQueue<MappingNodeRos::PendingFrame>::Handlers
MappingNodeRos::PendingHandlers() {
  adaptive_mvs::PoseWaitQueue<PendingFrame>::Handlers h;
  h.send = [this](const PendingFrame& f, const Eigen::Isometry3d& T) { SendFrame(f, T); };
  h.out_of_order = [this](const PendingFrame& f) {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++counters_.frames_out_of_order;
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                              << ": dropping frame " << f.frame_id << "@"
                                              << StampText(f.image->header.stamp)
                                              << ": not newer than the last frame mapped (its "
                                                 "pose came after a newer frame's)");
  };
  h.dropped = [this](const PendingFrame& f, const std::string& why) {
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      ++counters_.frames_without_pose;
      last_input_error_ = why == "waiting queue full"
                              ? "more than ~max_frames_waiting_for_tf frames waited for a pose"
                              : "no pose for " + f.frame_id + ": " + why;
    }
    AddDroppedName(f.frame_id, f.image->header.stamp);
    if (!why.empty()) tf_drop_why_ = why;
  };
  h.clock_jumped_back = [this](adaptive_mvs::StampNs last, adaptive_mvs::StampNs now) {
    ROS_WARN_STREAM(pnh_.getNamespace()
                    << ": ROS time jumped back from " << StampText(FromNs(last)) << " to "
                    << StampText(FromNs(now))
                    << " (bag restarted?); mapping on into the same map (~clear_map empties it)");
  };
  return h;
}

void MappingNodeRos::ProcessPendingLocked(ros::SteadyTime now) {
  pending_->Process(now.toSec(), Ns(ros::Time::now()), pending_lookup_, pending_handlers_);
  // Throttled by hand: names collected while a warning is held back go into the next one.
  if (!tf_drop_names_.empty() &&
      (tf_drop_warned_.isZero() || (now - tf_drop_warned_).toSec() >= kWarnPeriod)) {
    ROS_WARN_STREAM(pnh_.getNamespace()
                    << ": dropped frame(s) without a pose in '" << params_.world_frame
                    << "' within ~tf_wait_timeout " << params_.tf_wait_timeout
                    << " s:" << tf_drop_names_
                    << (tf_drop_why_.empty() ? std::string() : " (" + tf_drop_why_ + ")") << "; "
                    << counters().frames_without_pose << " so far");
    tf_drop_names_.clear();
    tf_drop_why_.clear();
    tf_drop_warned_ = now;
  }
}

void MappingNodeRos::AddDroppedName(const std::string& frame_id, const ros::Time& stamp) {
  constexpr size_t kMaxNamesText = 300;  // a warning names the first frames, then "..."
  if (tf_drop_names_.size() < kMaxNamesText) {
    tf_drop_names_ += " " + frame_id + "@" + StampText(stamp);
  } else if (tf_drop_names_.compare(tf_drop_names_.size() - 4, 4, " ...") != 0) {
    tf_drop_names_ += " ...";
  }
}

void MappingNodeRos::SendFrame(const PendingFrame& pending, const Eigen::Isometry3d& T_world_cam) {
  try {
    const adaptive_mvs::Frame frame =
        MessagesToFrame(*pending.image, *pending.info, pending.frame_id,
                        pending.image->header.stamp.toSec(), T_world_cam);
    {
      std::lock_guard<std::mutex> lock(stamps_mutex_);
      stamps_[frame.stamp] = pending.image->header.stamp;
      while (stamps_.size() > kMaxStamps) stamps_.erase(stamps_.begin());
    }
    pipeline_->AddFrame(frame);
    WarnOfPipelineEvents();
  } catch (const std::exception& e) {
    // Bad input (InputError) never stops the node: it is counted and reported.
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++counters_.frames_rejected;
    last_input_error_ = e.what();
    ROS_WARN_STREAM_THROTTLE(kWarnPeriod, pnh_.getNamespace()
                                              << ": refusing frame " << pending.frame_id << "@"
                                              << StampText(pending.image->header.stamp) << ": "
                                              << e.what());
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
  if (!pending_->empty() || !tf_drop_names_.empty()) ProcessPendingLocked(ros::SteadyTime::now());
}

// ---------------------------------------------------------------------------------------------
// Output

ros::Time MappingNodeRos::OriginalStamp(double stamp) const {
  std::lock_guard<std::mutex> lock(stamps_mutex_);
  const auto it = stamps_.find(stamp);
  if (it != stamps_.end()) return it->second;
  ros::Time t;
  t.fromSec(stamp);
  return t;
}

void MappingNodeRos::OnOutput(const adaptive_mvs::KeyframeOutput& output) {
  if (shutting_down_) return;
  try {
    std_msgs::Header header;
    header.stamp = OriginalStamp(output.stamp);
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
  const adaptive_mvs::PipelineStats s = pipeline_->stats();
  const Counters c = counters();
  adaptive_mvs::AdaptationStatus msg;
  msg.header.stamp = ros::Time::now();
  msg.header.frame_id = params_.world_frame;
  const auto& a = s.adaptation;
  msg.state = a.state;
  msg.enabled = pipeline_->adaptation_enabled();
  msg.steps = U32(a.steps);
  msg.accepted_updates = U32(a.accepted_updates);
  msg.rejected_updates = U32(a.rejected_updates);
  msg.rejected_inconsistent = U32(a.rejected_inconsistent);
  msg.rollbacks = U32(a.rollbacks);
  msg.reverts = U32(a.reverts);
  msg.dropped_steps = U32(a.dropped_steps);
  msg.pending_steps = U32(a.pending_steps);
  msg.loss = a.loss;
  msg.loss_running = a.loss_running;
  msg.holdout_error_serving = a.holdout_error_serving;
  msg.holdout_error_candidate = a.holdout_error_candidate;
  msg.holdout_gain_t = a.holdout_gain_t;
  msg.learning_rate = a.lr;
  msg.replay_size = U32(a.replay_size);
  msg.holdout_windows = U32(a.holdout_windows);
  msg.weights_version = U32(a.weights_version);
  msg.adaptation_ms = a.last_step_ms;
  msg.mean_adaptation_ms = a.mean_step_ms;
  msg.last_event = a.last_event;
  msg.frames_received = U32(c.frames_received);
  msg.frames_unsupported = U32(c.frames_unsupported);
  msg.frames_without_pose = U32(c.frames_without_pose);
  msg.frames_rejected = U32(c.frames_rejected + c.frames_out_of_order + s.frames_rejected);
  msg.keyframes = U32(s.keyframes);
  msg.keyframes_dropped = U32(s.keyframes_dropped);
  msg.pose_jumps = U32(s.pose_jumps);
  msg.last_pose_jump = s.last_pose_jump;
  msg.inferences = U32(s.inferences);
  msg.inference_ms = s.last_inference_ms;
  msg.mean_inference_ms = s.mean_inference_ms;
  msg.map_voxels = U32(static_cast<int64_t>(s.map.voxels));
  status_pub_.publish(msg);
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

void MappingNodeRos::DiagnosticsTimerCallback(const ros::SteadyTimerEvent&) {
  if (shutting_down_) return;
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

  const std::string name = ros::this_node::getName() == pnh_.getNamespace()
                               ? pnh_.getNamespace()
                               : ros::this_node::getName() + " " + pnh_.getNamespace();
  diagnostic_msgs::DiagnosticArray array;
  array.header.stamp = ros::Time::now();
  for (const adaptive_mvs::HealthEntry& e : adaptive_mvs::AssessHealth(in)) {
    diagnostic_msgs::DiagnosticStatus st;
    st.name = name + ": " + e.part;
    st.hardware_id = e.hardware_id;
    st.level = static_cast<uint8_t>(e.level);  // OK 0, WARN 1, ERROR 2 as in the message
    st.message = e.message;
    for (const auto& [key, value] : e.values) st.values.push_back(Kv(key, value));
    array.status.push_back(st);
  }
  diagnostics_pub_.publish(array);
}

// ---------------------------------------------------------------------------------------------
// Services: failures are answered (success false, message), never thrown at the caller.

bool MappingNodeRos::SaveMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  if (pipeline_->stats().map.voxels == 0) {
    // Right after a start or ~clear_map: an empty map must not replace a map saved earlier.
    res.success = false;
    res.message =
        "the map holds no points yet (nothing fused since the start or the last "
        "~clear_map): nothing saved, " +
        params_.map_path + " left as it was";
    ROS_WARN_STREAM(ros::this_node::getName() << ": " << res.message);
    return true;
  }
  try {
    CreateParentDirectory(params_.map_path);
    pipeline_->SaveMap(params_.map_path);
    res.success = true;
    res.message = "saved the map (" + std::to_string(pipeline_->stats().map.voxels) +
                  " voxels) to " + params_.map_path;
    RecordSave("");
  } catch (const std::exception& e) {
    res.success = false;
    res.message = std::string("could not save the map: ") + e.what();
    RecordSave(res.message);
  }
  return true;
}

bool MappingNodeRos::SaveWeights(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  try {
    CreateParentDirectory(params_.weights_path);
    pipeline_->SaveWeights(params_.weights_path);
    res.success = true;
    res.message = "saved the serving weights (version " +
                  std::to_string(pipeline_->stats().adaptation.weights_version) + ") to " +
                  params_.weights_path;
    RecordSave("");
  } catch (const std::exception& e) {
    res.success = false;
    res.message = std::string("could not save the weights: ") + e.what();
    RecordSave(res.message);
  }
  return true;
}

void MappingNodeRos::RecordSave(const std::string& error) {
  if (!error.empty()) ROS_ERROR_STREAM(ros::this_node::getName() << ": " << error);
  std::lock_guard<std::mutex> lock(counters_mutex_);
  if (!error.empty()) ++counters_.saves_failed;
  last_save_error_ = error;  // empty again after a save that worked
}

bool MappingNodeRos::ResetAdaptation(std_srvs::Trigger::Request&,
                                     std_srvs::Trigger::Response& res) {
  try {
    pipeline_->ResetAdaptation();
    res.success = true;
    res.message = "adaptation reset to the weights of " + pipeline_->config().model_path;
  } catch (const std::exception& e) {
    res.success = false;
    res.message = std::string("could not reset the adaptation: ") + e.what();
  }
  status_dirty_ = true;
  return true;
}

bool MappingNodeRos::ClearMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  try {
    pipeline_->ClearMap();
    res.success = true;
    res.message = "map cleared";
  } catch (const std::exception& e) {
    res.success = false;
    res.message = std::string("could not clear the map: ") + e.what();
  }
  map_changed_ = true;
  return true;
}

bool MappingNodeRos::SetAdaptation(std_srvs::SetBool::Request& req,
                                   std_srvs::SetBool::Response& res) {
  try {
    pipeline_->SetAdaptationEnabled(req.data);
    res.success = true;
    res.message = req.data ? "adaptation on" : "adaptation paused";
  } catch (const std::exception& e) {
    res.success = false;
    res.message = std::string("could not switch the adaptation: ") + e.what();
  }
  status_dirty_ = true;
  return true;
}

}  // namespace adaptive_mvs_ros
