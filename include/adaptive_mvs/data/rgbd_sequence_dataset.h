// RGB-D sequences in the Microsoft 7-Scenes layout, one sequence per folder:
//   frame-NNNNNN.color.jpg | frame-NNNNNN.color.png   8-bit colour
//   frame-NNNNNN.depth.png                            16-bit depth (mm; 0 and 65535 = invalid)
//   frame-NNNNNN.pose.txt                             4x4 camera-to-world, row-major
//   camera-intrinsics.txt                             3x3 K of the DEPTH camera
//
// Every RgbdOptions::reference_stride-th used frame is a reference; its sources are the N
// frames with the highest PoseScore (at the reference's median GT depth, or
// RgbdOptions::scene_depth) among the used frames min_frame_gap..max_frame_gap frame numbers
// away. When the colour camera's intrinsics differ from the depth camera's (7-Scenes: colour
// 525/320/240, depth 585/320/240), images get the colour K and the GT depth is re-projected
// from the depth camera into the colour camera (z-buffered; both share the pose). Depth range:
// the config's, else robust percentiles of the reference's GT depth widened by a margin.
//
// Indexing reads the poses and, unless scene_depth and a depth range are configured, the
// depth image of every reference (a few ms each).
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

class RgbdSequenceDataset : public MultiViewDataset {
 public:
  // Throws InputError if the folder has no camera-intrinsics.txt or no usable frame.
  RgbdSequenceDataset(const std::string& dir, const DatasetConfig& config = {});

  std::string format() const override { return "rgbd"; }
  size_t size() const override { return samples_.size(); }
  MultiViewSample Load(size_t i) const override;  // thread-safe
  std::string SampleName(size_t i) const override;
  std::vector<std::string> scenes() const override { return {name_}; }
  std::string Describe() const override;

  const PinholeCamera& color_camera() const { return color_camera_; }
  const PinholeCamera& depth_camera() const { return depth_camera_; }
  // Frame numbers of the frames in use (after range, stride and pose checks).
  std::vector<int> frame_ids() const;

 private:
  struct Frame {
    int id = 0;
    std::string color_path, depth_path, pose_path;
    Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  };
  struct Sample {
    std::vector<int> frames;  // indices into frames_, reference first
    double depth_min = 0, depth_max = 0;
  };
  cv::Mat LoadDepthAtColor(const Frame& frame) const;

  std::string dir_, name_;
  DatasetConfig config_;
  PinholeCamera depth_camera_, color_camera_;
  bool reproject_ = false;
  std::vector<Frame> frames_;
  std::vector<Sample> samples_;
};

// 16-bit depth PNG -> CV_32FC1 metres; 0 and 65535 (both "no measurement") become 0.
// Throws InputError naming the file if it is missing, unreadable or not 16-bit single channel.
cv::Mat ReadDepthPng16(const std::string& path, double units_per_metre = 1000.0);
// 4x4 row-major matrix of 16 numbers (a pose file); throws InputError naming the file.
Eigen::Matrix4d ReadMatrix4File(const std::string& path);
// 3x3 row-major K of 9 numbers (camera-intrinsics.txt); throws InputError naming the file.
Eigen::Matrix3d ReadMatrix3File(const std::string& path);

// Re-projects a depth map (0 = invalid) from camera `from` into camera `to`, where T_to_from
// maps `from` camera coordinates into `to`'s. Each source pixel covers its footprint in the
// target image, so neither magnification nor minification leaves holes; where several land on
// one pixel the nearest wins. Returns CV_32FC1 of to's size.
cv::Mat ReprojectDepth(const cv::Mat& depth, const PinholeCamera& from, const PinholeCamera& to,
                       const Eigen::Isometry3d& T_to_from = Eigen::Isometry3d::Identity());

}  // namespace adaptive_mvs
