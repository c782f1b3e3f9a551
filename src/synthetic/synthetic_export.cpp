#include "adaptive_mvs/synthetic/synthetic_export.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/geometry/view_selection.h"

namespace adaptive_mvs {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

void ValidateExport(const SyntheticSequence& s, const SyntheticExportOptions& o,
                    const std::string& out_root) {
  if (out_root.empty()) throw InputError("output directory", "no output directory given");
  if (o.num_depths < 2) {
    throw InputError("export options",
                     "num_depths must be at least 2, got " + std::to_string(o.num_depths));
  }
  if (o.num_neighbors < 1) throw InputError("export options", "num_neighbors must be >= 1");
  if (o.jpeg_quality < 1 || o.jpeg_quality > 100) {
    throw InputError("export options", "jpeg_quality must be 1..100");
  }
  if (!(o.depth_margin >= 0 && o.depth_margin < 0.5)) {
    throw InputError("export options", "depth_margin must be in [0, 0.5)");
  }
  if (s.T_world_cam.empty() || s.T_world_cam.size() != s.render_options.size()) {
    throw InputError("synthetic sequence '" + s.name + "'",
                     "needs one pose and one set of render options per view");
  }
}

struct DepthStats {
  double min = 0, max = 0, median = 0, valid_fraction = 0;
};

DepthStats ComputeDepthStats(const cv::Mat& depth) {
  std::vector<float> valid;
  valid.reserve(depth.total());
  for (int v = 0; v < depth.rows; ++v) {
    const float* row = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u) {
      if (row[u] > 0) valid.push_back(row[u]);
    }
  }
  DepthStats s;
  if (valid.empty()) return s;
  const auto [lo, hi] = std::minmax_element(valid.begin(), valid.end());
  s.min = *lo;
  s.max = *hi;
  auto mid = valid.begin() + valid.size() / 2;
  std::nth_element(valid.begin(), mid, valid.end());
  s.median = *mid;
  s.valid_fraction = static_cast<double>(valid.size()) / depth.total();
  return s;
}

cv::Mat ToBgr8(const cv::Mat& rgb) {
  cv::Mat bgr, out;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  bgr.convertTo(out, CV_8UC3, 255.0);  // rounds and saturates
  return out;
}

void WriteImage(const std::string& path, const cv::Mat& image, const std::vector<int>& params) {
  WriteWithTemporaryPath(path,
                         [&](const std::string& tmp) { return cv::imwrite(tmp, image, params); });
}

void WriteMatrixFile(const std::string& path, const Eigen::MatrixXd& M) {
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << std::scientific << std::setprecision(17);
        for (int r = 0; r < M.rows(); ++r) {
          for (int c = 0; c < M.cols(); ++c) out << M(r, c) << (c + 1 < M.cols() ? " " : "\n");
        }
      },
      false);
}

// Renders every view in turn, handing each to `consume`; gathers the summary.
template <typename Consume>
SyntheticExportSummary RenderAll(const SyntheticSequence& s, const std::string& directory,
                                 const std::string& format, const SyntheticExportOptions& o,
                                 Consume consume) {
  const auto start = Clock::now();
  SceneRenderer::Config config;
  config.num_threads = o.num_threads;
  const SceneRenderer renderer(s.scene, config);
  SyntheticExportSummary summary;
  summary.directory = directory;
  summary.format = format;
  summary.num_views = static_cast<int>(s.T_world_cam.size());
  summary.width = s.camera.width();
  summary.height = s.camera.height();
  summary.depth_min = std::numeric_limits<double>::infinity();
  double valid_sum = 0;
  for (int i = 0; i < summary.num_views; ++i) {
    const auto view_start = Clock::now();
    const RenderedView view = renderer.Render(s.camera, s.T_world_cam[i], s.render_options[i]);
    const DepthStats stats = ComputeDepthStats(view.depth);
    if (stats.valid_fraction > 0) {
      summary.depth_min = std::min(summary.depth_min, stats.min);
      summary.depth_max = std::max(summary.depth_max, stats.max);
    }
    valid_sum += stats.valid_fraction;
    consume(i, view, stats);
    if (o.progress) {
      o.progress(i + 1, summary.num_views,
                 std::chrono::duration<double>(Clock::now() - view_start).count());
    }
  }
  if (!std::isfinite(summary.depth_min)) summary.depth_min = 0;
  summary.valid_fraction = valid_sum / std::max(1, summary.num_views);
  summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return summary;
}

}  // namespace

std::string MvsnetViewName(int view) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%08d", view);
  return buffer;
}

std::string RgbdFramePrefix(int frame) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "frame-%06d", frame);
  return buffer;
}

