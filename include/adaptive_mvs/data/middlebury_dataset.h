// Middlebury multi-view sets (templeRing, dinoSparseRing, ...): one folder with the images and
// a `<name>_par.txt`: first line the number of images, then per image
//   name k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3
// with projection K [R | t] (world to camera). There is no GT depth.
//
// Sources: the N views with the highest PoseScore at the scene depth. Depth range: the
// config's; else the depth extent of MiddleburyOptions' bounding box in each camera (widened by
// the config's depth_margin); else the depth of the point closest to all optical axes (the
// object a ring of cameras looks at), +- convergence_relative_range of it.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"

namespace adaptive_mvs {

struct MiddleburyView {
  std::string name;  // image file name as in the par file
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};

// Throws InputError naming the file and line for a missing file, a wrong count, a line with the
// wrong number of fields, a non-numeric field or a rotation that is not one.
std::vector<MiddleburyView> ReadMiddleburyParFile(const std::string& path);

class MiddleburyDataset : public MultiViewDataset {
 public:
  // `path` is the *_par.txt file or the folder holding exactly one.
  MiddleburyDataset(const std::string& path, const DatasetConfig& config = {});

  std::string format() const override { return "middlebury"; }
  size_t size() const override { return samples_.size(); }
  MultiViewSample Load(size_t i) const override;  // thread-safe
  std::string SampleName(size_t i) const override;
  std::vector<std::string> scenes() const override { return {name_}; }
  std::string Describe() const override;

  // The point closest (least squares) to the optical axes of all views.
  const Eigen::Vector3d& convergence_point() const { return convergence_point_; }

 private:
  struct Sample {
    std::vector<int> views;
    double depth_min = 0, depth_max = 0;
  };
  // Whether each view's image can be used (the others are Skip()ped); sets the image size from
  // the first usable one. Throws InputError when none exists.
  std::vector<bool> FindUsableViews();
  // The depth range of reference r (from the bounding box, the convergence point or the
  // config's range) and the depth of the scene in it, for view selection; false (and Skip())
  // when the reference cannot be used.
  bool ReferenceDepthRange(size_t r, bool converges, const std::string& label, Sample* sample,
                           double* scene_depth);

  std::string par_path_, dir_, name_;
  DatasetConfig config_;
  std::vector<MiddleburyView> views_;
  int width_ = 0, height_ = 0;
  Eigen::Vector3d convergence_point_ = Eigen::Vector3d::Zero();
  std::vector<Sample> samples_;
};

}  // namespace adaptive_mvs
