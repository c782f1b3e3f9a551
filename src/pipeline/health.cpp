#include "adaptive_mvs/pipeline/health.h"

#include <sstream>

namespace adaptive_mvs {
namespace {

template <typename T>
std::pair<std::string, std::string> Kv(const std::string& key, const T& value) {
  std::ostringstream s;
  s << value;
  return {key, s.str()};
}

HealthEntry Input(const HealthInputs& in) {
  const NodeInputCounters& c = in.counters;
  const NodeInputCounters& last = in.last_counters;
  const PipelineStats& s = in.stats;
  HealthEntry e;
  e.part = "input";
  e.hardware_id = in.image_topic;
  const int64_t received = c.frames_received - last.frames_received;
  const int64_t unsupported = c.frames_unsupported - last.frames_unsupported;
  const int64_t no_pose = c.frames_without_pose - last.frames_without_pose;
  const int64_t rejected = c.frames_rejected - last.frames_rejected + c.frames_out_of_order -
                           last.frames_out_of_order + s.frames_rejected -
                           in.last_stats.frames_rejected;
  std::vector<std::string> problems;
  if (unsupported > 0)
    problems.push_back("unsupported encoding (" + in.unsupported_encodings + ")");
  if (no_pose > 0) problems.push_back(std::to_string(no_pose) + " frame(s) without pose");
  if (rejected > 0) problems.push_back(std::to_string(rejected) + " frame(s) refused");
  const int64_t jumps = s.pose_jumps - in.last_stats.pose_jumps;
  if (jumps > 0) problems.push_back(std::to_string(jumps) + " " + s.last_pose_jump);
  e.message = "receiving images";
  if (received == 0) {
    e.level = HealthLevel::kWarn;
    e.message = "no images on " + in.image_topic;
  } else if (!problems.empty()) {
    const bool none_used = unsupported + no_pose + rejected >= received;
    e.level = none_used ? HealthLevel::kError : HealthLevel::kWarn;
    e.message.clear();
    for (const auto& p : problems) e.message += (e.message.empty() ? "" : "; ") + p;
  }
  e.values = {Kv("frames_received", c.frames_received),
              Kv("frames_unsupported", c.frames_unsupported),
              Kv("unsupported_encodings", in.unsupported_encodings),
              Kv("frames_without_pose", c.frames_without_pose),
              Kv("frames_waiting_for_pose", in.frames_waiting_for_pose),
              Kv("frames_rejected", c.frames_rejected + s.frames_rejected),
              Kv("frames_out_of_order", c.frames_out_of_order),
              Kv("pose_jumps", s.pose_jumps),
              Kv("last_pose_jump", s.last_pose_jump),
              Kv("last_input_error", in.last_input_error),
              Kv("pose_source", in.pose_source),
              Kv("world_frame", in.world_frame)};
  return e;
}

HealthEntry Inference(const HealthInputs& in) {
  const PipelineStats& s = in.stats;
  const PipelineStats& last = in.last_stats;
  HealthEntry e;
  e.part = "inference";
  e.hardware_id = in.device;
  const int64_t dropped = s.keyframes_dropped - last.keyframes_dropped;
  e.message = std::to_string(s.inferences) + " keyframe(s) inferred";
  if (s.keyframes_withheld > 0) {
    e.message += ", " + std::to_string(s.keyframes_withheld) + " withheld (no parallax)";
  }
  if (!s.last_error.empty() && s.last_error != last.last_error) {
    e.level = HealthLevel::kError;
    e.message = "inference failed: " + s.last_error;
  } else if (dropped > 0) {
    e.level = HealthLevel::kWarn;
    e.message = std::to_string(dropped) +
                " keyframe(s) dropped: inference is slower than the keyframe rate (lower "
                "max_input_width/height or num_depths, or raise keyframe_min_translation)";
  }
  e.values = {
      Kv("device", in.device),
      Kv("input_size", in.input_size),
      Kv("keyframes", s.keyframes),
      Kv("keyframes_dropped", s.keyframes_dropped),
      Kv("keyframes_without_neighbours", s.keyframes_without_neighbours),
      Kv("keyframes_withheld", s.keyframes_withheld),
      Kv("last_withheld", s.last_withheld),
      Kv("depth_range", std::to_string(s.last_depth_min) + ".." + std::to_string(s.last_depth_max) +
                            " m (" + s.last_depth_range_source + ")"),
      Kv("depth_ranges_fitted", s.ranges_fitted),
      Kv("depth_ranges_wide", s.ranges_wide),
      Kv("inferences", s.inferences),
      Kv("queued", s.queued),
      Kv("last_inference_ms", s.last_inference_ms),
      Kv("mean_inference_ms", s.mean_inference_ms),
      Kv("weights_version", s.weights_version),
      Kv("last_error", s.last_error)};
  return e;
}

HealthEntry Adaptation(const HealthInputs& in) {
  const auto& a = in.stats.adaptation;
  HealthEntry e;
  e.part = "adaptation";
  e.hardware_id = in.device;
  const int64_t rollbacks = a.rollbacks - in.last_stats.adaptation.rollbacks;
  // A revert since the last report: the adapted weights did worse than the initial ones.
  const int64_t reverts = a.reverts - in.last_stats.adaptation.reverts;
  e.level = (rollbacks > 0 || reverts > 0 || a.state == "rolled-back") ? HealthLevel::kWarn
                                                                       : HealthLevel::kOk;
  e.message = a.state + (a.last_event.empty() ? std::string() : ": " + a.last_event);
  e.values = {Kv("state", a.state),
              Kv("enabled", in.adaptation_enabled ? "true" : "false"),
              Kv("steps", a.steps),
              Kv("accepted_updates", a.accepted_updates),
              Kv("rejected_updates", a.rejected_updates),
              Kv("rejected_inconsistent", a.rejected_inconsistent),
              Kv("rollbacks", a.rollbacks),
              Kv("reverts", a.reverts),
              Kv("dropped_steps", a.dropped_steps),
              Kv("loss", a.loss),
              Kv("loss_running", a.loss_running),
              Kv("learning_rate", a.lr),
              Kv("replay_size", a.replay_size),
              Kv("mean_step_ms", a.mean_step_ms),
              Kv("weights_version", a.weights_version)};
  return e;
}

HealthEntry Map(const HealthInputs& in) {
  const auto& m = in.stats.map;
  HealthEntry e;
  e.part = "map";
  e.hardware_id = in.world_frame;
  e.message = std::to_string(m.voxels) + " voxels";
  e.values = {Kv("voxels", m.voxels), Kv("keyframes", m.keyframes),
              Kv("points_integrated", m.points_integrated),
              Kv("evicted_by_count", m.evicted_by_count),
              Kv("evicted_by_radius", m.evicted_by_radius)};
  return e;
}

// ERROR while the last save failed (a full disk, a path that cannot be written), so that the
// operator frees space before the map is needed.
HealthEntry Storage(const HealthInputs& in) {
  HealthEntry e;
  e.part = "storage";
  e.hardware_id = in.map_path;
  const int64_t failed = in.counters.saves_failed - in.last_counters.saves_failed;
  if (failed > 0) {
    e.level = HealthLevel::kError;
    e.message = in.last_save_error;
  } else if (!in.last_save_error.empty()) {
    e.level = HealthLevel::kWarn;
    e.message = "the last save failed: " + in.last_save_error;
  } else {
    e.message = in.counters.saves_failed > 0 ? "saving works again" : "no failed save";
  }
  e.values = {Kv("saves_failed", in.counters.saves_failed),
              Kv("last_save_error", in.last_save_error), Kv("map_path", in.map_path),
              Kv("weights_path", in.weights_path)};
  return e;
}

}  // namespace

std::vector<HealthEntry> AssessHealth(const HealthInputs& in) {
  return {Input(in), Inference(in), Adaptation(in), Map(in), Storage(in)};
}

}  // namespace adaptive_mvs
