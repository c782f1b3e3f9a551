// Offline MVSNet-style depth fusion of a scan in the layout `amvs infer` writes (and that other
// MVS tools write):
//   <scene>/depth_est/<id:08>.pfm     depth (or any folder given, e.g. the renderer's depths/)
//   <scene>/confidence/<id:08>.pfm    optional: confidence in [0, 1]; absent = 1 everywhere
//   <scene>/cams/<id:08>_cam.txt      MVSNet cam.txt at the resolution of images/
//   <scene>/images/<id:08>.jpg|png    colour (and the resolution the cams belong to)
//   <scene>/pair.txt                  neighbours per reference view, best first
// Depth maps may be smaller than the images (amvs infer writes 1/4 size); the intrinsics are
// scaled to the depth map (CameraForDepthMap). Depth maps are loaded on demand through a small
// LRU cache, so a scan of any length needs memory for `cache_views` views, not all of them.
#pragma once

#include <functional>
#include <list>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/fusion/depth_consistency.h"
#include "adaptive_mvs/fusion/point_cloud.h"

namespace adaptive_mvs {

// Where the files of one scene are. Relative folders are relative to scene_dir.
struct MvsnetFusionLayout {
  std::string scene_dir;
  std::string depth_dir;       // "" = depth_est/ if it exists, else depths/ (ground truth)
  std::string confidence_dir;  // "" = confidence/ if it exists, else none; "none" = none
  std::string cams_dir = "cams";
  std::string images_dir = "images";  // missing folder or file = no colour (see image_scale)
  std::string pair_file = "pair.txt";

  // Fills the defaults and makes the paths absolute-or-scene-relative; throws InputError when
  // the scene, its depth folder, cams or pair file is missing.
  MvsnetFusionLayout Resolved() const;
};

struct DepthFusionConfig {
  ConsistencyConfig consistency;
  int max_neighbours = 10;  // the first N sources of pair.txt (MVSNet uses 10)
  int cache_views = 16;     // views kept in memory; raised to max_neighbours + 1 if smaller
  CameraScaling camera_scaling = CameraScaling::kAuto;
  // Image size / depth size when a view has no image to tell (0 = an image is required).
  int image_scale = 0;
  // Throws InputError naming the bad field: as `names` call it where they do (amvs fuse: its
  // flags), else as DepthFusionConfigFields() does.
  void Validate(const ConfigFieldNamer& names = {}) const;
};

// The fields of DepthFusionConfig under its members' names (consistency's without a prefix).
const std::vector<ConfigField<DepthFusionConfig>>& DepthFusionConfigFields();

struct ViewFusionStats {
  int id = -1;
  int neighbours_used = 0;     // sources with a depth map
  int neighbours_missing = 0;  // sources in pair.txt without a depth map (skipped)
  long long valid_pixels = 0, confident_pixels = 0, kept_pixels = 0;
};

struct DepthFusionSummary {
  std::vector<ViewFusionStats> views;
  std::vector<int> skipped_references;  // pair.txt entries without a depth map
  long long valid_pixels = 0, confident_pixels = 0, kept_pixels = 0;
  long long cache_hits = 0, cache_misses = 0;
  int depth_width = 0, depth_height = 0;  // of the first reference
  int image_width = 0, image_height = 0;  // 0 when it had no image
  double seconds = 0;
};

// Not thread-safe: one fusion per thread (it parallelises the pixel loop itself).
class MvsnetDepthFusion {
 public:
  // Reads pair.txt; throws InputError for a bad layout or config.
  MvsnetDepthFusion(const MvsnetFusionLayout& layout, const DepthFusionConfig& config);

  const MvsnetFusionLayout& layout() const { return layout_; }
  const std::vector<PairEntry>& pairs() const { return pairs_; }
  bool has_confidence() const { return !layout_.confidence_dir.empty(); }

  // Whether view `id` has a depth map.
  bool HasDepth(int id) const;
  // The view through the LRU cache. Throws InputError naming the file that is missing or bad,
  // or whose size does not match (confidence vs depth, image vs depth).
  std::shared_ptr<const DepthView> LoadView(int id);

  // Fuses reference pairs()[index] and appends its points to `cloud` (may be null); `result`
  // (may be null) receives the per-pixel masks.
  ViewFusionStats FuseReference(size_t index, PointCloud* cloud,
                                ConsistencyResult* result = nullptr);
  // Every reference with a depth map, in pair.txt order. `progress(done, total)` after each.
  DepthFusionSummary FuseAll(PointCloud* cloud,
                             const std::function<void(size_t, size_t)>& progress = {});

  long long cache_hits() const { return hits_; }
  long long cache_misses() const { return misses_; }

 private:
  std::string DepthPath(int id) const;
  std::shared_ptr<const DepthView> ReadView(int id);

  MvsnetFusionLayout layout_;
  DepthFusionConfig config_;
  std::vector<PairEntry> pairs_;
  // LRU: most recent at the front.
  std::list<std::pair<int, std::shared_ptr<const DepthView>>> lru_;
  std::unordered_map<int, decltype(lru_)::iterator> index_;
  long long hits_ = 0, misses_ = 0;
};

// "%08d".
std::string FusionViewName(int id);

}  // namespace adaptive_mvs
