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
#include <utility>
#include <vector>

#include "adaptive_mvs/data/frame_sequence_dataset.h"

namespace adaptive_mvs {

class RgbdSequenceDataset : public FrameSequenceDataset {
 public:
  // Throws InputError if the folder has no camera-intrinsics.txt or no usable frame.
  RgbdSequenceDataset(const std::string& dir, const DatasetConfig& config = {});

  std::string format() const override { return "rgbd"; }
  std::string Describe() const override;

 private:
  // (number, digits as written) of every frame-NNNNNN.pose.txt in range and stride, in order;
  // throws InputError when there is none.
  std::vector<std::pair<int, std::string>> ListFrames(const std::string& dir) const;
  // The frames with a colour image and a valid pose (the others are Skip()ped); throws
  // InputError when none is left.
  void AddFrames(const std::string& dir, const std::vector<std::pair<int, std::string>>& ids);
  // The depth camera (K_depth at the depth images' size) and the colour camera (the given
  // colour intrinsics, with re-projection, else K_depth when the sizes agree).
  void SetCameras(const std::string& dir, const Eigen::Matrix3d& K_depth,
                  const std::string& intrinsics_path);
};

// 4x4 row-major matrix of 16 numbers (a pose file); throws InputError naming the file.
Eigen::Matrix4d ReadMatrix4File(const std::string& path);
// 3x3 row-major K of 9 numbers (camera-intrinsics.txt); throws InputError naming the file.
Eigen::Matrix3d ReadMatrix3File(const std::string& path);

}  // namespace adaptive_mvs
