// `amvs fuse`: MVSNet-style multi-view depth fusion of per-view depth maps into a point cloud.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/fusion/depth_fusion.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "commands.h"

namespace adaptive_mvs::tools {
namespace {
namespace fs = std::filesystem;

struct FuseOptions {
  std::string input;
  std::string out;
  MvsnetFusionLayout layout;
  DepthFusionConfig config;
  ConfigFieldNamer flags;  // the flags bound to config's fields, for its Validate's messages
  std::string camera_scaling = "auto";
  int limit = 0;
};

const char* kFuseFooter =
    R"(Input: a scene folder in the layout `amvs infer` writes (or a folder of such scenes):
  SCENE/depth_est/<id:08>.pfm    depth maps (--depth-dir; default depth_est/, else depths/)
  SCENE/confidence/<id:08>.pfm   confidence in [0, 1] (--conf-dir; absent => 1 everywhere)
  SCENE/cams/<id:08>_cam.txt     MVSNet cameras at the resolution of images/
  SCENE/images/<id:08>.jpg       colour; also tells the resolution the cams belong to
  SCENE/pair.txt                 neighbours per reference view
Depth maps smaller than the images (amvs infer writes 1/4 size) get the intrinsics scaled to
them: --cam-scaling stride (MVSNet: depth pixel j on image pixel k*j, when the image is exactly
k times larger) or resize (cv::resize pixel-centre convention); auto picks stride for integer
ratios. Relative folders are relative to the scene folder.

Per reference view, each pixel with confidence > --conf is projected into its first
--num-neighbors sources, their depth sampled and projected back; a source agrees when the
reprojection error is < --reproj-px (reference depth-map pixels) and the relative depth
difference < --rel-depth. Pixels with >= --min-views agreeing sources are kept, at the mean of
their depth and the agreeing reprojected depths, and back-projected with the image's colour.

Output: binary little-endian PLY: float x y z, uchar red green blue, float confidence,
int num_views (agreeing sources). -o FILE.ply for one scene; for a folder of scenes -o DIR gets
DIR/<scene>.ply. Depth maps are read on demand through an LRU cache of --cache views.

Examples:
  amvs fuse results/indoor-room_0 -o indoor.ply
  amvs fuse data/synthetic/indoor-room_0 --depth-dir depths -o gt_fused.ply   # exact depths
  amvs fuse data/synthetic/indoor-room_0 --depth-dir depths --min-views 0 --conf 0 -o all.ply)";

std::string Fixed(double v, int digits) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

// The scenes under `input`: itself when it has a pair file, else its sub-folders that do.
std::vector<fs::path> FindScenes(const FuseOptions& o) {
  const fs::path in(o.input);
  if (!fs::is_directory(in)) {
    throw InputError(o.input,
                     "input is not a folder (give a scene folder with depth maps, "
                     "cams/ and pair.txt, or a folder of such scenes)");
  }
  const fs::path pair(o.layout.pair_file);
  if (pair.is_absolute() || fs::exists(in / pair)) return {in};
  std::vector<fs::path> scenes;
  for (const auto& entry : fs::directory_iterator(in)) {
    if (entry.is_directory() && fs::exists(entry.path() / pair)) scenes.push_back(entry.path());
  }
  std::sort(scenes.begin(), scenes.end());
  if (scenes.empty()) {
    throw InputError(o.input, "no " + o.layout.pair_file +
                                  " here nor in any sub-folder: not a "
                                  "scene (or folder of scenes) in the amvs infer / MVSNet layout");
  }
  return scenes;
}

// Whether -o is a folder that gets one <scene>.ply per scene (created here) rather than one
// .ply file: one scene writes a .ply file (or into an existing folder), several a folder.
// Anything else with an extension (f.txt) is a mistake, not a folder to create.
bool OutputIsFolder(const FuseOptions& o, size_t num_scenes) {
  const std::string ext = fs::path(o.out).extension().string();
  const bool many = num_scenes > 1 || fs::is_directory(o.out) || ext != ".ply";
  if (many && !fs::is_directory(o.out) && !ext.empty()) {
    throw InputError(
        "-o", "'" + o.out + "' is neither a .ply file" +
                  (num_scenes > 1 ? std::string(" (there are several scenes)") : std::string()) +
                  " nor a folder; give FILE.ply for one scene or a folder name "
                  "without an extension");
  }
  if (many) CreateDirectories(o.out);
  return many;
}

void PrintThresholds(const FuseOptions& o) {
  const ConsistencyConfig& c = o.config.consistency;
  std::cout << "amvs fuse: thresholds: reprojection error < " << c.max_reprojection_px
            << " px (reference depth-map pixels), relative depth difference < "
            << c.max_relative_depth << ", agreeing views >= " << c.min_consistent_views
            << " of the first " << o.config.max_neighbours << " pair.txt sources, confidence > "
            << c.min_confidence << "; camera scaling " << o.camera_scaling << ", cache "
            << std::max(o.config.cache_views, o.config.max_neighbours + 1) << " views\n";
}

// Only the first `limit` references that have depth (a quick look at a long scan).
DepthFusionSummary FuseFirstReferences(MvsnetDepthFusion& fusion, int limit, PointCloud* cloud) {
  DepthFusionSummary s;
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < fusion.pairs().size() && static_cast<int>(s.views.size()) < limit; ++i) {
    if (!fusion.HasDepth(fusion.pairs()[i].ref)) continue;
    const ViewFusionStats v = fusion.FuseReference(i, cloud);
    s.valid_pixels += v.valid_pixels;
    s.confident_pixels += v.confident_pixels;
    s.kept_pixels += v.kept_pixels;
    s.views.push_back(v);
  }
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  s.cache_hits = fusion.cache_hits();
  s.cache_misses = fusion.cache_misses();
  return s;
}

