// The mapping node's health as a pure function of its counters: what /diagnostics says about
// input, inference, adaptation, map and storage, free of ROS (the node converts each entry to a
// diagnostic_msgs/DiagnosticStatus). Levels compare the counters with those of the previous
// report: a problem since then is WARN, or ERROR where nothing usable got through.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "adaptive_mvs/pipeline/mapping_pipeline.h"

namespace adaptive_mvs {

// What the node counts itself, before the pipeline (frames it could not hand over, saves).
struct NodeInputCounters {
  int64_t frames_received = 0;
  int64_t frames_unsupported = 0;
  int64_t frames_without_pose = 0;
  int64_t frames_rejected = 0;      // conversion or AddFrame refused the frame
  int64_t frames_out_of_order = 0;  // pose came after a newer frame was already used
  int64_t saves_failed = 0;         // ~save_map / ~save_weights / shutdown saves that failed
};

struct HealthInputs {
  NodeInputCounters counters, last_counters;  // now and at the previous report
  PipelineStats stats, last_stats;
  std::string unsupported_encodings;  // "yuv: 3, 32FC1: 1"
  std::string last_input_error;
  std::string last_save_error;  // of the last save; empty when it worked
  int64_t frames_waiting_for_pose = 0;
  bool adaptation_enabled = false;
  // Names for the report.
  std::string image_topic, pose_source, world_frame, device, input_size, map_path, weights_path;
};

enum class HealthLevel { kOk = 0, kWarn = 1, kError = 2 };

struct HealthEntry {
  std::string part;  // input | inference | adaptation | map | storage
  std::string hardware_id;
  HealthLevel level = HealthLevel::kOk;
  std::string message;
  std::vector<std::pair<std::string, std::string>> values;
};

// One entry per part, in the order above.
std::vector<HealthEntry> AssessHealth(const HealthInputs& in);

}  // namespace adaptive_mvs
