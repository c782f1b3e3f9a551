// The global map the mapping node grows one keyframe at a time: a voxel-hashed point map.
//
// Each keyframe's depth is first filtered by multi-view consistency against its neighbours'
// depths (CheckConsistency), the surviving pixels are back-projected, and each point is merged
// into the voxel that contains it: the voxel keeps the running mean of position, colour and
// confidence, the number of points merged (observations) and the keyframe that last touched it.
// Memory is bounded by `max_voxels` (least recently observed voxels are evicted first) and/or
// `max_radius` around the latest camera; every eviction is counted.
//
// Thread-safety: Integrate, Snapshot, SnapshotPoints, SavePly, stats and Clear may be called
// concurrently from any threads. Integrate does its expensive part (the consistency test and
// the back-projection) without holding the map's lock and then merges under it, so a snapshot
// always shows the map between two whole keyframes, never half of one, and never waits for a
// consistency test.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cstdint>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/fusion/depth_consistency.h"
#include "adaptive_mvs/fusion/point_cloud.h"

namespace adaptive_mvs {

struct IncrementalMapConfig {
  double voxel_size = 0.02;       // metres (data units)
  size_t max_voxels = 2'000'000;  // 0 = unbounded
  double max_radius = 0;          // metres around the latest camera centre; 0 = unbounded
  // When over max_voxels, evict down to this fraction of it, so that a full map does not pay a
  // pass over all voxels for every keyframe.
  double eviction_target = 0.9;
  int min_observations = 1;  // voxels with fewer are left out of snapshots
  // The online window usually has fewer neighbours than offline fusion: default 1.
  ConsistencyConfig consistency = [] {
    ConsistencyConfig c;
    c.min_consistent_views = 1;
    return c;
  }();

  // Throws InputError naming the bad field (map_* as in the pipeline's table).
  void Validate() const;
};

// The fields of IncrementalMapConfig (map_*, as the mapping pipeline reads them): YAML keys, flags,
// ROS parameters, and the names its Validate gives.
const std::vector<ConfigField<IncrementalMapConfig>>& IncrementalMapConfigFields();

struct IncrementalMapStats {
  size_t voxels = 0;
  long long keyframes = 0;
  long long points_integrated = 0;    // consistent points merged, all keyframes
  long long evicted_by_count = 0;     // voxels removed to respect max_voxels
  long long evicted_by_radius = 0;    // voxels removed to respect max_radius
  long long out_of_range_points = 0;  // points whose voxel index overflowed (|coord| too big)
};

struct IntegrationResult {
  long long valid_pixels = 0, kept_pixels = 0;
  long long new_voxels = 0, evicted = 0;
};

class IncrementalMap {
 public:
  using Config = IncrementalMapConfig;

  // Throws InputError for an invalid config.
  explicit IncrementalMap(Config config = {});

  // Integrates one keyframe (its depth at the camera's resolution, confidence optional) checked
  // against `neighbours` (the window's other depth maps with their cameras and poses).
  // Throws InputError for inconsistent inputs (sizes, types) before touching the map.
  // Thread-safe.
  IntegrationResult Integrate(const DepthView& keyframe,
                              const std::vector<const DepthView*>& neighbours);
  // Merges already fused world points (e.g. from offline fusion). Thread-safe.
  IntegrationResult IntegratePoints(const PointCloud& points, const Eigen::Vector3d& camera_center);

  // A copy of the map (voxels with >= min_observations). Thread-safe.
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr Snapshot() const;
  // The same with confidence and observation counts. Thread-safe.
  PointCloud SnapshotPoints() const;
  // SnapshotPoints() to a binary PLY, atomically. Thread-safe.
  void SavePly(const std::string& path) const;

  IncrementalMapStats stats() const;  // thread-safe
  const Config& config() const { return config_; }
  void Clear();  // thread-safe; keeps the counters' history at zero

 private:
  struct Voxel {
    Eigen::Vector3f mean = Eigen::Vector3f::Zero();
    Eigen::Vector3f color = Eigen::Vector3f::Zero();  // running mean, 0..255
    float confidence = 0;
    int32_t observations = 0;
    int64_t last_keyframe = 0;
  };

  bool Key(const Eigen::Vector3f& p, uint64_t* key) const;
  // Caller holds mutex_.
  IntegrationResult MergeLocked(const PointCloud& points, const Eigen::Vector3d& camera_center);

  Config config_;
  mutable std::mutex mutex_;
  std::unordered_map<uint64_t, Voxel> voxels_;
  IncrementalMapStats stats_;
};

// Our cloud as a PCL cloud. Colour-less clouds become grey.
pcl::PointCloud<pcl::PointXYZRGB>::Ptr ToPcl(const PointCloud& cloud);

}  // namespace adaptive_mvs
