// RGB-D sequences in the Microsoft 7-Scenes layout, one sequence per folder:
//   frame-NNNNNN.color.jpg | frame-NNNNNN.color.png   8-bit colour
//   frame-NNNNNN.depth.png                            16-bit depth (mm; 0 and 65535 = invalid)
//   frame-NNNNNN.pose.txt                             4x4 camera-to-world, row-major
//   camera-intrinsics.txt                             3x3 K of the DEPTH camera
//
// References, neighbours and depth ranges follow the policy of FrameSequenceDataset. When the
// colour camera's intrinsics differ from the depth camera's (7-Scenes: colour 525/320/240,
// depth 585/320/240), images get the colour K and the GT depth is re-projected from the depth
// camera into the colour camera (z-buffered; both share the pose).
//
// Indexing reads the poses and, unless scene_depth and a depth range are configured, the
// depth image of every reference (a few ms each).
#pragma once

#include <Eigen/Geometry>
#include <string>

#include "adaptive_mvs/data/frame_sequence_dataset.h"

namespace adaptive_mvs {

class RgbdSequenceDataset : public FrameSequenceDataset {
 public:
  // Throws InputError if the folder has no camera-intrinsics.txt or no usable frame.
  RgbdSequenceDataset(const std::string& dir, const DatasetConfig& config = {});

  std::string format() const override { return "rgbd"; }
  std::string Describe() const override;
};

// 4x4 row-major matrix of 16 numbers (a pose file); throws InputError naming the file.
Eigen::Matrix4d ReadMatrix4File(const std::string& path);
// 3x3 row-major K of 9 numbers (camera-intrinsics.txt); throws InputError naming the file.
Eigen::Matrix3d ReadMatrix3File(const std::string& path);

}  // namespace adaptive_mvs
