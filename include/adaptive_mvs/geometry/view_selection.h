// Scores for choosing the neighbour (source) views of a reference view.
#pragma once

#include <Eigen/Geometry>
#include <utility>
#include <vector>

#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

struct ViewSelectionConfig {
  // Triangulation-angle prior of MVSNet / COLMAP: each shared point contributes
  // exp(-(theta - theta0)^2 / (2 sigma^2)), sigma = sigma1 below theta0 and sigma2 above.
  double theta0_deg = 5.0;
  double sigma1_deg = 1.0;
  double sigma2_deg = 10.0;
  // Pose-based score: views whose optical axes differ by more than this get score 0.
  double max_viewing_angle_deg = 70.0;
  // Views that triangulate the scene depth under this angle get score 0 (same centre).
  double min_triangulation_angle_deg = 0.5;
  // Grid of reference pixels (n x n) back-projected at the scene depth to measure overlap.
  int overlap_grid = 12;
};

// Triangulation-angle score from sparse 3D points seen by both views (world coordinates).
double TriangulationScore(const Eigen::Vector3d& center_ref, const Eigen::Vector3d& center_src,
                          const std::vector<Eigen::Vector3d>& shared_points,
                          const ViewSelectionConfig& config = {});

// How a source view sees the reference's scene: the reference's overlap_grid x overlap_grid
// pixels back-projected at `scene_depth`; `fraction` of them lie in front of the source and
// inside its image, and `mean_angle_deg` is their mean triangulation angle (0 when none is
// shared). Averaged over the shared part: for forward motion the angle at the image centre is
// zero whatever the baseline, while the periphery triangulates well.
struct ViewOverlap {
  double fraction = 0;
  double mean_angle_deg = 0;
};
ViewOverlap PoseOverlap(const PinholeCamera& cam_ref, const Eigen::Isometry3d& T_world_ref,
                        const PinholeCamera& cam_src, const Eigen::Isometry3d& T_world_src,
                        double scene_depth, int grid = 12);

// Pose-based score when there are no sparse points: the reference image is back-projected at
// `scene_depth`; score = (fraction of those points inside the source image, in front of it)
// x (triangulation-angle prior, as above, of the mean angle over the shared points)
// x (cosine fall-off of the viewing angle, 0 beyond max_viewing_angle_deg).
// In [0, 1]; 0 for identical poses.
double PoseScore(const PinholeCamera& cam_ref, const Eigen::Isometry3d& T_world_ref,
                 const PinholeCamera& cam_src, const Eigen::Isometry3d& T_world_src,
                 double scene_depth, const ViewSelectionConfig& config = {});

// Indices of the `n` highest positive scores, best first, skipping index `exclude`.
// Fewer than n are returned when fewer have a positive score.
std::vector<std::pair<int, double>> SelectTopViews(const std::vector<double>& scores, int n,
                                                   int exclude = -1);

}  // namespace adaptive_mvs
