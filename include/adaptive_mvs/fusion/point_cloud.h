// A coloured point cloud with the per-point attributes fusion produces, as plain arrays (no PCL
// in this header: the evaluator and the PLY reader use it for clouds of any origin).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace adaptive_mvs {

using Rgb8 = std::array<uint8_t, 3>;

// Structure of arrays. `points` is always filled; every other array is either empty (the
// attribute is absent) or exactly as long as `points`.
struct PointCloud {
  std::vector<Eigen::Vector3f> points;  // in the data's units (metres for our scans, mm for DTU)
  std::vector<Rgb8> colors;             // red, green, blue
  std::vector<float> confidence;        // network confidence in [0, 1] (1 for ground truth)
  std::vector<int32_t> num_views;       // agreeing neighbour views (fusion) / observations (map)

  size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  bool has_colors() const { return !colors.empty(); }
  bool has_confidence() const { return !confidence.empty(); }
  bool has_num_views() const { return !num_views.empty(); }

  void Reserve(size_t n);
  void Clear();
  // Appends all of `other`. An attribute that only one side has is kept, and the other side's
  // points get a neutral value for it (grey, confidence 1, 0 views).
  void Append(const PointCloud& other);
  // Throws InputError(source, ...) when an attribute array has the wrong length.
  void CheckConsistent(const std::string& source = "point cloud") const;
};

// Greedy thinning to a minimum spacing: walks the points in order and keeps a point only if no
// kept point lies within `min_spacing` of it (exact, via a hash grid of cell `min_spacing`).
// Returns the indices of the kept points, in order. min_spacing <= 0 keeps everything.
// Deterministic; DTU's MATLAB code does the same on a random permutation.
std::vector<size_t> ThinToMinSpacing(const std::vector<Eigen::Vector3f>& points,
                                     double min_spacing);
// The cloud restricted to `indices` (all attributes).
PointCloud SelectPoints(const PointCloud& cloud, const std::vector<size_t>& indices);

}  // namespace adaptive_mvs
