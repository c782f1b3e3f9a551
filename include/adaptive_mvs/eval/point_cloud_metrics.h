// Point-cloud metrics against a ground-truth cloud, as the DTU evaluation defines them:
//   accuracy     = mean distance from each estimated point to its nearest ground-truth point,
//   completeness = mean distance from each ground-truth point to its nearest estimated point,
//   overall      = (accuracy + completeness) / 2,
// each averaged over the distances below `cap` only (DTU: 20 mm); and at each threshold t
//   precision = fraction of estimated points within t of the ground truth,
//   recall    = fraction of ground-truth points within t of the estimate,
//   F-score   = 2 P R / (P + R).
// Nearest neighbours come from PCL k-d trees (FLANN), queried on several threads.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "adaptive_mvs/eval/dtu_observability.h"

namespace adaptive_mvs {

struct PointCloudMetricsConfig {
  double cap = 20;                 // distances >= cap are left out of the means
  std::vector<double> thresholds;  // precision / recall / F thresholds (data units)
  double thin_spacing = 0;         // > 0: thin both clouds to this minimum spacing first
  int num_threads = 0;             // 0 = hardware concurrency
  // How errors name the clouds (their files, in amvs evaluate).
  std::string estimate_name = "estimate";
  std::string ground_truth_name = "ground truth";
  // Throws InputError("point cloud metrics config", ...).
  void Validate() const;
};

struct PointCloudMetrics {
  size_t est_points = 0, gt_points = 0;        // as given (finite points)
  size_t est_used = 0, gt_used = 0;            // after thinning and observability masks
  size_t est_below_cap = 0, gt_below_cap = 0;  // distances that enter the means
  double accuracy = 0, completeness = 0, overall = 0;
  double accuracy_median = 0, completeness_median = 0;  // over all distances, uncapped
  std::vector<double> precision, recall, fscore;        // one per threshold, fractions in [0, 1]
  double seconds_thinning = 0, seconds_trees = 0, seconds_queries = 0;
};

// Distance from each query point to its nearest point of `reference` (k-d tree). Throws
// InputError("point cloud", ...) if reference is empty.
std::vector<float> NearestDistances(const std::vector<Eigen::Vector3f>& reference,
                                    const std::vector<Eigen::Vector3f>& queries,
                                    int num_threads = 0, double* seconds_tree = nullptr);

// Non-finite points are dropped. Throws InputError for an empty cloud (naming which).
PointCloudMetrics EvaluatePointClouds(const std::vector<Eigen::Vector3f>& estimate,
                                      const std::vector<Eigen::Vector3f>& ground_truth,
                                      const PointCloudMetricsConfig& config,
                                      const DtuObservability* observability = nullptr);

}  // namespace adaptive_mvs
