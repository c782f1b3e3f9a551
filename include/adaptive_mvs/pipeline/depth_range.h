// Depth hypotheses fitted to the scene, and the parallax test of a window.
//
// A checkpoint's range is made for every scene it may meet (0.3..20 m for the default weights);
// a kitchen at 0.8..3 m then falls on a third of the planes. So each window's D planes span
// the depth that recent keyframes near it predicted, seen from the window's reference (robust
// percentiles widened by a margin, uniform in the checkpoint's sampling), inside the
// checkpoint's range; where nothing usable was predicted yet, the checkpoint's range.
// All functions here are pure (thread-safe).
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/fusion/depth_consistency.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/geometry/pinhole_camera.h"

namespace adaptive_mvs {

struct DepthRangeConfig {
  // scene: fitted per window (below); checkpoint: the checkpoint's range for every window;
  // fixed: depth_min..depth_max of the pipeline's config. Setting depth_min / depth_max fixes
  // the range in the scene mode as well.
  std::string mode = "scene";  // scene | checkpoint | fixed
  // Robust ends of the predicted depth: these quantiles of the confident pixels...
  double percentile_low = 0.02;
  double percentile_high = 0.98;
  // ... widened by this relative margin: [low / (1 + margin), high * (1 + margin)], so the
  // range can follow the scene by this much per keyframe. 1 (a factor of 2 at each end): where
  // the network underestimates far, textureless surfaces, a tighter far end caps the next
  // windows' depth below the truth and the range shrinks keyframe after keyframe (TUM
  // fr3/teddy: 80 m down to 2 m over a hall 2-8 m away at margin 0.25); in inverse depth the
  // wider ends cost few planes.
  double margin = 1.0;
  // depth_max / depth_min at least (widened about the geometric centre): a flat wall still gets
  // room for error, and a range that was too narrow can grow back.
  double min_ratio = 2.0;
  // Pixels of the history with photometric confidence below this are not used.
  double min_confidence = 0.3;
  // Inferred keyframes the fit reads: the window's neighbours first, then the nearest others,
  // all within max_distance of the reference's centre (metres).
  int history_keyframes = 4;
  double max_distance = 1.0;
  // The history (any valid depth, confident or not) must cover this fraction of the
  // reference's depth grid; less (the view turned or jumped away from what was mapped) = the
  // checkpoint's range.
  double min_coverage = 0.5;
  // More than this fraction of the history at the far (near) end of its own hypotheses means
  // the scene goes on beyond them: that end opens to the checkpoint's.
  double saturated_fraction = 0.05;
  // How the fitted range is sampled. spacing: planes as far apart as the checkpoint's (in its
  // sampling), as many as the range needs (a multiple of 8, at least min_planes, at most D):
  // the cost regularisation sees the disparity steps it was trained on, and a narrow range
  // costs fewer planes. all: all D planes over the fitted range (finer steps than trained at a
  // fixed range; what weights trained on each sample's own range expect). auto: all for those
  // weights (MvsNetConfig::per_sample_range), spacing for the others (ResolvePlanes).
  std::string planes = "auto";  // auto | spacing | all
  int min_planes = 16;          // the U-Net halves D three times: 16 keeps 2 planes at its coarsest

  void Validate() const;  // throws InputError naming the field
};

// The fields of DepthRangeConfig (depth_range*): YAML keys, flags, ROS parameters, and the names
// its Validate gives.
const std::vector<ConfigField<DepthRangeConfig>>& DepthRangeConfigFields();

// `planes` with auto replaced by what the checkpoint was trained for: all when it was trained
// on each sample's own range, spacing otherwise.
std::string ResolvePlanes(const std::string& planes, bool per_sample_range);

// One inferred keyframe as the fit reads it.
struct RangeHistoryView {
  const DepthView* view = nullptr;  // depth on its grid, camera at that grid, pose
  // Its own hypotheses' second and second-to-last planes: depths beyond them are at an end.
  double near_end = 0, far_end = 0;
};

struct DepthRangeFit {
  bool fitted = false;  // false: depth_min/depth_max are the outer range; `reason` says why
  double depth_min = 0, depth_max = 0;
  double median = 0;    // median depth of the history in the reference (0 = unknown)
  double coverage = 0;  // fraction of the reference's grid the history covers
  int history = 0;      // keyframes read
  std::string reason;
};

// The range from depths seen by the reference (metres, z in its camera; values <= 0 or not
// finite are ignored), kept inside [outer_min, outer_max]. near_open / far_open replace that
// end by the outer one. Fails (fitted false, the outer range) with fewer than `min_count`
// depths.
DepthRangeFit FitDepthRange(std::vector<float> depths, const DepthRangeConfig& config,
                            double outer_min, double outer_max, bool near_open = false,
                            bool far_open = false, int min_count = 50);

// The hypotheses over a fitted [depth_min, depth_max] inside `outer` (the checkpoint's, in
// `sampling`), per config.planes; with "spacing" the range is widened by one factor on both
// ends (within outer) to a whole number of outer's steps.
std::vector<double> FittedHypotheses(double depth_min, double depth_max,
                                     const std::vector<double>& outer, DepthSampling sampling,
                                     const DepthRangeConfig& config);

// The fit for a reference with camera `grid_camera` (at its depth grid) and pose T_world_ref
// from the confident pixels of `history` warped into it: their z in the reference, where they
// land inside the image.
DepthRangeFit FitDepthRangeFromHistory(const PinholeCamera& grid_camera,
                                       const Eigen::Isometry3d& T_world_ref,
                                       const std::vector<RangeHistoryView>& history,
                                       const DepthRangeConfig& config, double outer_min,
                                       double outer_max);

// The parallax of a window, on a grid x grid lattice of the reference's pixels back-projected
// at `scene_depth`: each pixel's triangulation angle with the best source that sees it (in
// front, inside its image), 0 where none does; `median_deg` over the pixels, so that a window
// triangulates "well" only if most of its view does (a pure rotation: 0; a view turned away
// from its sources: 0 on what they do not see).
struct PosedCamera {
  PinholeCamera camera;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};
struct WindowParallax {
  double median_deg = 0;
  double seen_fraction = 0;  // of the pixels, seen by at least one source
};
WindowParallax MeasureWindowParallax(const PosedCamera& reference,
                                     const std::vector<PosedCamera>& sources, double scene_depth,
                                     int grid = 12);

}  // namespace adaptive_mvs
