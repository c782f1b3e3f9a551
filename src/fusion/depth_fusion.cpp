#include "adaptive_mvs/fusion/depth_fusion.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/geometry/pose.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

std::string InScene(const std::string& scene, const std::string& dir) {
  if (dir.empty()) return dir;
  const fs::path p(dir);
  return p.is_absolute() ? p.string() : (fs::path(scene) / p).string();
}

// The confidence map <name>.pfm in conf_dir: single-channel, of the depth map's size.
cv::Mat ReadConfidence(const std::string& conf_dir, const std::string& name,
                       const std::string& depth_path, const cv::Size& size) {
  const std::string size_text = std::to_string(size.width) + "x" + std::to_string(size.height);
  const std::string conf_path = (fs::path(conf_dir) / (name + ".pfm")).string();
  if (!fs::is_regular_file(conf_path)) {
    throw InputError(conf_path, "confidence map missing while " + conf_dir +
                                    " exists (use --conf-dir none to fuse without confidence)");
  }
  cv::Mat confidence = ReadPfm(conf_path);
  if (confidence.channels() != 1 || confidence.size() != size) {
    throw InputError(conf_path, "confidence map is " + std::to_string(confidence.cols) + "x" +
                                    std::to_string(confidence.rows) + " with " +
                                    std::to_string(confidence.channels()) +
                                    " channel(s), its depth map " + depth_path + " is " +
                                    size_text + " with 1");
  }
  return confidence;
}

// The image <name>.jpg (or .png, .jpeg, .JPG, .PNG) in images_dir, or "" when there is none.
std::string FindImage(const std::string& images_dir, const std::string& name) {
  for (const char* ext : {".jpg", ".png", ".jpeg", ".JPG", ".PNG"}) {
    const fs::path p = fs::path(images_dir) / (name + ext);
    if (fs::is_regular_file(p)) return p.string();
  }
  return "";
}

// Colour of the image pixel each depth pixel's ray passes through (nearest), as RGB at the
// depth map's size; d is the depth map's camera, image_camera the image's.
cv::Mat ColorsAtDepth(const cv::Mat& image, const PinholeCamera& image_camera,
                      const PinholeCamera& d, const cv::Size& size) {
  cv::Mat rgb;
  cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
  cv::Mat colors(size, CV_8UC3);
  for (int v = 0; v < size.height; ++v) {
    const int y = std::clamp(static_cast<int>(std::lround(
                                 (v - d.cy()) * image_camera.fy() / d.fy() + image_camera.cy())),
                             0, image.rows - 1);
    for (int u = 0; u < size.width; ++u) {
      const int x = std::clamp(static_cast<int>(std::lround(
                                   (u - d.cx()) * image_camera.fx() / d.fx() + image_camera.cx())),
                               0, image.cols - 1);
      colors.at<cv::Vec3b>(v, u) = rgb.at<cv::Vec3b>(y, x);
    }
  }
  return colors;
}

}  // namespace

std::string FusionViewName(int id) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%08d", id);
  return buffer;
}

MvsnetFusionLayout MvsnetFusionLayout::Resolved() const {
  if (scene_dir.empty() || !fs::is_directory(scene_dir)) {
    throw InputError(scene_dir.empty() ? "scene" : scene_dir,
                     "scene folder does not exist (expected depth_est/ or depths/, cams/, "
                     "pair.txt inside)");
  }
  MvsnetFusionLayout r = *this;
  if (r.depth_dir.empty()) {
    r.depth_dir = fs::is_directory(fs::path(scene_dir) / "depth_est") ? "depth_est" : "depths";
  }
  r.depth_dir = InScene(scene_dir, r.depth_dir);
  if (!fs::is_directory(r.depth_dir)) {
    throw InputError(r.depth_dir,
                     "depth folder does not exist; fuse needs <id:08>.pfm depth "
                     "maps there (pick another one with --depth-dir)");
  }
  if (r.confidence_dir == "none") {
    r.confidence_dir.clear();
  } else if (r.confidence_dir.empty()) {
    const fs::path c = fs::path(scene_dir) / "confidence";
    // The renderer's ground truth has no confidence; a confidence/ beside depth_est/ belongs to
    // it, but never to a depth folder picked by hand from elsewhere.
    if (fs::is_directory(c) && fs::path(r.depth_dir).filename() == "depth_est") {
      r.confidence_dir = c.string();
    }
  } else {
    r.confidence_dir = InScene(scene_dir, r.confidence_dir);
    if (!fs::is_directory(r.confidence_dir)) {
      throw InputError(r.confidence_dir,
                       "confidence folder does not exist (use --conf-dir none "
                       "to treat every pixel as confidence 1)");
    }
  }
  r.cams_dir = InScene(scene_dir, r.cams_dir);
  if (!fs::is_directory(r.cams_dir)) {
    throw InputError(r.cams_dir,
                     "cams folder does not exist; fuse needs <id:08>_cam.txt per view "
                     "(point --cams-dir at the scan's cams/)");
  }
  r.images_dir = InScene(scene_dir, r.images_dir);
  r.pair_file = InScene(scene_dir, r.pair_file);
  if (!fs::is_regular_file(r.pair_file)) {
    throw InputError(r.pair_file,
                     "pair file does not exist; fuse takes the neighbours of each "
                     "view from it (point --pair at the scan's pair.txt)");
  }
  return r;
}

