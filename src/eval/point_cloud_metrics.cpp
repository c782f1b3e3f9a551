#include "adaptive_mvs/eval/point_cloud_metrics.h"

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <thread>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/fusion/point_cloud.h"

namespace adaptive_mvs {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

int Threads(int requested) {
  const int n = requested > 0 ? requested : static_cast<int>(std::thread::hardware_concurrency());
  return std::max(1, n);
}

// The finite points (NaN / Inf ones are dropped). Coordinates beyond kMaxCoordinate are
// refused: squared distances overflow near 1.8e19 (every such outlier would count as a match)
// and the search tree fails near the float maximum; no metric map reaches them, a PLY read
// with the wrong endianness or type does.
constexpr float kMaxCoordinate = 1e7f;  // metres (or the cloud's unit)
std::vector<Eigen::Vector3f> Finite(const std::vector<Eigen::Vector3f>& points,
                                    const std::string& which) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(points.size());
  size_t far = 0;
  Eigen::Vector3f first_far = Eigen::Vector3f::Zero();
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    if (p.cwiseAbs().maxCoeff() > kMaxCoordinate) {
      if (far++ == 0) first_far = p;
      continue;
    }
    out.push_back(p);
  }
  if (far > 0) {
    std::ostringstream s;
    s << far << " of " << points.size() << " points lie beyond " << kMaxCoordinate
      << " in a coordinate (first: " << first_far.x() << " " << first_far.y() << " "
      << first_far.z() << "): not a metric point cloud (a PLY header with the wrong "
      << "endianness or type, or depth maps with absurd values); fix the file or remove them";
    throw InputError(which, s.str());
  }
  return out;
}

struct DirectionStats {
  double capped_mean = 0;
  size_t below_cap = 0;
  double median = 0;
  std::vector<double> within;  // fraction within each threshold
};

DirectionStats Summarise(std::vector<float> d, double cap, const std::vector<double>& thresholds) {
  DirectionStats s;
  double sum = 0;
  for (float v : d) {
    if (v < cap) {
      sum += v;
      ++s.below_cap;
    }
  }
  s.capped_mean = s.below_cap > 0 ? sum / s.below_cap : 0;
  for (double t : thresholds) {
    size_t n = 0;
    for (float v : d) n += v < t;
    s.within.push_back(d.empty() ? 0 : static_cast<double>(n) / d.size());
  }
  if (!d.empty()) {
    auto mid = d.begin() + d.size() / 2;
    std::nth_element(d.begin(), mid, d.end());
    s.median = *mid;
  }
  return s;
}

// Indices of `points` sorted along a Morton curve over their bounding box (10 bits per axis).
std::vector<uint32_t> MortonOrder(const std::vector<Eigen::Vector3f>& points) {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3f scale =
      (1023.f / (hi - lo).cwiseMax(Eigen::Vector3f::Constant(1e-20f)).array()).matrix();
  auto spread = [](uint32_t v) {  // 10 bits -> every third bit of 30
    v = (v | (v << 16)) & 0x030000FF;
    v = (v | (v << 8)) & 0x0300F00F;
    v = (v | (v << 4)) & 0x030C30C3;
    v = (v | (v << 2)) & 0x09249249;
    return v;
  };
  std::vector<std::pair<uint32_t, uint32_t>> keyed(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f q = (points[i] - lo).cwiseProduct(scale);
    const uint32_t x = static_cast<uint32_t>(std::clamp(q.x(), 0.f, 1023.f));
    const uint32_t y = static_cast<uint32_t>(std::clamp(q.y(), 0.f, 1023.f));
    const uint32_t z = static_cast<uint32_t>(std::clamp(q.z(), 0.f, 1023.f));
    keyed[i] = {spread(x) | (spread(y) << 1) | (spread(z) << 2), static_cast<uint32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<uint32_t> order(points.size());
  for (size_t i = 0; i < points.size(); ++i) order[i] = keyed[i].second;
  return order;
}

}  // namespace

void PointCloudMetricsConfig::Validate() const {
  const std::string src = "point cloud metrics config";
  if (!(cap > 0)) throw InputError(src, "--cap must be > 0, got " + std::to_string(cap));
  for (double t : thresholds) {
    if (!(t > 0) || !std::isfinite(t)) {
      throw InputError(src, "thresholds must be > 0, got " + std::to_string(t));
    }
  }
  if (!(thin_spacing >= 0) || !std::isfinite(thin_spacing)) {
    throw InputError(src,
                     "--thin must be >= 0 (0 = no thinning), got " + std::to_string(thin_spacing));
  }
  if (num_threads < 0) throw InputError(src, "--threads must be >= 0");
}

std::vector<float> NearestDistances(const std::vector<Eigen::Vector3f>& reference,
                                    const std::vector<Eigen::Vector3f>& queries, int num_threads,
                                    double* seconds_tree) {
  if (reference.empty()) throw InputError("point cloud", "nearest neighbours in an empty cloud");
  const auto t0 = Clock::now();
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  cloud->resize(reference.size());
  for (size_t i = 0; i < reference.size(); ++i) {
    (*cloud)[i] = pcl::PointXYZ(reference[i].x(), reference[i].y(), reference[i].z());
  }
  pcl::KdTreeFLANN<pcl::PointXYZ> tree(false);  // unsorted results: we only need the nearest
  tree.setInputCloud(cloud);
  if (seconds_tree) *seconds_tree = Since(t0);

  // Query in Morton (z-curve) order: consecutive queries then walk the same tree nodes, which
  // matters a lot for randomly ordered clouds (2-4x fewer cache misses).
  const std::vector<uint32_t> order = MortonOrder(queries);
  std::vector<float> distances(queries.size());
  auto work = [&](size_t begin, size_t end) {
    pcl::Indices index(1);
    std::vector<float> sq(1);
    for (size_t k = begin; k < end; ++k) {
      const size_t i = order[k];
      const pcl::PointXYZ q(queries[i].x(), queries[i].y(), queries[i].z());
      if (tree.nearestKSearch(q, 1, index, sq) == 1) {
        distances[i] = std::sqrt(sq[0]);
      } else {
        distances[i] = std::numeric_limits<float>::infinity();
      }
    }
  };
  const int threads =
      std::min<int>(Threads(num_threads), static_cast<int>(queries.size() / 10000 + 1));
  // KdTreeFLANN::nearestKSearch is const and keeps no per-query state: safe to share.
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back(work, queries.size() * t / threads, queries.size() * (t + 1) / threads);
  }
  for (auto& th : pool) th.join();
  return distances;
}

