#include "adaptive_mvs/fusion/incremental_map.h"

#include <algorithm>
#include <cmath>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/fusion/ply_io.h"

namespace adaptive_mvs {
namespace {

constexpr int kKeyBits = 21;
constexpr int64_t kKeyOffset = int64_t{1} << (kKeyBits - 1);
constexpr int64_t kKeyMask = (int64_t{1} << kKeyBits) - 1;

}  // namespace

const std::vector<ConfigField<IncrementalMapConfig>>& IncrementalMapConfigFields() {
  static const std::vector<ConfigField<IncrementalMapConfig>> fields = [] {
    using M = IncrementalMapConfig;
    std::vector<ConfigField<IncrementalMapConfig>> f;
    f.push_back(
        MakeConfigField("map_voxel_size", "voxel edge of the global map (m)", &M::voxel_size));
    f.push_back(
        MakeConfigField("map_max_voxels", "voxels kept at most (0 = unbounded)", &M::max_voxels));
    f.push_back(MakeConfigField("map_max_radius",
                                "voxels further from the camera are dropped (m, 0 = "
                                "off)",
                                &M::max_radius));
    f.push_back(MakeConfigField("map_min_observations", "voxels seen fewer times are not shown",
                                &M::min_observations));
    auto consistency_field = [&](const std::string& name, const std::string& help, auto member) {
      f.push_back(MakeNestedConfigField(name, help, &M::consistency, member));
    };
    consistency_field("map_min_confidence", "map: keep pixels with confidence above this",
                      &ConsistencyConfig::min_confidence);
    consistency_field("map_min_consistent_views", "map: agreeing neighbour depth maps needed",
                      &ConsistencyConfig::min_consistent_views);
    consistency_field("map_max_reprojection_px", "map: consistency, reprojection error (px)",
                      &ConsistencyConfig::max_reprojection_px);
    consistency_field("map_max_relative_depth", "map: consistency, relative depth difference",
                      &ConsistencyConfig::max_relative_depth);
    return f;
  }();
  return fields;
}

void IncrementalMapConfig::Validate() const {
  ConfigFieldNamer name(IncrementalMapConfigFields(), *this);
  name.AddName(eviction_target, "eviction_target");  // set in code only, not a map_* field
  RequireField(voxel_size > 0 && std::isfinite(voxel_size), name(voxel_size),
               "must be > 0, got " + std::to_string(voxel_size));
  RequireField(max_radius >= 0 && std::isfinite(max_radius), name(max_radius),
               "must be >= 0 (0 = unbounded), got " + std::to_string(max_radius));
  RequireField(eviction_target > 0 && eviction_target <= 1, name(eviction_target),
               "must be in (0, 1], got " + std::to_string(eviction_target));
  RequireField(min_observations >= 1, name(min_observations),
               "must be >= 1, got " + std::to_string(min_observations));
  consistency.Validate(name);
}

IncrementalMap::IncrementalMap(Config config) : config_(std::move(config)) { config_.Validate(); }

bool IncrementalMap::Key(const Eigen::Vector3f& p, uint64_t* key) const {
  uint64_t k = 0;
  for (int a = 0; a < 3; ++a) {
    const double c = std::floor(p[a] / config_.voxel_size);
    if (!(std::abs(c) < static_cast<double>(kKeyOffset))) return false;
    const int64_t i = static_cast<int64_t>(c) + kKeyOffset;
    k |= static_cast<uint64_t>(i & kKeyMask) << (kKeyBits * a);
  }
  *key = k;
  return true;
}

IntegrationResult IncrementalMap::Integrate(const DepthView& keyframe,
                                            const std::vector<const DepthView*>& neighbours) {
  // The expensive part, outside the lock: snapshots and other integrations keep running.
  const ConsistencyResult consistency = CheckConsistency(keyframe, neighbours, config_.consistency);
  PointCloud points;
  AppendFusedPoints(keyframe, consistency, &points);
  const Eigen::Vector3d center = keyframe.T_world_cam.translation();
  std::lock_guard<std::mutex> lock(mutex_);
  IntegrationResult result = MergeLocked(points, center);
  result.valid_pixels = consistency.valid_pixels;
  result.kept_pixels = consistency.kept_pixels;
  return result;
}

IntegrationResult IncrementalMap::IntegratePoints(const PointCloud& points,
                                                  const Eigen::Vector3d& camera_center) {
  points.CheckConsistent("IntegratePoints");
  std::lock_guard<std::mutex> lock(mutex_);
  IntegrationResult result = MergeLocked(points, camera_center);
  result.valid_pixels = result.kept_pixels = static_cast<long long>(points.size());
  return result;
}

IntegrationResult IncrementalMap::MergeLocked(const PointCloud& points,
                                              const Eigen::Vector3d& camera_center) {
  IntegrationResult result;
  const int64_t frame = ++stats_.keyframes;
  const Eigen::Vector3f center = camera_center.cast<float>();
  const float radius2 = static_cast<float>(config_.max_radius * config_.max_radius);
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f& p = points.points[i];
    if (!p.allFinite()) continue;
    if (config_.max_radius > 0 && (p - center).squaredNorm() > radius2) continue;
    uint64_t key;
    if (!Key(p, &key)) {
      ++stats_.out_of_range_points;
      continue;
    }
    auto [it, inserted] = voxels_.try_emplace(key);
    Voxel& v = it->second;
    if (inserted) ++result.new_voxels;
    const float w = 1.0f / static_cast<float>(++v.observations);
    v.mean += (p - v.mean) * w;
    const Rgb8 c = points.has_colors() ? points.colors[i] : Rgb8{128, 128, 128};
    v.color += (Eigen::Vector3f(c[0], c[1], c[2]) - v.color) * w;
    const float conf = points.has_confidence() ? points.confidence[i] : 1.f;
    v.confidence += (conf - v.confidence) * w;
    v.last_keyframe = frame;
    ++stats_.points_integrated;
  }

