#include "adaptive_mvs/ros/status_messages.h"

#include <algorithm>
#include <cstdint>

namespace adaptive_mvs_ros {
namespace {

uint32_t U32(int64_t v) { return static_cast<uint32_t>(std::clamp<int64_t>(v, 0, UINT32_MAX)); }

void CopyAdaptation(const adaptive_mvs::AdaptationStats& a, adaptive_mvs::AdaptationStatus* msg) {
  msg->state = a.state;
  msg->steps = U32(a.steps);
  msg->accepted_updates = U32(a.accepted_updates);
  msg->rejected_updates = U32(a.rejected_updates);
  msg->rejected_inconsistent = U32(a.rejected_inconsistent);
  msg->rollbacks = U32(a.rollbacks);
  msg->reverts = U32(a.reverts);
  msg->dropped_steps = U32(a.dropped_steps);
  msg->pending_steps = U32(a.pending_steps);
  msg->loss = a.loss;
  msg->loss_running = a.loss_running;
  msg->holdout_error_serving = a.holdout_error_serving;
  msg->holdout_error_candidate = a.holdout_error_candidate;
  msg->holdout_gain_t = a.holdout_gain_t;
  msg->learning_rate = a.lr;
  msg->replay_size = U32(a.replay_size);
  msg->holdout_windows = U32(a.holdout_windows);
  msg->weights_version = U32(a.weights_version);
  msg->adaptation_ms = a.last_step_ms;
  msg->mean_adaptation_ms = a.mean_step_ms;
  msg->last_event = a.last_event;
}

}  // namespace

adaptive_mvs::AdaptationStatus ToStatusMsg(const adaptive_mvs::PipelineStats& s,
                                           const adaptive_mvs::NodeInputCounters& c,
                                           bool adaptation_enabled, const ros::Time& stamp,
                                           const std::string& world_frame) {
  adaptive_mvs::AdaptationStatus msg;
  msg.header.stamp = stamp;
  msg.header.frame_id = world_frame;
  msg.enabled = adaptation_enabled;
  CopyAdaptation(s.adaptation, &msg);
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
  return msg;
}

diagnostic_msgs::DiagnosticArray ToDiagnostics(const std::vector<adaptive_mvs::HealthEntry>& health,
                                               const std::string& name, const ros::Time& stamp) {
  diagnostic_msgs::DiagnosticArray array;
  array.header.stamp = stamp;
  for (const adaptive_mvs::HealthEntry& e : health) {
    diagnostic_msgs::DiagnosticStatus st;
    st.name = name + ": " + e.part;
    st.hardware_id = e.hardware_id;
    st.level = static_cast<uint8_t>(e.level);  // OK 0, WARN 1, ERROR 2 as in the message
    st.message = e.message;
    for (const auto& [key, value] : e.values) {
      diagnostic_msgs::KeyValue kv;
      kv.key = key;
      kv.value = value;
      st.values.push_back(kv);
    }
    array.status.push_back(st);
  }
  return array;
}

}  // namespace adaptive_mvs_ros