const std::vector<ConfigField<DepthFusionConfig>>& DepthFusionConfigFields() {
  static const std::vector<ConfigField<DepthFusionConfig>> fields = [] {
    using C = DepthFusionConfig;
    std::vector<ConfigField<C>> f;
    AppendNestedConfigFields(ConsistencyConfigFields(), &C::consistency, &f);
    f.push_back(
        MakeConfigField("max_neighbours", "the first N sources of pair.txt", &C::max_neighbours));
    f.push_back(MakeConfigField("cache_views", "depth maps kept in memory", &C::cache_views));
    f.push_back(MakeConfigField("image_scale",
                                "image size / depth size for views without an image (0 = need "
                                "images)",
                                &C::image_scale));
    return f;
  }();
  return fields;
}

void DepthFusionConfig::Validate(const ConfigFieldNamer& names) const {
  const ConfigFieldNamer name = ConfigFieldNamer(names).Add(DepthFusionConfigFields(), *this);
  consistency.Validate(name);
  RequireField(max_neighbours >= 0, name(max_neighbours),
               "must be >= 0, got " + std::to_string(max_neighbours));
  RequireField(consistency.min_consistent_views <= max_neighbours,
               name(consistency.min_consistent_views),
               std::to_string(consistency.min_consistent_views) + " can never be reached with " +
                   name(max_neighbours) + " " + std::to_string(max_neighbours) + "; lower " +
                   name(consistency.min_consistent_views));
  RequireField(cache_views >= 1, name(cache_views), "must be >= 1 view");
  RequireField(image_scale >= 0, name(image_scale), "must be >= 0");
}

MvsnetDepthFusion::MvsnetDepthFusion(const MvsnetFusionLayout& layout,
                                     const DepthFusionConfig& config)
    : layout_(layout.Resolved()), config_(config) {
  config_.Validate();
  config_.cache_views = std::max(config_.cache_views, config_.max_neighbours + 1);
  pairs_ = ReadPairFile(layout_.pair_file);
}

std::string MvsnetDepthFusion::DepthPath(int id) const {
  return (fs::path(layout_.depth_dir) / (FusionViewName(id) + ".pfm")).string();
}

bool MvsnetDepthFusion::HasDepth(int id) const { return fs::is_regular_file(DepthPath(id)); }

std::shared_ptr<const DepthView> MvsnetDepthFusion::ReadView(int id) {
  auto view = std::make_shared<DepthView>();
  view->id = id;
  const std::string name = FusionViewName(id);
  const std::string depth_path = DepthPath(id);
  view->depth = ReadPfm(depth_path);
  if (view->depth.channels() != 1) {
    throw InputError(depth_path, "depth map has 3 channels; expected a single-channel 'Pf' PFM");
  }
  const cv::Size size = view->depth.size();
  if (!layout_.confidence_dir.empty()) {
    view->confidence = ReadConfidence(layout_.confidence_dir, name, depth_path, size);
  }
  const std::string cam_path = (fs::path(layout_.cams_dir) / (name + "_cam.txt")).string();
  const MvsnetCam cam = ReadMvsnetCam(cam_path);
  view->T_world_cam = PoseFromMatrix(cam.T_cam_world, cam_path).inverse();

  cv::Mat image;
  const std::string image_path = FindImage(layout_.images_dir, name);
  if (!image_path.empty()) {
    image = cv::imread(image_path, cv::IMREAD_COLOR);
    if (image.empty()) throw InputError(image_path, "cannot decode image");
  }
  int image_w, image_h;
  if (!image.empty()) {
    image_w = image.cols;
    image_h = image.rows;
  } else if (config_.image_scale > 0) {
    image_w = size.width * config_.image_scale;
    image_h = size.height * config_.image_scale;
  } else {
    throw InputError((fs::path(layout_.images_dir) / (name + ".jpg")).string(),
                     "image missing: without it the resolution of " + cam_path +
                         " is unknown; pass --cam-scale K (image size / depth size: 4 for "
                         "`amvs infer` output, 1 when the cams are at depth resolution)");
  }
  view->image_width = image.empty() ? 0 : image_w;
  view->image_height = image.empty() ? 0 : image_h;
  const PinholeCamera image_camera = PinholeCamera::FromK(cam.K, image_w, image_h, cam_path);
  view->camera =
      CameraForDepthMap(image_camera, size.width, size.height, config_.camera_scaling,
                        depth_path + " with " + (image_path.empty() ? cam_path : image_path));
  if (!image.empty()) view->colors = ColorsAtDepth(image, image_camera, view->camera, size);
  view->Check(depth_path);
  return view;
}

