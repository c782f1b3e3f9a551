// Renders a synthetic sequence and writes it to disk in layouts the project's readers load.
//
// MVSNet / DTU-test layout, <out>/<name>/:
//   images/{:08}.jpg       colour, JPEG quality 95
//   cams/{:08}_cam.txt     extrinsic (4x4 world-to-camera), intrinsic (3x3 K), and
//                          DEPTH_MIN DEPTH_INTERVAL DEPTH_NUM DEPTH_MAX covering that view's
//                          ground-truth depth with a small margin
//   pair.txt               per view up to 10 neighbours, best first, scored by PoseScore at the
//                          view's median ground-truth depth
//   depths/{:08}.pfm       ground-truth z-depth in metres, 0 = invalid (sky / background)
// RGB-D layout (7-Scenes), <out>/<name>/:
//   frame-%06d.color.png   8-bit RGB, lossless
//   frame-%06d.depth.png   16-bit z-depth in millimetres, 0 = invalid
//   frame-%06d.pose.txt    4x4 camera-to-world, row-major, metres
//   camera-intrinsics.txt  3x3 K
// Every file is written atomically; files of the same name are replaced.
#pragma once

#include <functional>
#include <map>
#include <string>

#include "adaptive_mvs/synthetic/synthetic_domains.h"

namespace adaptive_mvs {

struct SyntheticExportOptions {
  int num_depths = 192;        // DEPTH_NUM of cam.txt
  int num_neighbors = 10;      // pair.txt entries per view (fewer when there are fewer views)
  double depth_margin = 0.02;  // relative margin around the ground-truth depth range
  int jpeg_quality = 95;
  int num_threads = 0;  // renderer threads, 0 = hardware concurrency
  // Called after each view with (views done, total views, seconds that view took).
  std::function<void(int, int, double)> progress;
};

struct SyntheticExportSummary {
  std::string directory;  // <out>/<name>
  std::string format;     // "mvsnet" or "rgbd"
  int num_views = 0;
  int width = 0, height = 0;
  double depth_min = 0, depth_max = 0;     // over the valid ground-truth depth of all views
  double valid_fraction = 0;               // mean fraction of pixels with valid depth
  std::map<std::string, int> file_counts;  // e.g. "images" -> 49
  // RGB-D only: valid depths beyond the 16-bit millimetre range, stored as 0 (invalid).
  long long depth_pixels_out_of_range = 0;
  double seconds = 0;
};

// Throws InputError naming the path when a directory cannot be created or a file not written,
// and for options out of range (num_depths >= 2, num_neighbors >= 1, jpeg_quality 1..100).
SyntheticExportSummary ExportMvsnet(const SyntheticSequence& sequence, const std::string& out_root,
                                    const SyntheticExportOptions& options = {});
SyntheticExportSummary ExportRgbd(const SyntheticSequence& sequence, const std::string& out_root,
                                  const SyntheticExportOptions& options = {});

// Name formatting shared with the tests: "00000012", "frame-000012".
std::string MvsnetViewName(int view);
std::string RgbdFramePrefix(int frame);

}  // namespace adaptive_mvs