// The scene's block of the report: what was read, what was kept, where it went.
void PrintSceneSummary(const fs::path& scene, const MvsnetDepthFusion& fusion,
                       const DepthFusionSummary& s, size_t points, const std::string& out,
                       const ConsistencyConfig& c) {
  const double seconds = std::max(s.seconds, 1e-9);
  int missing = 0, starved = 0;
  for (const auto& v : s.views) {
    missing += v.neighbours_missing;
    starved += v.neighbours_used < c.min_consistent_views;
  }
  const auto pct = [](long long a, long long b) {
    return Fixed(b > 0 ? 100.0 * a / b : 0.0, 1) + " %";
  };
  std::cout << "  scene " << scene.string() << "\n"
            << "    depth maps: " << fusion.layout().depth_dir << " ("
            << (s.depth_width > 0
                    ? std::to_string(s.depth_width) + "x" + std::to_string(s.depth_height)
                    : std::string("-"))
            << (s.image_width > 0 ? ", images " + std::to_string(s.image_width) + "x" +
                                        std::to_string(s.image_height)
                                  : std::string(", no images"))
            << "), confidence: "
            << (fusion.has_confidence() ? fusion.layout().confidence_dir
                                        : std::string("none (1 everywhere)"))
            << "\n"
            << "    reference views fused: " << s.views.size();
  if (!s.skipped_references.empty()) {
    std::cout << " (" << s.skipped_references.size() << " in pair.txt without a depth map)";
  }
  if (missing > 0) std::cout << ", " << missing << " neighbour slots without a depth map";
  std::cout << "\n"
            << "    pixels: " << s.valid_pixels << " valid, " << s.confident_pixels
            << " confident (" << pct(s.confident_pixels, s.valid_pixels) << "), " << s.kept_pixels
            << " consistent and kept (" << pct(s.kept_pixels, s.valid_pixels) << ")\n"
            << "    points kept: " << points << " in " << Fixed(s.seconds, 2)
            << " s = " << Fixed(points / seconds, 0) << " points/s ("
            << Fixed(s.valid_pixels / seconds / 1e6, 2) << " M input pixels/s), cache "
            << s.cache_hits << " hits / " << s.cache_misses << " loads\n"
            << "    wrote " << out << "\n";
  if (starved > 0) {
    std::cout << "    note: " << starved << " reference view(s) have fewer than --min-views "
              << c.min_consistent_views << " neighbours with a depth map and contribute no "
              << "points; lower --min-views or point --pair at a pair.txt with more sources\n";
  }
}

// Fuses one scene into `out` and reports it; returns its summary and sets *points.
DepthFusionSummary FuseScene(const FuseOptions& o, const fs::path& scene, const std::string& out,
                             bool tty, size_t* points) {
  MvsnetFusionLayout layout = o.layout;
  layout.scene_dir = scene.string();
  MvsnetDepthFusion fusion(layout, o.config);
  PointCloud cloud;
  DepthFusionSummary s;
  if (o.limit > 0) {
    s = FuseFirstReferences(fusion, o.limit, &cloud);
  } else {
    s = fusion.FuseAll(&cloud, [&](size_t done, size_t total) {
      if (tty) {
        std::cerr << "\r  [" << scene.filename().string() << "] view " << done << "/" << total
                  << "   " << (done == total ? "\n" : "") << std::flush;
      }
    });
  }
  WritePly(out, cloud);
  PrintSceneSummary(scene, fusion, s, cloud.size(), out, o.config.consistency);
  *points = cloud.size();
  return s;
}

