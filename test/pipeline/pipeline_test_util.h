// Rendered posed frames with exact ground truth for the pipeline and adapter tests.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/pipeline/keyframe_selector.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"

namespace adaptive_mvs::test {

inline std::string DefaultModelFile() {
  return std::string(AMVS_SOURCE_DIR) + "/models/adaptive_mvs_default.pt";
}

// A robot-like sequence of `views` frames (every `stride`-th of the 30 Hz path) at w x h, with
// stamps 0.1 s apart. Rendered once per (domain, views, size, stride) into the temp folder.
inline std::vector<Frame> RenderFrames(const std::string& domain, int views, int w, int h,
                                       int stride = 3, uint64_t seed = 3) {
  SyntheticSequenceRequest r;
  r.domain = domain;
  r.seed = seed;
  r.num_views = views;
  r.width = w;
  r.height = h;
  r.frame_stride = stride;
  r.supersampling = 1;
  const SyntheticSequence seq = BuildSyntheticSequence(r);
  const std::string root =
      (std::filesystem::temp_directory_path() /
       ("amvs_pipeline_test_" + std::to_string(::getpid()) + "_" + domain + "_" +
        std::to_string(views) + "_" + std::to_string(w) + "_" + std::to_string(stride)))
          .string();
  const SyntheticExportSummary summary = ExportRgbd(seq, root);
  DatasetConfig config;
  config.num_sources = 1;
  config.rgbd.reference_stride = 1;
  const auto dataset = OpenDataset("rgbd", summary.directory, config);
  std::vector<Frame> frames;
  for (size_t i = 0; i < dataset->size(); ++i) {
    const MultiViewSample s = dataset->Load(i);
    Frame f;
    f.stamp = 0.1 * static_cast<double>(frames.size());
    f.frame_id = "camera_optical";
    f.image = s.reference().image;
    f.camera = s.reference().camera;
    f.T_world_cam = s.reference().T_world_cam;
    if (s.has_depth_gt() && s.depth_gt.size() == f.image.size()) f.depth_gt = s.depth_gt;
    frames.push_back(f);
  }
  std::filesystem::remove_all(root);
  return frames;
}

}  // namespace adaptive_mvs::test