SyntheticExportSummary ExportMvsnet(const SyntheticSequence& s, const std::string& out_root,
                                    const SyntheticExportOptions& o) {
  ValidateExport(s, o, out_root);
  const fs::path dir = fs::path(out_root) / s.name;
  for (const char* sub : {"images", "cams", "depths"}) CreateDirectories((dir / sub).string());
  const std::vector<int> jpeg_params = {cv::IMWRITE_JPEG_QUALITY, o.jpeg_quality};
  std::vector<double> median_depth(s.T_world_cam.size(), 0);

  SyntheticExportSummary summary = RenderAll(
      s, dir.string(), "mvsnet", o, [&](int i, const RenderedView& view, const DepthStats& stats) {
        const std::string name = MvsnetViewName(i);
        WriteImage((dir / "images" / (name + ".jpg")).string(), ToBgr8(view.image), jpeg_params);
        WritePfm((dir / "depths" / (name + ".pfm")).string(), view.depth);
        // A view that sees nothing (all sky) falls back to the sequence's range.
        double lo = stats.valid_fraction > 0 ? stats.min : s.depth_min;
        double hi = stats.valid_fraction > 0 ? stats.max : s.depth_max;
        if (!(lo > 0) || !(hi > lo)) {
          lo = std::max(lo, 0.1);
          hi = std::max(hi, lo * 2);
        }
        MvsnetCam cam;
        cam.T_cam_world = s.T_world_cam[i].inverse().matrix();
        cam.K = s.camera.K();
        cam.depth_min = lo * (1 - o.depth_margin);
        cam.depth_max = hi * (1 + o.depth_margin);
        cam.depth_num = o.num_depths;
        cam.depth_interval = (cam.depth_max - cam.depth_min) / (o.num_depths - 1);
        WriteMvsnetCam((dir / "cams" / (name + "_cam.txt")).string(), cam);
        median_depth[i] = stats.valid_fraction > 0 ? stats.median : 0.5 * (lo + hi);
      });

  const int n = summary.num_views;
  const int keep = std::min(o.num_neighbors, n - 1);
  std::vector<PairEntry> pairs(n);
  for (int i = 0; i < n; ++i) {
    std::vector<double> scores(n, 0);
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      scores[j] =
          PoseScore(s.camera, s.T_world_cam[i], s.camera, s.T_world_cam[j], median_depth[i]);
    }
    pairs[i].ref = i;
    pairs[i].sources = SelectTopViews(scores, keep, i);
    // Keep the fixed-length lists that MVSNet readers expect: when too few views overlap, pad
    // with the nearest cameras at score 0 so that a reader can tell them apart.
    if (static_cast<int>(pairs[i].sources.size()) < keep) {
      std::vector<std::pair<double, int>> by_distance;
      for (int j = 0; j < n; ++j) {
        if (j == i || scores[j] > 0) continue;
        by_distance.emplace_back(
            (s.T_world_cam[i].translation() - s.T_world_cam[j].translation()).norm(), j);
      }
      std::sort(by_distance.begin(), by_distance.end());
      for (const auto& [d, j] : by_distance) {
        if (static_cast<int>(pairs[i].sources.size()) >= keep) break;
        pairs[i].sources.emplace_back(j, 0.0);
      }
    }
  }
  WritePairFile((dir / "pair.txt").string(), pairs);
  summary.file_counts = {{"images", n}, {"cams", n}, {"depths", n}, {"pair.txt", 1}};
  return summary;
}

SyntheticExportSummary ExportRgbd(const SyntheticSequence& s, const std::string& out_root,
                                  const SyntheticExportOptions& o) {
  ValidateExport(s, o, out_root);
  const fs::path dir = fs::path(out_root) / s.name;
  CreateDirectories(dir.string());
  WriteMatrixFile((dir / "camera-intrinsics.txt").string(), s.camera.K());
  const std::vector<int> png_params = {cv::IMWRITE_PNG_COMPRESSION, 3};
  long long clipped = 0;

  SyntheticExportSummary summary = RenderAll(
      s, dir.string(), "rgbd", o, [&](int i, const RenderedView& view, const DepthStats&) {
        const std::string prefix = (dir / RgbdFramePrefix(i)).string();
        WriteImage(prefix + ".color.png", ToBgr8(view.image), png_params);
        cv::Mat depth_mm(view.depth.size(), CV_16UC1);
        for (int v = 0; v < view.depth.rows; ++v) {
          const float* in = view.depth.ptr<float>(v);
          uint16_t* out = depth_mm.ptr<uint16_t>(v);
          for (int u = 0; u < view.depth.cols; ++u) {
            const double mm = std::round(in[u] * 1000.0);
            // 65535 means invalid in the 7-Scenes convention; farther depths cannot be stored.
            if (mm > 65534) ++clipped;
            out[u] = (in[u] > 0 && mm <= 65534) ? static_cast<uint16_t>(mm) : 0;
          }
        }
        WriteImage(prefix + ".depth.png", depth_mm, png_params);
        WriteMatrixFile(prefix + ".pose.txt", s.T_world_cam[i].matrix());
      });
  const int n = summary.num_views;
  summary.file_counts = {{"color", n}, {"depth", n}, {"pose", n}, {"camera-intrinsics.txt", 1}};
  summary.depth_pixels_out_of_range = clipped;
  return summary;
}

}  // namespace adaptive_mvs