void RunFuse(FuseOptions& o) {
  o.config.camera_scaling = ParseCameraScaling(o.camera_scaling, "--cam-scaling");
  o.config.Validate(o.flags);
  if (o.limit < 0) throw InputError("--limit", "must be >= 0");
  const std::vector<fs::path> scenes = FindScenes(o);
  const bool many = OutputIsFolder(o, scenes.size());
  PrintThresholds(o);
  const bool tty = ::isatty(STDERR_FILENO);
  long long total_points = 0;
  double total_seconds = 0;
  for (const fs::path& scene : scenes) {
    const std::string out =
        many ? (fs::path(o.out) / (scene.filename().string() + ".ply")).string() : o.out;
    size_t points = 0;
    const DepthFusionSummary s = FuseScene(o, scene, out, tty, &points);
    total_points += static_cast<long long>(points);
    total_seconds += s.seconds;
  }
  if (scenes.size() > 1) {
    std::cout << "  total: " << total_points << " points from " << scenes.size() << " scenes in "
              << Fixed(total_seconds, 2)
              << " s = " << Fixed(total_points / std::max(total_seconds, 1e-9), 0) << " points/s\n";
  }
}

void AddFuseCommand(CLI::App& parent) {
  auto o = std::make_shared<FuseOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "fuse", "Fuse per-view depth maps into a coloured point cloud (MVSNet-style consistency)");
  cmd->footer(kFuseFooter);
  cmd->add_option("input", o->input, "Scene folder (or a folder of scene folders)")->required();
  cmd->add_option("-o,--out", o->out, "Output .ply (one scene) or folder (several)")->required();
  cmd->add_option("--depth-dir", o->layout.depth_dir,
                  "Depth folder, e.g. depths for the renderer's ground truth (default: depth_est, "
                  "else depths)");
  cmd->add_option("--conf-dir", o->layout.confidence_dir,
                  "Confidence folder, or 'none' (default: confidence/ when fusing depth_est/)");
  cmd->add_option("--cams-dir", o->layout.cams_dir, "Camera folder")->capture_default_str();
  cmd->add_option("--images-dir", o->layout.images_dir, "Image folder")->capture_default_str();
  cmd->add_option("--pair", o->layout.pair_file, "Pair file")->capture_default_str();
  // A flag bound to a field of the fusion config, named in its Validate's messages.
  const auto config_flag = [&](const std::string& flag, auto& member, const std::string& help) {
    o->flags.AddName(member, flag);
    return cmd->add_option(flag, member, help);
  };
  config_flag("--reproj-px", o->config.consistency.max_reprojection_px,
              "Max reprojection error, pixels of the reference depth map")
      ->capture_default_str();
  config_flag("--rel-depth", o->config.consistency.max_relative_depth,
              "Max relative depth difference")
      ->capture_default_str();
  config_flag("--min-views", o->config.consistency.min_consistent_views,
              "Min agreeing neighbour views (0 = keep every confident pixel)")
      ->capture_default_str();
  config_flag("--conf", o->config.consistency.min_confidence, "Keep pixels with confidence > this")
      ->capture_default_str();
  config_flag("--num-neighbors", o->config.max_neighbours,
              "Sources per reference, the first of pair.txt")
      ->capture_default_str();
  config_flag("--cache", o->config.cache_views,
              "Depth maps kept in memory (at least --num-neighbors + 1)")
      ->capture_default_str();
  cmd->add_option("--cam-scaling", o->camera_scaling,
                  "auto, stride or resize: how cams/ at image size map to smaller depth maps")
      ->capture_default_str();
  config_flag("--cam-scale", o->config.image_scale,
              "Image size / depth size for views without an image (0 = need images)")
      ->capture_default_str();
  config_flag("--threads", o->config.consistency.num_threads, "Threads (0 = all cores)")
      ->capture_default_str();
  cmd->add_option("--limit", o->limit, "Only the first K reference views (0 = all)");
  cmd->callback([o]() { RunFuse(*o); });
}

const CommandRegistration kRegistration(40, AddFuseCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
