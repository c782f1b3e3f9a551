// `amvs render`: writes synthetic multi-view datasets with exact ground-truth depth.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "commands.h"

namespace adaptive_mvs::tools {
namespace {

struct RenderArgs {
  std::string domain = "object-turntable";
  std::string out;
  std::string format = "mvsnet";
  int scenes = 1;
  int views = -1;   // unset: the format's default
  int stride = -1;  // unset: the format's default
  int width = 640;
  int height = 480;
  uint64_t seed = 0;
  int num_depths = 192;
  double noise = std::nan("");  // unset: the domain's own sensor noise
  int supersampling = 2;
  bool realism = false;
  double photo_share = -1;
  bool resume = false;
  int threads = 0;
  bool list_domains = false;
  bool gt_points = false;
  int gt_density = 1;
  double gt_spacing = 0;
};

constexpr int kDefaultViewsMvsnet = 49;
constexpr int kDefaultViewsRgbd = 300;
constexpr int kDefaultStrideMvsnet = 5;

const char* kFooter = R"(What it writes (one folder per scene, named <domain>_<seed>, under --out):
  --format mvsnet  (the DTU test-scan layout plus ground truth; the MVSNet / DTU readers load it)
    <scene>/images/00000000.jpg ...     colour images, JPEG quality 95
    <scene>/cams/00000000_cam.txt ...   'extrinsic' 4x4 world-to-camera, 'intrinsic' 3x3 K, then
                                        DEPTH_MIN DEPTH_INTERVAL DEPTH_NUM DEPTH_MAX (metres; the
                                        range covers that view's true depth with a 2 % margin)
    <scene>/pair.txt                    10 neighbours per view, best first (pose-based score;
                                        score 0 = padding when fewer views overlap)
    <scene>/depths/00000000.pfm ...     ground-truth z-depth in metres, 0 = no surface (sky)
    <scene>/gt_points.ply               with --gt-points: the surface every view sees, sampled
                                        by ray casting the analytic scene (--gt-density^2 rays
                                        per pixel), thinned to --gt-spacing; the reference cloud
                                        for `amvs evaluate --gt-cloud`
  --format rgbd    (the 7-Scenes layout; the RGB-D sequence reader loads it)
    <scene>/frame-000000.color.png      8-bit RGB (lossless PNG, not JPEG as in 7-Scenes)
    <scene>/frame-000000.depth.png      16-bit depth in millimetres, 0 = invalid
    <scene>/frame-000000.pose.txt       4x4 camera-to-world, row-major, metres
    <scene>/camera-intrinsics.txt       3x3 K, valid for colour AND depth (same camera)
Width and height that are multiples of 32 (e.g. the default 640x480, or 640x512 as in the
paper) feed the network without cropping. Units are metres, world z is up, cameras are x right / y down / z forward. Existing files of
the same name are replaced (each file is written atomically); other files are left alone.

How to load it: `amvs info <scene folder>` prints what a reader finds there (views, cameras,
depth range, neighbours); the same folder is what the training and evaluation tools take as
an MVSNet scan or an RGB-D sequence.

Examples:
  amvs render --list-domains
  amvs render --domain all --out data/synthetic --scenes 2          # 8 scans, 49 views each
  amvs render --domain indoor-room --format rgbd --out data/rgbd --views 300
  amvs render --domain low-light-noisy --out /tmp/noisy --noise 0 --width 320 --height 256
Same --seed => identical files; a different seed gives a different scene layout and path.)";

std::string DomainList() {
  std::ostringstream s;
  for (const auto& d : SyntheticDomains()) {
    s << "  " << std::left << std::setw(18) << d.name << d.description << "\n";
  }
  return s.str();
}

std::string Fixed(double v, int digits) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

struct GtPointsSummary {
  size_t points = 0;
  size_t rays_hit = 0;
  double spacing = 0;
  std::string path;
};

// Ground-truth surface points of a rendered scan: every surface point a view sees, from the
// analytic scene itself (not from the stored depth maps), so fused clouds can be scored
// against it. Visible surfaces only, like DTU's structured-light ground truth.
GtPointsSummary WriteGtPoints(const SyntheticSequence& sequence, const std::string& directory,
                              const RenderArgs& a, double median_depth) {
  const SceneRenderer renderer(sequence.scene);
  const PinholeCamera& cam = sequence.camera;
  const int n = a.gt_density;
  std::vector<PointCloud> per_thread;
  const int threads = std::max(
      1, a.threads > 0 ? a.threads : static_cast<int>(std::thread::hardware_concurrency()));
  per_thread.resize(threads);
  auto work = [&](int t) {
    PointCloud& out = per_thread[t];
    for (size_t v = 0; v < sequence.T_world_cam.size(); ++v) {
      const Eigen::Isometry3d& T = sequence.T_world_cam[v];
      for (int row = t; row < cam.height() * n; row += threads) {
        const double y = (row + 0.5) / n - 0.5;
        for (int col = 0; col < cam.width() * n; ++col) {
          const double x = (col + 0.5) / n - 0.5;
          const Eigen::Vector3d dir = T.linear() * cam.Backproject(x, y, 1.0);
          const auto hit = renderer.Intersect(T.translation(), dir);
          if (!hit) continue;
          out.points.push_back(hit->point.cast<float>());
          const Eigen::Vector3f radiance = renderer.Shade(*hit, false);
          Rgb8 c;
          for (int k = 0; k < 3; ++k) {
            const double e =
                std::pow(std::clamp(static_cast<double>(radiance[k]), 0.0, 1.0), 1.0 / 2.2);
            c[k] = static_cast<uint8_t>(std::lround(255 * e));
          }
          out.colors.push_back(c);
        }
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(work, t);
  for (auto& th : pool) th.join();
  PointCloud all;
  for (const PointCloud& p : per_thread) all.Append(p);
  GtPointsSummary s;
  s.rays_hit = all.size();
  // Default spacing: half a pixel's footprint at the median depth, so overlapping views merge
  // while one view's sampling survives.
  s.spacing = a.gt_spacing > 0 ? a.gt_spacing : 0.5 * median_depth / (cam.fx() * n);
  const PointCloud thinned = SelectPoints(all, ThinToMinSpacing(all.points, s.spacing));
  s.points = thinned.size();
  s.path = (std::filesystem::path(directory) / "gt_points.ply").string();
  WritePly(s.path, thinned);
  return s;
}

// The scenes to render: the domains of --domain, the views per scene, the layout.
struct RenderPlan {
  std::vector<std::string> domains;
  int views = 0;
  bool mvsnet = true;  // --format mvsnet, else rgbd
};

// --domain: 'all' or one known domain.
std::vector<std::string> ResolveDomains(const std::string& domain) {
  std::vector<std::string> domains;
  if (domain == "all") {
    for (const auto& d : SyntheticDomains()) domains.push_back(d.name);
    return domains;
  }
  bool known = false;
  for (const auto& d : SyntheticDomains()) known = known || d.name == domain;
  if (!known) {
    throw InputError("--domain",
                     "unknown domain '" + domain + "'; choose 'all' or one of:\n" + DomainList());
  }
  domains.push_back(domain);
  return domains;
}

// Checks the options and resolves the domains and views; throws InputError naming the first
// option that is wrong.
RenderPlan PlanRender(const RenderArgs& a) {
  if (a.out.empty()) {
    throw InputError("--out",
                     "no output directory given; add --out DIR (it is created if "
                     "missing), see amvs render --help");
  }
  if (a.format != "mvsnet" && a.format != "rgbd") {
    throw InputError("--format", "unknown format '" + a.format + "'; use mvsnet or rgbd");
  }
  RenderPlan plan;
  plan.domains = ResolveDomains(a.domain);
  if (a.scenes < 1 || a.scenes > 10000) {
    throw InputError("--scenes", "must be between 1 and 10000, got " + std::to_string(a.scenes));
  }
  plan.mvsnet = a.format == "mvsnet";
  const bool mvsnet = plan.mvsnet;
  plan.views = a.views >= 0 ? a.views : (mvsnet ? kDefaultViewsMvsnet : kDefaultViewsRgbd);
  if (plan.views < 1 || (mvsnet && plan.views < 2)) {
    throw InputError("--views", "must be at least " + std::string(mvsnet ? "2" : "1") +
                                    " (multi-view stereo needs neighbours), got " +
                                    std::to_string(a.views));
  }
  if (a.width < 16 || a.height < 16 || a.width > 8192 || a.height > 8192) {
    throw InputError("--width/--height", "image size " + std::to_string(a.width) + "x" +
                                             std::to_string(a.height) +
                                             " is out of range; use 16..8192 pixels each");
  }
  if (a.num_depths < 2) {
    throw InputError("--num-depths", "must be at least 2, got " + std::to_string(a.num_depths));
  }
  if (a.gt_density < 1 || a.gt_density > 8) {
    throw InputError("--gt-density",
                     "must be 1..8 rays per pixel side, got " + std::to_string(a.gt_density));
  }
  if (!(a.gt_spacing >= 0)) throw InputError("--gt-spacing", "must be >= 0 (0 = automatic)");
  if (a.gt_points && a.format != "mvsnet") {
    throw InputError("--gt-points", "only with --format mvsnet (the scan `amvs fuse` reads)");
  }
  if (a.stride == 0 || a.stride < -1 || a.stride > 1000) {
    throw InputError("--stride", "must be 1..1000 frames, got " + std::to_string(a.stride));
  }
  if (a.threads < 0) {
    throw InputError("--threads", "must be >= 0 (0 = all cores), got " + std::to_string(a.threads));
  }
  if (!std::isnan(a.noise) && !(a.noise >= 0 && a.noise <= 1)) {
    throw InputError("--noise", "must be in [0, 1] (std of the noise on [0, 1] pixel values)");
  }
  return plan;
}

// The k-th scene of `domain` (seed --seed + k).
SyntheticSequenceRequest SceneRequest(const RenderArgs& a, const RenderPlan& plan,
                                      const std::string& domain, int k) {
  SyntheticSequenceRequest request;
  request.domain = domain;
  request.seed = a.seed + static_cast<uint64_t>(k);
  request.num_views = plan.views;
  request.width = a.width;
  request.height = a.height;
  request.frame_stride = a.stride > 0 ? a.stride : (plan.mvsnet ? kDefaultStrideMvsnet : 1);
  request.noise_sigma = std::isnan(a.noise) ? -1 : a.noise;
  request.supersampling = a.supersampling;
  request.realism = a.realism;
  request.photo_share = a.photo_share;
  return request;
}

// Renders and writes one scene (and its ground-truth points with --gt-points), then its
// .complete marker; appends what it wrote to *rows and *gt_rows.
void RenderScene(const RenderArgs& a, const RenderPlan& plan, const std::string& domain, int k,
                 bool tty, std::vector<SyntheticExportSummary>* rows,
                 std::vector<GtPointsSummary>* gt_rows) {
  const SyntheticSequence sequence = BuildSyntheticSequence(SceneRequest(a, plan, domain, k));
  SyntheticExportOptions options;
  options.num_depths = a.num_depths;
  options.num_threads = a.threads;
  options.progress = [&](int done, int total, double seconds) {
    std::ostringstream line;
    line << "[" << sequence.name << "] view " << done << "/" << total << " (" << Fixed(seconds, 2)
         << " s)";
    if (tty) {
      std::cerr << "\r" << line.str() << "   " << (done == total ? "\n" : "") << std::flush;
    } else {
      std::cerr << line.str() << "\n";
    }
  };
  rows->push_back(plan.mvsnet ? ExportMvsnet(sequence, a.out, options)
                              : ExportRgbd(sequence, a.out, options));
  if (a.gt_points) {
    const auto t0 = std::chrono::steady_clock::now();
    gt_rows->push_back(WriteGtPoints(sequence, rows->back().directory, a,
                                     0.5 * (rows->back().depth_min + rows->back().depth_max)));
    std::cerr << "[" << sequence.name << "] ground-truth points: " << gt_rows->back().points << " ("
              << Fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                       1)
              << " s)\n";
  }
  std::ofstream(std::filesystem::path(rows->back().directory) / ".complete") << "complete\n";
}

void PrintRenderSummary(const RenderArgs& a, const std::vector<SyntheticExportSummary>& rows,
                        const std::vector<GtPointsSummary>& gt_rows, int skipped, double total) {
  std::cout << "Rendered " << rows.size() << " scene(s) in " << a.format << " format under "
            << a.out << " in " << Fixed(total, 1) << " s"
            << (skipped > 0 ? " (" + std::to_string(skipped) + " complete ones skipped)" : "")
            << ":\n";
  for (const SyntheticExportSummary& s : rows) {
    std::string files;
    for (const auto& [name, count] : s.file_counts) {
      files += (files.empty() ? "" : ", ") + std::to_string(count) + " " + name;
    }
    std::cout << "  " << s.directory << "\n"
              << "    " << s.num_views << " views, " << s.width << "x" << s.height << ", depth "
              << Fixed(s.depth_min, 3) << " - " << Fixed(s.depth_max, 3) << " m, valid depth "
              << Fixed(100 * s.valid_fraction, 1) << " %, " << files << ", " << Fixed(s.seconds, 1)
              << " s\n";
    for (const GtPointsSummary& g : gt_rows) {
      if (g.path.rfind(s.directory, 0) != 0) continue;
      std::cout << "    ground-truth surface points: " << g.points << " (of " << g.rays_hit
                << " ray hits, thinned to " << Fixed(g.spacing, 5) << " m spacing) in " << g.path
                << "\n";
    }
    if (s.depth_pixels_out_of_range > 0) {
      std::cout << "    note: " << s.depth_pixels_out_of_range
                << " depth pixels beyond 65.534 m were stored as 0 (invalid)\n";
    }
  }
  std::cout << "Inspect a scene with: amvs info " << (rows.empty() ? a.out : rows.front().directory)
            << "\n";
}

void RunRender(const RenderArgs& a) {
  if (a.list_domains) {
    std::cout << "Synthetic domains (amvs render --domain NAME, or --domain all):\n"
              << DomainList();
    return;
  }
  const RenderPlan plan = PlanRender(a);
  const bool tty = ::isatty(STDERR_FILENO);
  std::vector<SyntheticExportSummary> rows;
  std::vector<GtPointsSummary> gt_rows;
  const auto start = std::chrono::steady_clock::now();
  int skipped = 0;
  for (const std::string& domain : plan.domains) {
    for (int k = 0; k < a.scenes; ++k) {
      // A scene folder is whole once its marker is written (after every file of the scene).
      const std::string name = domain + "_" + std::to_string(a.seed + static_cast<uint64_t>(k));
      const std::filesystem::path marker = std::filesystem::path(a.out) / name / ".complete";
      if (a.resume && std::filesystem::exists(marker)) {
        ++skipped;
        continue;
      }
      RenderScene(a, plan, domain, k, tty, &rows, &gt_rows);
    }
  }
  const double total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  PrintRenderSummary(a, rows, gt_rows, skipped, total);
}

void AddRenderCommand(CLI::App& parent) {
  auto args = std::make_shared<RenderArgs>();
  CLI::App* cmd = parent.add_subcommand(
      "render",
      "Render synthetic multi-view datasets with exact ground-truth depth (MVSNet or RGB-D "
      "layout), deterministic by seed");
  cmd->footer(kFooter);
  cmd->add_option("--domain", args->domain,
                  "Scene family: object-turntable, indoor-room, outdoor-facades, "
                  "low-light-noisy, warehouse-aisle, or 'all' (see --list-domains)")
      ->capture_default_str();
  cmd->add_option("--out", args->out, "Output directory (required; created if missing)");
  cmd->add_option("--format", args->format, "mvsnet (DTU test layout + depths/) or rgbd (7-Scenes)")
      ->capture_default_str();
  cmd->add_option("--scenes", args->scenes,
                  "Scenes per domain, seeds seed .. seed+K-1, folders <domain>_<seed>")
      ->capture_default_str();
  cmd->add_option("--views", args->views, "Views per scene (default 49 for mvsnet, 300 for rgbd)");
  cmd->add_option("--stride", args->stride,
                  "Keep every k-th frame of the 30 Hz handheld / robot paths (default 5 for "
                  "mvsnet: wider baselines; 1 for rgbd: a 30 Hz sequence). Orbits ignore it");
  cmd->add_option("--width", args->width, "Image width in pixels")->capture_default_str();
  cmd->add_option("--height", args->height, "Image height in pixels")->capture_default_str();
  cmd->add_option("--seed", args->seed, "First seed")->capture_default_str();
  cmd->add_option("--num-depths", args->num_depths, "DEPTH_NUM written to cam.txt (mvsnet)")
      ->capture_default_str();
  cmd->add_option("--noise", args->noise,
                  "Override the domain's sensor noise: Gaussian std on [0, 1] pixel values "
                  "(0 = noise-free)");
  cmd->add_option("--supersampling", args->supersampling,
                  "n x n colour samples per pixel against aliasing (1..8)")
      ->capture_default_str();
  cmd->add_flag("--realism", args->realism,
                "Training-corpus realism: photographs on surfaces, untextured and glossy or "
                "mirror-like surfaces, exposure drift, sensor noise, motion blur, pauses and "
                "pure rotations (docs/DATASETS.md)");
  cmd->add_option("--photo-share", args->photo_share,
                  "Share of surfaces painted with installed photographs (wallpaper packages or "
                  "AMVS_PHOTO_DIRS); < 0 = 0.55 with --realism, else 0")
      ->capture_default_str();
  cmd->add_flag("--resume", args->resume,
                "Skip scenes whose folder is complete (holds .complete) from an earlier run");
  cmd->add_option("--threads", args->threads, "Render threads (0 = all cores)")
      ->capture_default_str();
  cmd->add_flag("--gt-points", args->gt_points,
                "Also write <scene>/gt_points.ply, the visible surface sampled from the scene "
                "(ground truth for amvs evaluate --gt-cloud; mvsnet format)");
  cmd->add_option("--gt-density", args->gt_density,
                  "Ground-truth rays per pixel side (n x n per pixel, 1..8)")
      ->capture_default_str();
  cmd->add_option("--gt-spacing", args->gt_spacing,
                  "Minimum spacing of the ground-truth points in metres (0 = half a pixel's "
                  "footprint at the median depth)")
      ->capture_default_str();
  cmd->add_flag("--list-domains", args->list_domains, "List the domains and exit");
  cmd->callback([args]() { RunRender(*args); });
}

const CommandRegistration kRegistration(10, AddRenderCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