PointCloudMetrics EvaluatePointClouds(const std::vector<Eigen::Vector3f>& estimate_in,
                                      const std::vector<Eigen::Vector3f>& ground_truth_in,
                                      const PointCloudMetricsConfig& config,
                                      const DtuObservability* observability) {
  config.Validate();
  PointCloudMetrics m;
  std::vector<Eigen::Vector3f> est = Finite(estimate_in, config.estimate_name),
                               gt = Finite(ground_truth_in, config.ground_truth_name);
  m.est_points = est.size();
  m.gt_points = gt.size();
  if (est.empty()) throw InputError("estimate", "the estimated cloud has no (finite) points");
  if (gt.empty()) throw InputError("ground truth", "the ground-truth cloud has no (finite) points");

  auto t0 = Clock::now();
  if (config.thin_spacing > 0) {
    auto thin = [&](std::vector<Eigen::Vector3f>& pts) {
      const std::vector<size_t> keep = ThinToMinSpacing(pts, config.thin_spacing);
      std::vector<Eigen::Vector3f> out;
      out.reserve(keep.size());
      for (size_t i : keep) out.push_back(pts[i]);
      pts.swap(out);
    };
    thin(est);
    thin(gt);
  }
  m.seconds_thinning = Since(t0);
  // DTU: the nearest-neighbour searches use all points; only the averages are restricted to
  // observable estimate points and to ground truth above the plane.
  t0 = Clock::now();
  std::vector<float> d_est = NearestDistances(gt, est, config.num_threads, &m.seconds_trees);
  double tree2 = 0;
  std::vector<float> d_gt = NearestDistances(est, gt, config.num_threads, &tree2);
  m.seconds_trees += tree2;
  m.seconds_queries = Since(t0) - m.seconds_trees;
  if (observability) {
    std::vector<float> keep_est, keep_gt;
    for (size_t i = 0; i < est.size(); ++i) {
      if (observability->Observable(est[i])) keep_est.push_back(d_est[i]);
    }
    for (size_t i = 0; i < gt.size(); ++i) {
      if (observability->AbovePlane(gt[i])) keep_gt.push_back(d_gt[i]);
    }
    d_est.swap(keep_est);
    d_gt.swap(keep_gt);
  }
  m.est_used = d_est.size();
  m.gt_used = d_gt.size();
  const DirectionStats a = Summarise(std::move(d_est), config.cap, config.thresholds);
  const DirectionStats c = Summarise(std::move(d_gt), config.cap, config.thresholds);
  m.accuracy = a.capped_mean;
  m.completeness = c.capped_mean;
  m.overall = (m.accuracy + m.completeness) / 2;
  m.accuracy_median = a.median;
  m.completeness_median = c.median;
  m.est_below_cap = a.below_cap;
  m.gt_below_cap = c.below_cap;
  for (size_t k = 0; k < config.thresholds.size(); ++k) {
    const double p = a.within[k], r = c.within[k];
    m.precision.push_back(p);
    m.recall.push_back(r);
    m.fscore.push_back(p + r > 0 ? 2 * p * r / (p + r) : 0);
  }
  return m;
}

}  // namespace adaptive_mvs
