// What the tests share: scratch folders, small rendered scans and posed frames, the default
// weights, and random network inputs. Defined in test_support.cpp, built once into the
// amvs_test_support library that every test links.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "adaptive_mvs/pipeline/keyframe_selector.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"

namespace adaptive_mvs {
struct MvsInput;
}  // namespace adaptive_mvs

namespace adaptive_mvs::test {

// A fresh, empty folder for one test's files: <$TMPDIR or /tmp>/<prefix>_XXXXXX (mkdtemp), so
// that tests running side by side never share one. The caller removes it.
std::string MakeScratchDir(const std::string& prefix);
// The same, named after the running gtest test: amvs_<tag>_<test>_XXXXXX.
std::filesystem::path TestScratchDir(const std::string& tag);

// models/adaptive_mvs_default.pt of the source tree.
std::string DefaultModelFile();

// A small rendered sequence with exact ground truth, rendered without supersampling unless
// asked: `views` views of `domain` at width x height.
struct SmallScan {
  std::string domain = "object-turntable";
  int views = 8;
  int width = 160;
  int height = 128;
  uint64_t seed = 3;
  int supersampling = 1;
  int frame_stride = 1;
};
SyntheticSequence RenderSmallScan(const SmallScan& scan = {});
// The scan written in the MVSNet layout under `root` (renderer threads: 1; num_depths: the
// DEPTH_NUM of its cams, 0 = the exporter's default). Returns the scan's folder.
std::string ExportSmallScan(const SmallScan& scan, const std::string& root, int num_depths = 0);

// A robot-like sequence of `views` frames (every `stride`-th of the 30 Hz path) at w x h, with
// stamps 0.1 s apart and the frame id camera_optical.
std::vector<Frame> RenderFrames(const std::string& domain, int views, int w, int h, int stride = 3,
                                uint64_t seed = 3);

// "%08d": the file stem of a view in the MVSNet layout.
std::string ViewName(int id);

// A random but geometrically valid network input: `views` views of `batch` samples at h x w,
// the reference at the origin and view v at v * step, all looking down +z, with `depths`
// hypotheses from d0 to d1 m. Images from at::rand (seed with at::manual_seed).
MvsInput RandomMvsInput(int64_t batch, int64_t views, int64_t h, int64_t w, int64_t depths,
                        double d0, double d1, const Eigen::Vector3d& step);

}  // namespace adaptive_mvs::test
