#include "test_support.h"

#include <gtest/gtest.h>
#include <stdlib.h>  // mkdtemp
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/model/mvs_net.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"

namespace adaptive_mvs::test {
namespace fs = std::filesystem;

std::string MakeScratchDir(const std::string& prefix) {
  const char* tmp = std::getenv("TMPDIR");
  std::string tmpl = std::string(tmp && *tmp ? tmp : "/tmp") + "/" + prefix + "_XXXXXX";
  if (mkdtemp(tmpl.data()) == nullptr) {
    throw std::runtime_error("cannot make a scratch folder " + tmpl + ": " + std::strerror(errno));
  }
  return tmpl;
}

fs::path TestScratchDir(const std::string& tag) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return MakeScratchDir("amvs_" + tag + (info ? "_" + std::string(info->name()) : ""));
}

std::string DefaultModelFile() {
  return std::string(AMVS_SOURCE_DIR) + "/models/adaptive_mvs_default.pt";
}

SyntheticSequence RenderSmallScan(const SmallScan& scan) {
  SyntheticSequenceRequest r;
  r.domain = scan.domain;
  r.seed = scan.seed;
  r.num_views = scan.views;
  r.width = scan.width;
  r.height = scan.height;
  r.supersampling = scan.supersampling;
  r.frame_stride = scan.frame_stride;
  return BuildSyntheticSequence(r);
}

std::string ExportSmallScan(const SmallScan& scan, const std::string& root, int num_depths) {
  SyntheticExportOptions options;
  options.num_threads = 1;
  if (num_depths > 0) options.num_depths = num_depths;
  return ExportMvsnet(RenderSmallScan(scan), root, options).directory;
}

std::vector<Frame> RenderFrames(const std::string& domain, int views, int w, int h, int stride,
                                uint64_t seed) {
  SmallScan scan;
  scan.domain = domain;
  scan.views = views;
  scan.width = w;
  scan.height = h;
  scan.frame_stride = stride;
  scan.seed = seed;
  const std::string root = MakeScratchDir("amvs_frames_" + domain);
  const SyntheticExportSummary summary = ExportRgbd(RenderSmallScan(scan), root);
  DatasetConfig config;
  config.num_sources = 1;
  config.rgbd.reference_stride = 1;
  const auto dataset = OpenDataset("rgbd", summary.directory, config);
  std::vector<Frame> frames;
  for (size_t i = 0; i < dataset->size(); ++i) {
    const MultiViewSample s = dataset->Load(i);
    Frame f;
    f.stamp_ns = StampFromSeconds(0.1 * static_cast<double>(frames.size()));
    f.frame_id = "camera_optical";
    f.image = s.reference().image;
    f.camera = s.reference().camera;
    f.T_world_cam = s.reference().T_world_cam;
    if (s.has_depth_gt() && s.depth_gt.size() == f.image.size()) f.depth_gt = s.depth_gt;
    frames.push_back(f);
  }
  fs::remove_all(root);
  return frames;
}

std::string ViewName(int id) {
  char b[16];
  std::snprintf(b, sizeof(b), "%08d", id);
  return b;
}

MvsInput RandomMvsInput(int64_t batch, int64_t views, int64_t h, int64_t w, int64_t depths,
                        double d0, double d1, const Eigen::Vector3d& step) {
  const PinholeCamera cam(0.8 * w, 0.8 * w, (w - 1) / 2.0, (h - 1) / 2.0, w, h);
  std::vector<at::Tensor> Ks, Ts;
  for (int64_t v = 0; v < views; ++v) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = static_cast<double>(v) * step;
    Ks.push_back(IntrinsicsTensor(cam, at::kFloat).squeeze(0));
    Ts.push_back(PoseTensor(T, at::kFloat).squeeze(0));
  }
  MvsInput in;
  in.images = at::rand({batch, views, 3, h, w});
  in.intrinsics = at::stack(Ks).unsqueeze(0).repeat({batch, 1, 1, 1});
  in.T_world_cam = at::stack(Ts).unsqueeze(0).repeat({batch, 1, 1, 1});
  in.depth_values = at::linspace(d0, d1, depths).unsqueeze(0).repeat({batch, 1});
  return in;
}

}  // namespace adaptive_mvs::test
