#include "adaptive_mvs/geometry/view_selection.h"

#include <algorithm>
#include <cmath>

namespace adaptive_mvs {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double AnglePrior(double theta_deg, const ViewSelectionConfig& c) {
  const double sigma = theta_deg <= c.theta0_deg ? c.sigma1_deg : c.sigma2_deg;
  const double d = theta_deg - c.theta0_deg;
  return std::exp(-d * d / (2 * sigma * sigma));
}

double RayAngleDeg(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ra = (a - p).normalized(), rb = (b - p).normalized();
  return std::acos(std::clamp(ra.dot(rb), -1.0, 1.0)) * kRadToDeg;
}

}  // namespace

double TriangulationScore(const Eigen::Vector3d& center_ref, const Eigen::Vector3d& center_src,
                          const std::vector<Eigen::Vector3d>& shared_points,
                          const ViewSelectionConfig& config) {
  double score = 0;
  for (const auto& p : shared_points) {
    score += AnglePrior(RayAngleDeg(p, center_ref, center_src), config);
  }
  return score;
}

ViewOverlap PoseOverlap(const PinholeCamera& cam_ref, const Eigen::Isometry3d& T_world_ref,
                        const PinholeCamera& cam_src, const Eigen::Isometry3d& T_world_src,
                        double scene_depth, int grid) {
  ViewOverlap o;
  if (!(scene_depth > 0)) return o;
  const Eigen::Isometry3d T_src_ref = T_world_src.inverse() * T_world_ref;
  const Eigen::Vector3d c_ref = T_world_ref.translation(), c_src = T_world_src.translation();
  const int n = std::max(2, grid);
  int inside = 0;
  double theta_sum = 0;
  for (int iy = 0; iy < n; ++iy) {
    for (int ix = 0; ix < n; ++ix) {
      const double u = (ix + 0.5) / n * (cam_ref.width() - 1);
      const double v = (iy + 0.5) / n * (cam_ref.height() - 1);
      const Eigen::Vector3d p_ref = cam_ref.Backproject(u, v, scene_depth);
      const Eigen::Vector3d p_src = T_src_ref * p_ref;
      if (p_src.z() <= 1e-9) continue;
      const Eigen::Vector2d uv = cam_src.Project(p_src);
      if (!cam_src.Contains(uv.x(), uv.y())) continue;
      ++inside;
      theta_sum += RayAngleDeg(T_world_ref * p_ref, c_ref, c_src);
    }
  }
  if (inside == 0) return o;
  o.fraction = static_cast<double>(inside) / (n * n);
  o.mean_angle_deg = theta_sum / inside;
  return o;
}

double PoseScore(const PinholeCamera& cam_ref, const Eigen::Isometry3d& T_world_ref,
                 const PinholeCamera& cam_src, const Eigen::Isometry3d& T_world_src,
                 double scene_depth, const ViewSelectionConfig& config) {
  const double cos_view = T_world_ref.linear().col(2).dot(T_world_src.linear().col(2));
  const double view_deg = std::acos(std::clamp(cos_view, -1.0, 1.0)) * kRadToDeg;
  if (view_deg > config.max_viewing_angle_deg || !(scene_depth > 0)) return 0.0;
  const ViewOverlap o =
      PoseOverlap(cam_ref, T_world_ref, cam_src, T_world_src, scene_depth, config.overlap_grid);
  if (o.fraction <= 0) return 0.0;
  if (o.mean_angle_deg < config.min_triangulation_angle_deg) return 0.0;
  const double view_term = std::cos(view_deg / config.max_viewing_angle_deg * M_PI / 2);
  return o.fraction * AnglePrior(o.mean_angle_deg, config) * std::max(0.0, view_term);
}

std::vector<std::pair<int, double>> SelectTopViews(const std::vector<double>& scores, int n,
                                                   int exclude) {
  std::vector<std::pair<int, double>> ranked;
  for (int i = 0; i < static_cast<int>(scores.size()); ++i) {
    if (i != exclude && scores[i] > 0 && std::isfinite(scores[i])) ranked.push_back({i, scores[i]});
  }
  std::stable_sort(ranked.begin(), ranked.end(),
                   [](const auto& a, const auto& b) { return a.second > b.second; });
  if (static_cast<int>(ranked.size()) > n) ranked.resize(std::max(0, n));
  return ranked;
}

}  // namespace adaptive_mvs
