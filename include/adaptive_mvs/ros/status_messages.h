// The mapping node's status as messages: ~adaptation (adaptive_mvs/AdaptationStatus) from the
// pipeline's and the node's counters, and /diagnostics from the health report. Pure
// conversions, testable without a master.
#pragma once

#include <adaptive_mvs/AdaptationStatus.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <ros/time.h>

#include <string>
#include <vector>

#include "adaptive_mvs/pipeline/health.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"

namespace adaptive_mvs_ros {

// Counts are clamped to [0, 2^32 - 1]. frames_rejected adds the node's rejected and
// out-of-order frames to the pipeline's.
adaptive_mvs::AdaptationStatus ToStatusMsg(const adaptive_mvs::PipelineStats& stats,
                                           const adaptive_mvs::NodeInputCounters& counters,
                                           bool adaptation_enabled, const ros::Time& stamp,
                                           const std::string& world_frame);

// One DiagnosticStatus per health entry, named "<name>: <part>" (OK 0, WARN 1, ERROR 2).
diagnostic_msgs::DiagnosticArray ToDiagnostics(const std::vector<adaptive_mvs::HealthEntry>& health,
                                               const std::string& name, const ros::Time& stamp);

}  // namespace adaptive_mvs_ros
