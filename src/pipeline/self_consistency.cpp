#include "adaptive_mvs/pipeline/self_consistency.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace adaptive_mvs {

void SelfConsistencyScore::ForwardCheck(const DepthView& ref,
                                        const std::vector<const DepthView*>& neighbours) {
  struct Into {
    const DepthView* view;
    Eigen::Matrix3d R;
    Eigen::Vector3d t;
  };
  std::vector<Into> into;
  for (const DepthView* n : neighbours) {
    const Eigen::Isometry3d T = n->T_world_cam.inverse() * ref.T_world_cam;
    into.push_back({n, T.linear(), T.translation()});
  }
  for (int v = 0; v < ref.depth.rows; ++v) {
    const float* row = ref.depth.ptr<float>(v);
    for (int u = 0; u < ref.depth.cols; ++u) {
      const float d = row[u];
      if (!(d > 0) || !std::isfinite(d)) continue;
      const Eigen::Vector3d p = ref.camera.Backproject(u, v, d);
      double sum = 0;
      int n_seen = 0;
      for (const Into& n : into) {
        const Eigen::Vector3d q = n.R * p + n.t;
        if (!(q.z() > 0)) continue;
        const Eigen::Vector2d uv = n.view->camera.Project(q);
        const int un = static_cast<int>(std::lround(uv.x()));
        const int vn = static_cast<int>(std::lround(uv.y()));
        if (un < 0 || vn < 0 || un >= n.view->depth.cols || vn >= n.view->depth.rows) continue;
        const float dn = n.view->depth.at<float>(vn, un);
        if (!(dn > 0) || !std::isfinite(dn)) continue;
        sum += std::min(std::fabs(q.z() - dn) / dn, 1.0);
        ++n_seen;
      }
      if (n_seen == 0) continue;
      const double e = sum / n_seen;
      ++seen_;
      error_sum_ += e;
      for (int i = 0; i < 3; ++i) within_[i] += e < kWithin[i];
    }
  }
}

void SelfConsistencyScore::Add(int64_t id, const DepthView& view,
                               const std::vector<int64_t>& neighbour_ids) {
  auto kept = std::make_shared<DepthView>(view);
  kept->confidence = cv::Mat();
  kept->colors = cv::Mat();
  std::vector<const DepthView*> neighbours;
  for (int64_t n : neighbour_ids) {
    auto it = kept_.find(n);
    if (it != kept_.end() && it->first != id) neighbours.push_back(it->second.get());
  }
  if (static_cast<int>(neighbours.size()) >= config_.min_views && !kept->depth.empty()) {
    ConsistencyConfig c;
    c.max_reprojection_px = config_.max_reprojection_px;
    c.max_relative_depth = config_.max_relative_depth;
    c.min_consistent_views = config_.min_views;
    c.min_confidence = 0;  // no confidence map: every valid pixel counts
    c.num_threads = 1;     // beside the pipeline's own threads
    const ConsistencyResult r = CheckConsistency(*kept, neighbours, c);
    if (r.valid_pixels > 0) {
      ++scored_;
      valid_ += r.valid_pixels;
      confirmed_ += r.kept_pixels;
      ForwardCheck(*kept, neighbours);
    }
  }
  kept_[id] = std::move(kept);
  while (static_cast<int>(kept_.size()) > std::max(config_.keep, 1)) kept_.erase(kept_.begin());
}

SavedWeightsVerdict JudgeAdaptedWeights(const SelfConsistencyScore& start,
                                        const SelfConsistencyScore& adapted, double tolerance,
                                        double min_gain) {
  SavedWeightsVerdict v;
  v.start_error = start.mean_error();
  v.adapted_error = adapted.mean_error();
  std::ostringstream why;
  why.precision(4);
  if (start.seen_pixels() == 0) {
    v.reason = "the start weights' depth had no window neighbours to check it: kept unchecked";
    return v;
  }
  if (adapted.seen_pixels() == 0) {  // no valid depth where the start weights had some
    v.keep_adapted = false;
    v.reason =
        "the adapted weights published no depth that neighbours could check (the start "
        "weights: " +
        std::to_string(start.seen_pixels()) + " pixels)";
    return v;
  }
  v.change = v.start_error > 0 ? v.adapted_error / v.start_error - 1 : 0.0;
  v.start_within_3 = start.within(1);
  v.adapted_within_3 = adapted.within(1);
  v.within_3_change = v.start_within_3 > 0 ? v.adapted_within_3 / v.start_within_3 - 1 : 0.0;
  v.error_limit = min_gain > 0 ? std::min(tolerance, -min_gain) : tolerance;
  const bool error_ok = v.adapted_error <= v.start_error * (1 + v.error_limit);
  const bool within_ok = v.adapted_within_3 >= v.start_within_3 * (1 - tolerance);
  v.keep_adapted = error_ok && within_ok;
  auto signed_percent = [](double x) {
    std::ostringstream o;
    o.precision(3);
    o << (x >= 0 ? "+" : "") << 100 * x << " %";
    return o.str();
  };
  why << "mean disagreement across views " << v.adapted_error << " against the start weights' "
      << v.start_error << " (" << signed_percent(v.change)
      << (error_ok ? "" : (v.error_limit < 0 ? ", not the gain needed" : ", too high"))
      << "), pixels within 3 % " << v.adapted_within_3 << " against " << v.start_within_3 << " ("
      << signed_percent(v.within_3_change) << (within_ok ? "" : ", too few") << "); ";
  if (min_gain > 0) why << "gain needed " << 100 * min_gain << " %, ";
  why << "tolerance " << 100 * tolerance << " %";
  v.reason = why.str();
  return v;
}

}  // namespace adaptive_mvs