  if (config_.max_radius > 0) {
    for (auto it = voxels_.begin(); it != voxels_.end();) {
      if ((it->second.mean - center).squaredNorm() > radius2) {
        it = voxels_.erase(it);
        ++stats_.evicted_by_radius;
        ++result.evicted;
      } else {
        ++it;
      }
    }
  }
  if (config_.max_voxels > 0 && voxels_.size() > config_.max_voxels) {
    const size_t target = std::max<size_t>(
        1, static_cast<size_t>(std::floor(config_.eviction_target * config_.max_voxels)));
    const size_t remove = voxels_.size() - target;
    // Oldest first; among voxels of the same keyframe, the farthest from the camera first.
    struct Candidate {
      int64_t last;
      float distance2;
      uint64_t key;
    };
    std::vector<Candidate> candidates;
    candidates.reserve(voxels_.size());
    for (const auto& [key, v] : voxels_) {
      candidates.push_back({v.last_keyframe, (v.mean - center).squaredNorm(), key});
    }
    auto older = [](const Candidate& a, const Candidate& b) {
      return a.last != b.last ? a.last < b.last : a.distance2 > b.distance2;
    };
    std::nth_element(candidates.begin(), candidates.begin() + (remove - 1), candidates.end(),
                     older);
    for (size_t i = 0; i < remove; ++i) voxels_.erase(candidates[i].key);
    stats_.evicted_by_count += static_cast<long long>(remove);
    result.evicted += static_cast<long long>(remove);
  }
  stats_.voxels = voxels_.size();
  return result;
}

PointCloud IncrementalMap::SnapshotPoints() const {
  std::lock_guard<std::mutex> lock(mutex_);
  PointCloud cloud;
  cloud.Reserve(voxels_.size());
  for (const auto& [key, v] : voxels_) {
    if (v.observations < config_.min_observations) continue;
    cloud.points.push_back(v.mean);
    cloud.colors.push_back({static_cast<uint8_t>(std::clamp(std::lround(v.color.x()), 0L, 255L)),
                            static_cast<uint8_t>(std::clamp(std::lround(v.color.y()), 0L, 255L)),
                            static_cast<uint8_t>(std::clamp(std::lround(v.color.z()), 0L, 255L))});
    cloud.confidence.push_back(v.confidence);
    cloud.num_views.push_back(v.observations);
  }
  return cloud;
}

pcl::PointCloud<pcl::PointXYZRGB>::Ptr IncrementalMap::Snapshot() const {
  return ToPcl(SnapshotPoints());
}

void IncrementalMap::SavePly(const std::string& path) const { WritePly(path, SnapshotPoints()); }

IncrementalMapStats IncrementalMap::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  IncrementalMapStats s = stats_;
  s.voxels = voxels_.size();
  return s;
}

void IncrementalMap::Clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  voxels_.clear();
  stats_ = {};
}

pcl::PointCloud<pcl::PointXYZRGB>::Ptr ToPcl(const PointCloud& cloud) {
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointXYZRGB>>();
  out->resize(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    pcl::PointXYZRGB& q = (*out)[i];
    q.x = cloud.points[i].x();
    q.y = cloud.points[i].y();
    q.z = cloud.points[i].z();
    const Rgb8 c = cloud.has_colors() ? cloud.colors[i] : Rgb8{128, 128, 128};
    q.r = c[0];
    q.g = c[1];
    q.b = c[2];
  }
  out->width = static_cast<uint32_t>(cloud.size());
  out->height = 1;
  out->is_dense = true;
  return out;
}

}  // namespace adaptive_mvs
