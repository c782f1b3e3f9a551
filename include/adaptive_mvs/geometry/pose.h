// Pose helpers on Eigen::Isometry3d. Naming: T_a_b maps coordinates in frame b to frame a;
// camera frames are x right, y down, z forward (optical axis).
#pragma once

#include <Eigen/Geometry>
#include <string>

namespace adaptive_mvs {

// Validates a 4x4 rigid transform (finite, bottom row 0 0 0 1, rotation orthonormal within
// `tolerance`, determinant +1) and returns it with the rotation re-orthonormalised.
// Throws InputError naming `source` otherwise.
Eigen::Isometry3d PoseFromMatrix(const Eigen::Matrix4d& M, const std::string& source = "",
                                 double tolerance = 1e-3);

// T_a_b = T_world_a^-1 * T_world_b.
Eigen::Isometry3d RelativePose(const Eigen::Isometry3d& T_world_a,
                               const Eigen::Isometry3d& T_world_b);

// Camera centre in world coordinates, and the optical axis (unit z of the camera) in world.
Eigen::Vector3d CameraCenter(const Eigen::Isometry3d& T_world_cam);
Eigen::Vector3d OpticalAxis(const Eigen::Isometry3d& T_world_cam);

// Distance between the camera centres.
double Baseline(const Eigen::Isometry3d& T_world_a, const Eigen::Isometry3d& T_world_b);
// Angle of the rotation part, radians in [0, pi].
double RotationAngle(const Eigen::Isometry3d& T);
// Angle between the optical axes, radians in [0, pi].
double ViewingAngle(const Eigen::Isometry3d& T_world_a, const Eigen::Isometry3d& T_world_b);

// Camera looking from `eye` at `target`; `up` is the world direction that should appear up in
// the image (the camera's -y). Throws InputError if eye == target or up is parallel to the view.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up);

// Geodesic interpolation: translation linear, rotation slerp; t in [0, 1].
Eigen::Isometry3d InterpolatePose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double t);

}  // namespace adaptive_mvs
