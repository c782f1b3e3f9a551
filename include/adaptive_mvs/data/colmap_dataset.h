// COLMAP text models: cameras.txt, images.txt, points3D.txt (`colmap model_converter
// --output_type TXT` writes them from the .bin files). Only undistorted pinhole cameras
// (PINHOLE, SIMPLE_PINHOLE) are accepted: run `colmap image_undistorter` first, then point at
// its output folder (images/ + sparse/) or at the model folder itself.
//
// COLMAP puts the centre of the top-left pixel at (0.5, 0.5); PinholeCamera puts it at (0, 0),
// so cx and cy are shifted by -0.5. images.txt poses are world-to-camera (quaternion QW QX QY QZ
// and translation). Sources: the N views with the highest TriangulationScore over the 3D points
// both observe. Depth range per reference: the config's, else robust percentiles of the depths
// of the 3D points it observes, widened by the config's depth_margin.
#pragma once

#include <Eigen/Geometry>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

struct ColmapCamera {
  int id = -1;
  std::string model;
  PinholeCamera camera;  // in PinholeCamera's pixel convention
};

struct ColmapImage {
  int id = -1;
  int camera_id = -1;
  std::string name;  // relative to the images folder
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  std::vector<long> point3d_ids;  // observed 3D points (POINT3D_ID != -1)
};

// Each throws InputError naming the file and line: missing file, bad field count or token,
// duplicate id, and (cameras) any camera model other than PINHOLE / SIMPLE_PINHOLE.
std::map<int, ColmapCamera> ReadColmapCameras(const std::string& path);
std::vector<ColmapImage> ReadColmapImages(const std::string& path);
std::unordered_map<long, Eigen::Vector3d> ReadColmapPoints3D(const std::string& path);

// The folder holding cameras.txt: `path` itself, path/sparse or path/sparse/0. Throws
// InputError saying what to run when only a binary model (or nothing) is there.
std::string FindColmapModel(const std::string& path);

class ColmapDataset : public MultiViewDataset {
 public:
  ColmapDataset(const std::string& path, const DatasetConfig& config = {});

  std::string format() const override { return "colmap"; }
  size_t size() const override { return samples_.size(); }
  MultiViewSample Load(size_t i) const override;  // thread-safe
  std::string SampleName(size_t i) const override;
  std::vector<std::string> scenes() const override { return {name_}; }
  std::string Describe() const override;

  const std::string& model_dir() const { return model_dir_; }
  const std::string& images_dir() const { return images_dir_; }

 private:
  struct Sample {
    std::vector<int> views;  // indices into images_
    double depth_min = 0, depth_max = 0;
  };
  // Whether each image can be used (the others are Skip()ped), with the point lists of the
  // usable ones made unique; fills `observers`: for every 3D point the images that observe it.
  std::vector<bool> IndexObservers(const std::unordered_map<long, Eigen::Vector3d>& points,
                                   std::unordered_map<long, std::vector<int>>* observers);
  // The 3D points reference r observes: per other image those it observes too, and the
  // depths of all in the reference's camera.
  void SharedPoints(size_t r, const std::unordered_map<long, Eigen::Vector3d>& points,
                    const std::unordered_map<long, std::vector<int>>& observers,
                    std::vector<std::vector<Eigen::Vector3d>>* shared,
                    std::vector<double>* depths) const;

  std::string model_dir_, images_dir_, name_;
  DatasetConfig config_;
  std::map<int, ColmapCamera> cameras_;
  std::vector<ColmapImage> images_;
  size_t num_points_ = 0;
  std::vector<Sample> samples_;
};

}  // namespace adaptive_mvs
