#!/usr/bin/env bash
# Fails if any file of the ROS-free core (everything under include/ and src/ outside a ros/
# folder) includes a ROS header. docs/MAPPING_PIPELINE.md.
set -euo pipefail
root=${1:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$root"
pattern='#include[[:space:]]*[<"](ros/|sensor_msgs/|std_msgs/|geometry_msgs/|nav_msgs/|cv_bridge/|tf2_ros/|tf2/|tf2_eigen/|image_transport/|pcl_conversions/|pcl_ros/|nodelet/|rosbag/|message_filters/)'
offenders=$(grep -rlE "$pattern" include src 2>/dev/null | grep -vE '(^|/)ros/' || true)
if [ -n "$offenders" ]; then
  echo "ROS headers included in the ROS-free core (move this code under a ros/ folder):"
  echo "$offenders"
  exit 1
fi
count=$(find include src -name '*.h' -o -name '*.cpp' | grep -vE '(^|/)ros/' | wc -l)
echo "core is ROS-free: checked $count files"