std::shared_ptr<const DepthView> MvsnetDepthFusion::LoadView(int id) {
  const auto it = index_.find(id);
  if (it != index_.end()) {
    ++hits_;
    lru_.splice(lru_.begin(), lru_, it->second);
    return it->second->second;
  }
  ++misses_;
  std::shared_ptr<const DepthView> view = ReadView(id);
  lru_.emplace_front(id, view);
  index_[id] = lru_.begin();
  while (static_cast<int>(lru_.size()) > config_.cache_views) {
    index_.erase(lru_.back().first);
    lru_.pop_back();
  }
  return view;
}

ViewFusionStats MvsnetDepthFusion::FuseReference(size_t index, PointCloud* cloud,
                                                 ConsistencyResult* result_out) {
  const PairEntry& entry = pairs_.at(index);
  ViewFusionStats stats;
  stats.id = entry.ref;
  const std::shared_ptr<const DepthView> ref = LoadView(entry.ref);
  std::vector<std::shared_ptr<const DepthView>> held;
  std::vector<const DepthView*> neighbours;
  for (const auto& [id, score] : entry.sources) {
    if (static_cast<int>(held.size()) >= config_.max_neighbours) break;
    if (id == entry.ref) continue;
    if (!HasDepth(id)) {
      ++stats.neighbours_missing;
      continue;
    }
    held.push_back(LoadView(id));
    neighbours.push_back(held.back().get());
  }
  stats.neighbours_used = static_cast<int>(neighbours.size());
  ConsistencyResult result = CheckConsistency(*ref, neighbours, config_.consistency);
  stats.valid_pixels = result.valid_pixels;
  stats.confident_pixels = result.confident_pixels;
  stats.kept_pixels = result.kept_pixels;
  if (cloud) AppendFusedPoints(*ref, result, cloud);
  if (result_out) *result_out = std::move(result);
  return stats;
}

DepthFusionSummary MvsnetDepthFusion::FuseAll(PointCloud* cloud,
                                              const std::function<void(size_t, size_t)>& progress) {
  const auto start = std::chrono::steady_clock::now();
  DepthFusionSummary summary;
  std::vector<size_t> pending;
  for (size_t i = 0; i < pairs_.size(); ++i) {
    if (HasDepth(pairs_[i].ref)) {
      pending.push_back(i);
    } else {
      summary.skipped_references.push_back(pairs_[i].ref);
    }
  }
  if (pending.empty()) {
    throw InputError(layout_.depth_dir, "no depth map of any view listed in " + layout_.pair_file +
                                            " (expected <id:08>.pfm files)");
  }
  for (size_t k = 0; k < pending.size(); ++k) {
    const ViewFusionStats s = FuseReference(pending[k], cloud);
    if (k == 0) {
      const auto ref = LoadView(s.id);
      summary.depth_width = ref->depth.cols;
      summary.depth_height = ref->depth.rows;
      summary.image_width = ref->image_width;
      summary.image_height = ref->image_height;
    }
    summary.valid_pixels += s.valid_pixels;
    summary.confident_pixels += s.confident_pixels;
    summary.kept_pixels += s.kept_pixels;
    summary.views.push_back(s);
    if (progress) progress(k + 1, pending.size());
  }
  summary.cache_hits = hits_;
  summary.cache_misses = misses_;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace adaptive_mvs
