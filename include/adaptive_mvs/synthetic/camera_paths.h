// Camera trajectories for synthetic sequences. Every pose is T_world_cam with the camera frame
// x right, y down, z forward; the world is z up. All paths are deterministic in their seed.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

namespace adaptive_mvs {

// Rings around an object at several elevations, every camera looking at `center` (the DTU
// capture: a robot arm on a partial sphere). Views are ordered ring by ring, alternating the
// direction of travel, so consecutive views are neighbours.
struct OrbitPathConfig {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 1.0;
  std::vector<double> elevations_deg = {20, 35, 50};
  double azimuth_start_deg = -100;
  double azimuth_span_deg = 200;  // 360 = full turntable
  int num_views = 49;             // spread over the rings in proportion to their circumference
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
};
std::vector<Eigen::Isometry3d> OrbitPath(const OrbitPathConfig& config);

// A person walking through a room with a camera in hand: the centre follows a smooth spline
// through random control points at walking speed, the gaze turns smoothly between random
// targets (held for a while, then slerped), and a small smooth shake is added.
struct HandheldPathConfig {
  Eigen::Vector3d region_min{-1, -1, 1.3};  // the camera centre stays in this box
  Eigen::Vector3d region_max{1, 1, 1.7};
  Eigen::Vector3d gaze_min{-2.5, -2, 0.3};  // gaze targets are drawn from this box
  Eigen::Vector3d gaze_max{2.5, 2, 2.0};
  double min_gaze_distance = 1.2;  // targets closer than this to the camera are redrawn
  double max_gaze_turn_deg = 70;   // ... and so are targets that need a faster turn than this
  int num_frames = 300;
  double frame_rate = 30;            // Hz
  double speed = 0.6;                // m/s: 2 cm between frames at 30 Hz
  double control_step = 0.8;         // m between spline control points
  double gaze_hold_s = 2.5;          // seconds per gaze target, half of it spent turning
  double shake_translation = 0.002;  // m, amplitude of the hand shake
  double shake_rotation_deg = 0.25;
  // Share of the gaze windows in which the person stands still: the camera centre stops while
  // the gaze holds and then turns to the next target (a pause, then a pure rotation).
  double stop_share = 0;
  uint64_t seed = 0;
};
std::vector<Eigen::Isometry3d> HandheldPath(const HandheldPathConfig& config);

// A ground robot: planar motion at a fixed camera height, driving forward towards waypoints in
// turn with a limited yaw rate (slowing down in sharp turns), the camera pitched slightly down
// with a small wobble from the ground. When the waypoints run out they are driven in reverse.
struct RobotPathConfig {
  std::vector<Eigen::Vector2d> waypoints;  // xy; at least one
  Eigen::Vector2d start = Eigen::Vector2d::Zero();
  double start_yaw_deg = 0;  // heading of +x = 0, counter-clockwise
  double camera_height = 0.5;
  int num_frames = 300;
  double frame_rate = 30;
  double speed = 0.8;            // m/s on straight stretches
  double max_yaw_rate_deg = 30;  // deg/s
  double waypoint_radius = 0.5;  // m: a waypoint counts as reached within this distance
  double pitch_deg = 4;          // downwards
  double pitch_wobble_deg = 0.6;
  double yaw_wobble_deg = 0.4;
  // Chance that the robot, on reaching a waypoint, stops and turns on the spot (60..180 degrees
  // at max_yaw_rate_deg, either way) before it drives on: a pure rotation.
  double spin_share = 0;
  uint64_t seed = 0;
};
std::vector<Eigen::Isometry3d> RobotPath(const RobotPathConfig& config);

}  // namespace adaptive_mvs
