// One training / inference example: a reference view plus N source views.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

struct ViewData {
  int id = -1;             // view / frame index within its scene
  std::string image_path;  // where the image came from (for messages)
  cv::Mat image;           // CV_32FC3, RGB, values in [0, 1]
  PinholeCamera camera;    // intrinsics at image resolution
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};

struct MultiViewSample {
  std::string scene;                     // scan / scene / sequence name
  std::string name;                      // unique, human readable: "<scene>/ref <id>"
  std::vector<ViewData> views;           // views[0] is the reference, then the sources, best first
  std::vector<double> depth_hypotheses;  // increasing, for the reference view
  double depth_min = 0, depth_max = 0;   // = front / back of depth_hypotheses
  // Optional ground truth for the reference view: CV_32FC1 depth (0 = invalid) and CV_8UC1 mask
  // (255 = valid). It may be at a lower resolution than the image (MVSNet's DTU training depths
  // are 1/4 size); its intrinsics are then the reference camera ScaledForStride(image / depth
  // size ratio): MVSNet's convention, where depth pixel j sits on image pixel ratio * j.
  cv::Mat depth_gt;
  cv::Mat mask_gt;

  const ViewData& reference() const { return views.front(); }
  int num_sources() const { return static_cast<int>(views.size()) - 1; }
  bool has_depth_gt() const { return !depth_gt.empty(); }
};

}  // namespace adaptive_mvs
