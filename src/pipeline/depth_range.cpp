#include "adaptive_mvs/pipeline/depth_range.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/text_values.h"

namespace adaptive_mvs {
namespace {

double Quantile(std::vector<float>& v, double q) {  // v non-empty; partially reorders it
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(std::lround(q * (v.size() - 1))));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

std::string Percent(double f) {
  std::ostringstream s;
  s << std::lround(100 * f) << " %";
  return s.str();
}

}  // namespace

const std::vector<ConfigField<DepthRangeConfig>>& DepthRangeConfigFields() {
  static const std::vector<ConfigField<DepthRangeConfig>> fields = [] {
    using R = DepthRangeConfig;
    std::vector<ConfigField<DepthRangeConfig>> f;
    f.push_back(MakeConfigField("depth_range",
                                "scene (fitted per window) | checkpoint | fixed "
                                "(depth_min..depth_max)",
                                &R::mode));
    f.push_back(MakeConfigField("depth_range_percentile_low",
                                "scene range: low quantile of the "
                                "history's depth",
                                &R::percentile_low));
    f.push_back(MakeConfigField("depth_range_percentile_high", "scene range: high quantile",
                                &R::percentile_high));
    f.push_back(MakeConfigField("depth_range_margin",
                                "scene range: relative widening of the quantiles", &R::margin));
    f.push_back(MakeConfigField("depth_range_min_ratio",
                                "scene range: depth_max / depth_min at least", &R::min_ratio));
    f.push_back(MakeConfigField("depth_range_min_confidence",
                                "scene range: history pixels below this "
                                "confidence are not used",
                                &R::min_confidence));
    f.push_back(MakeConfigField("depth_range_history", "scene range: inferred keyframes read",
                                &R::history_keyframes));
    f.push_back(MakeConfigField("depth_range_max_distance",
                                "scene range: history keyframes within this "
                                "distance (m)",
                                &R::max_distance));
    f.push_back(MakeConfigField("depth_range_min_coverage",
                                "scene range: fraction of the view the "
                                "history must cover (else the checkpoint's)",
                                &R::min_coverage));
    f.push_back(MakeConfigField("depth_range_saturated_fraction",
                                "scene range: history at an end of its "
                                "planes beyond this opens that end",
                                &R::saturated_fraction));
    f.push_back(MakeConfigField("depth_range_planes",
                                "scene range: auto (all for weights trained "
                                "per sample, else spacing) | spacing (the "
                                "checkpoint's plane spacing, fewer planes) | all "
                                "(D planes over it)",
                                &R::planes));
    f.push_back(MakeConfigField("depth_range_min_planes",
                                "scene range, spacing: planes at least "
                                "(multiple of 8)",
                                &R::min_planes));
    return f;
  }();
  return fields;
}

void DepthRangeConfig::Validate() const {
  const ConfigFieldNamer name(DepthRangeConfigFields(), *this);
  RequireField(mode == "scene" || mode == "checkpoint" || mode == "fixed", name(mode),
               "must be scene, checkpoint or fixed, not '" + mode + "'");
  RequireField(percentile_low >= 0 && percentile_high <= 1 && percentile_low < percentile_high,
               name(percentile_low) + "/" + name(percentile_high), "need 0 <= low < high <= 1");
  RequireField(std::isfinite(margin) && margin >= 0 && margin <= 10, name(margin),
               "must be in [0, 10] (relative)");
  RequireField(std::isfinite(min_ratio) && min_ratio > 1, name(min_ratio),
               "must be > 1 (depth_max / depth_min)");
  RequireField(min_confidence >= 0 && min_confidence <= 1, name(min_confidence),
               "must be in [0, 1]");
  RequireField(history_keyframes >= 1, name(history_keyframes), "must be >= 1 keyframe");
  RequireField(std::isfinite(max_distance) && max_distance > 0, name(max_distance),
               "must be > 0 metres");
  RequireField(min_coverage >= 0 && min_coverage <= 1, name(min_coverage), "must be in [0, 1]");
  RequireField(saturated_fraction > 0 && saturated_fraction <= 1, name(saturated_fraction),
               "must be in (0, 1]");
  RequireField(planes == "auto" || planes == "spacing" || planes == "all", name(planes),
               "must be auto, spacing or all, not '" + planes + "'");
  RequireField(min_planes >= 8 && min_planes % 8 == 0, name(min_planes),
               "must be a multiple of 8 (the network needs D divisible by 8), >= 8");
}

std::string ResolvePlanes(const std::string& planes, bool per_sample_range) {
  if (planes != "auto") return planes;
  return per_sample_range ? "all" : "spacing";
}

std::vector<double> FittedHypotheses(double depth_min, double depth_max,
                                     const std::vector<double>& outer, DepthSampling sampling,
                                     const DepthRangeConfig& c) {
  const int d_outer = static_cast<int>(outer.size());
  if (c.planes == "all" || d_outer < 2) {  // auto: resolved by the caller, else spacing
    return SampleDepthHypotheses(depth_min, depth_max, std::max(2, d_outer), sampling);
  }
  // s increases with depth and is uniform in the sampling: depth, or -1 / depth.
  const bool inverse = sampling == DepthSampling::kUniformInverseDepth;
  auto to_s = [&](double d) { return inverse ? -1.0 / d : d; };
  auto from_s = [&](double s) { return inverse ? -1.0 / s : s; };
  const double lo = to_s(outer.front()), hi = to_s(outer.back());
  const double step = (hi - lo) / (d_outer - 1);
  const double span = to_s(depth_max) - to_s(depth_min);
  int n = static_cast<int>(std::ceil(span / step - 1e-6)) + 1;
  n = (n + 7) / 8 * 8;
  n = std::clamp(n, std::min(c.min_planes, d_outer), d_outer);
  // Widened by one factor k on both ends (depth_min / k, depth_max * k), like the margin, to
  // span n - 1 steps: k solves to_s(depth_max k) - to_s(depth_min / k) = total. (Evenly in the
  // sampling instead would, in inverse depth, throw the far end towards infinity.)
  const double total = (n - 1) * step;
  const double k =
      inverse ? depth_min * (total + std::sqrt(total * total + 4 / (depth_min * depth_max))) / 2
              : (total + std::sqrt(total * total + 4 * depth_min * depth_max)) / (2 * depth_max);
  double a = to_s(depth_min / std::max(1.0, k)), b = a + total;
  if (a < lo) b += lo - a, a = lo;
  if (b > hi) a -= b - hi, b = hi;
  a = std::max(a, lo);
  return SampleDepthHypotheses(from_s(a), from_s(b), n, sampling);
}

DepthRangeFit FitDepthRange(std::vector<float> depths, const DepthRangeConfig& c, double outer_min,
                            double outer_max, bool near_open, bool far_open, int min_count) {
  DepthRangeFit fit;
  fit.depth_min = outer_min;
  fit.depth_max = outer_max;
  depths.erase(std::remove_if(depths.begin(), depths.end(),
                              [](float d) { return !(std::isfinite(d) && d > 0); }),
               depths.end());
  if (static_cast<int>(depths.size()) < std::max(1, min_count)) {
    fit.reason = "too few predicted depths (" + std::to_string(depths.size()) + ")";
    return fit;
  }
  fit.median = Quantile(depths, 0.5);
  const double lo = Quantile(depths, c.percentile_low);
  const double hi = Quantile(depths, c.percentile_high);
  double dmin = near_open ? outer_min : lo / (1 + c.margin);
  double dmax = far_open ? outer_max : hi * (1 + c.margin);
  if (dmax < dmin * c.min_ratio) {  // widened about the geometric centre
    const double centre = std::sqrt(dmin * dmax), half = std::sqrt(c.min_ratio);
    dmin = centre / half;
    dmax = centre * half;
  }
  // Inside the outer range, keeping the ratio by sliding along it where an end was clipped.
  if (dmin < outer_min) {
    dmax = std::max(dmax, std::min(outer_max, outer_min * c.min_ratio));
    dmin = outer_min;
  }
  if (dmax > outer_max) {
    dmin = std::min(dmin, std::max(outer_min, outer_max / c.min_ratio));
    dmax = outer_max;
  }
  dmax = std::min(dmax, outer_max);
  dmin = std::max(dmin, outer_min);
  if (!(dmax > dmin)) {
    fit.reason = "no room inside the outer range";
    return fit;
  }
  fit.fitted = true;
  fit.depth_min = dmin;
  fit.depth_max = dmax;
  return fit;
}

DepthRangeFit FitDepthRangeFromHistory(const PinholeCamera& grid_camera,
                                       const Eigen::Isometry3d& T_world_ref,
                                       const std::vector<RangeHistoryView>& history,
                                       const DepthRangeConfig& c, double outer_min,
                                       double outer_max) {
  const int w = grid_camera.width(), h = grid_camera.height();
  std::vector<uint8_t> covered(static_cast<size_t>(w) * h, 0);
  std::vector<float> z;
  int64_t at_near = 0, at_far = 0;
  const Eigen::Isometry3d T_ref_world = T_world_ref.inverse();
  for (const RangeHistoryView& hv : history) {
    const DepthView& v = *hv.view;
    const Eigen::Isometry3d T_ref_view = T_ref_world * v.T_world_cam;
    for (int y = 0; y < v.depth.rows; ++y) {
      const float* d = v.depth.ptr<float>(y);
      const float* conf = v.confidence.empty() ? nullptr : v.confidence.ptr<float>(y);
      for (int x = 0; x < v.depth.cols; ++x) {
        if (!(std::isfinite(d[x]) && d[x] > 0)) continue;
        const Eigen::Vector3d p = T_ref_view * v.camera.Backproject(x, y, d[x]);
        if (!(p.z() > 1e-6)) continue;
        const Eigen::Vector2d uv = grid_camera.Project(p);
        const int u = static_cast<int>(std::lround(uv.x())),
                  r = static_cast<int>(std::lround(uv.y()));
        if (u < 0 || r < 0 || u >= w || r >= h) continue;
        // Coverage: what part of the view was seen at all; the range: what was seen with
        // confidence.
        covered[static_cast<size_t>(r) * w + u] = 1;
        if (conf && conf[x] < c.min_confidence) continue;
        z.push_back(static_cast<float>(p.z()));
        at_near += hv.near_end > 0 && d[x] < hv.near_end;
        at_far += hv.far_end > 0 && d[x] > hv.far_end;
      }
    }
  }
  int64_t hits = 0;
  for (uint8_t b : covered) hits += b;
  const double coverage = static_cast<double>(hits) / std::max<size_t>(1, covered.size());
  const double n = std::max<size_t>(1, z.size());
  DepthRangeFit fit;
  if (history.empty()) {
    fit.depth_min = outer_min;
    fit.depth_max = outer_max;
    fit.reason = "no inferred keyframe within " + FormatDoubleValue(c.max_distance) + " m";
  } else if (coverage < c.min_coverage) {
    fit.depth_min = outer_min;
    fit.depth_max = outer_max;
    fit.reason = "the history covers " + Percent(coverage) + " of the view (< " +
                 Percent(c.min_coverage) + ")";
  } else {
    fit = FitDepthRange(z, c, outer_min, outer_max, at_near > c.saturated_fraction * n,
                        at_far > c.saturated_fraction * n);
  }
  if (!fit.fitted && !z.empty()) {  // the parallax test still wants the scene's depth
    std::vector<float> all = z;
    fit.median = Quantile(all, 0.5);
  }
  fit.coverage = coverage;
  fit.history = static_cast<int>(history.size());
  return fit;
}

WindowParallax MeasureWindowParallax(const PosedCamera& reference,
                                     const std::vector<PosedCamera>& sources, double scene_depth,
                                     int grid) {
  WindowParallax w;
  if (!(scene_depth > 0) || sources.empty()) return w;
  const int n = std::max(2, grid);
  const PinholeCamera& cam = reference.camera;
  const Eigen::Vector3d c_ref = reference.T_world_cam.translation();
  std::vector<Eigen::Isometry3d> T_src_world;
  for (const PosedCamera& s : sources) T_src_world.push_back(s.T_world_cam.inverse());
  std::vector<double> best;
  int seen = 0;
  for (int iy = 0; iy < n; ++iy) {
    for (int ix = 0; ix < n; ++ix) {
      const double u = (ix + 0.5) / n * (cam.width() - 1);
      const double v = (iy + 0.5) / n * (cam.height() - 1);
      const Eigen::Vector3d p = reference.T_world_cam * cam.Backproject(u, v, scene_depth);
      const Eigen::Vector3d ray_ref = (c_ref - p).normalized();
      double angle = 0;
      bool any = false;
      for (size_t i = 0; i < sources.size(); ++i) {
        const Eigen::Vector3d q = T_src_world[i] * p;
        if (q.z() <= 1e-9) continue;
        const Eigen::Vector2d uv = sources[i].camera.Project(q);
        if (!sources[i].camera.Contains(uv.x(), uv.y())) continue;
        any = true;
        const Eigen::Vector3d ray_src = (sources[i].T_world_cam.translation() - p).normalized();
        angle =
            std::max(angle, std::acos(std::clamp(ray_ref.dot(ray_src), -1.0, 1.0)) * 180 / M_PI);
      }
      seen += any;
      best.push_back(angle);
    }
  }
  std::nth_element(best.begin(), best.begin() + static_cast<std::ptrdiff_t>(best.size() / 2),
                   best.end());
  w.median_deg = best[best.size() / 2];
  w.seen_fraction = static_cast<double>(seen) / best.size();
  return w;
}

}  // namespace adaptive_mvs
