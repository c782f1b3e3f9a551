// What the RGB-D sequence readers (7-Scenes layout: RgbdSequenceDataset; TUM RGB-D:
// TumRgbdDataset) share once a layout has been read into a list of posed frames: the choice of
// references and neighbours, the depth ranges, loading, and the depth-image helpers.
//
// Policy (RgbdOptions): every reference_stride-th used frame is a reference; its sources are
// the N frames with the highest PoseScore (at the reference's median GT depth, or
// RgbdOptions::scene_depth) among the used frames whose frame numbers are
// min_frame_gap..max_frame_gap away (and, with a parallax window, whose triangulation angle at
// the scene depth lies inside it). Depth range: the config's, else robust percentiles of the
// reference's GT depth widened by the config's margin.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

class FrameSequenceDataset : public MultiViewDataset {
 public:
  size_t size() const override { return samples_.size(); }
  MultiViewSample Load(size_t i) const override;  // thread-safe
  std::string SampleName(size_t i) const override;
  std::vector<std::string> scenes() const override { return {name_}; }

  const PinholeCamera& color_camera() const { return color_camera_; }
  const PinholeCamera& depth_camera() const { return depth_camera_; }
  // Frame numbers of the frames in use (after range, stride and per-format checks).
  std::vector<int> frame_ids() const;

 protected:
  struct Frame {
    int id = 0;  // frame number: neighbour gaps and the range options count in these
    std::string color_path, depth_path;
    Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  };

  // Throws InputError if `dir` is not a folder. The sequence is named after the folder.
  FrameSequenceDataset(const std::string& dir, const DatasetConfig& config,
                       double depth_units_per_metre);

  // Whether frame number `id` lies in RgbdOptions' first_frame..last_frame range and stride.
  bool FrameSelected(int id) const;
  // "first..last" of the configured frame range, for messages.
  std::string FrameRangeText() const;
  // Chooses references and sources among frames_ (the policy above), after the derived
  // constructor has filled frames_, color_camera_ and depth_camera_. References without enough
  // neighbours or depth are Skip()ped; throws InputError when none is left.
  void SelectReferences();
  // "; N reference(s) (every k), n source(s) within a..b frames" and the depth-range policy, the
  // part of Describe() the sequence readers share.
  std::string DescribeSelection() const;
  // " at a parallax of a..b degrees" when RgbdOptions set a parallax window, else "".
  std::string ParallaxText() const;

  std::string dir_, name_;
  DatasetConfig config_;
  double depth_units_per_metre_ = 1000;
  PinholeCamera depth_camera_, color_camera_;
  bool reproject_ = false;  // GT depth is re-projected from depth_camera_ into color_camera_
  std::vector<Frame> frames_;
  // When set (CV_32FC1, the colour image's size): every colour image is remapped through them
  // (bilinear) and the ground truth too (nearest), after any re-projection: undistortion.
  cv::Mat undistort_x_, undistort_y_;

 private:
  struct Sample {
    std::vector<int> frames;  // indices into frames_, reference first
    double depth_min = 0, depth_max = 0;
  };
  cv::Mat LoadDepthAtColor(const Frame& frame) const;

  std::vector<Sample> samples_;
};

// Sets to 0 (invalid) every pixel at or next to a depth jump of more than `threshold` (relative
// to the nearer depth) between 4-neighbours; threshold <= 0 leaves the map as it is.
void InvalidateDepthEdges(cv::Mat& depth, double threshold);

// Why an image file cannot be used ("<path> is missing", "<path> is empty (0 bytes)"), or ""
// when it exists and is not empty.
std::string ImageFileProblem(const std::string& path);

// 16-bit depth PNG -> CV_32FC1 metres (value / units_per_metre); 0 and 65535 (both "no
// measurement") become 0. Throws InputError naming the file if it is missing, unreadable or not
// 16-bit single channel.
cv::Mat ReadDepthPng16(const std::string& path, double units_per_metre = 1000.0);

// Re-projects a depth map (0 = invalid) from camera `from` into camera `to`, where T_to_from
// maps `from` camera coordinates into `to`'s. Each source pixel covers its footprint in the
// target image, so neither magnification nor minification leaves holes; where several land on
// one pixel the nearest wins. Returns CV_32FC1 of to's size.
cv::Mat ReprojectDepth(const cv::Mat& depth, const PinholeCamera& from, const PinholeCamera& to,
                       const Eigen::Isometry3d& T_to_from = Eigen::Isometry3d::Identity());

}  // namespace adaptive_mvs
