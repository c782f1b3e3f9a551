#include "adaptive_mvs/pipeline/save_rules.h"

#include <filesystem>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"

namespace adaptive_mvs {
namespace {

void CreateParentDirectory(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) CreateDirectories(parent.string());
}

}  // namespace

SaveResult SaveMapUnlessEmpty(const MappingPipeline& pipeline, const std::string& path) {
  SaveResult r;
  const size_t voxels = pipeline.stats().map.voxels;
  if (voxels == 0) {
    r.message =
        "the map holds no points yet (nothing fused since the start or the last "
        "~clear_map): nothing saved, " +
        path + " left as it was";
    return r;
  }
  CreateParentDirectory(path);
  pipeline.SaveMap(path);
  r.saved = true;
  r.message = "saved the map (" + std::to_string(voxels) + " voxels) to " + path;
  return r;
}

SaveResult SaveServingWeights(const MappingPipeline& pipeline, const std::string& path,
                              bool only_if_adapted) {
  SaveResult r;
  const int64_t version = pipeline.stats().adaptation.weights_version;
  if (only_if_adapted && version == 0) {
    r.message = "the weights were never adapted: nothing saved, " + path + " left as it was";
    return r;
  }
  CreateParentDirectory(path);
  pipeline.SaveWeights(path);
  r.saved = true;
  r.message =
      std::string(only_if_adapted ? "saved the adapted weights" : "saved the serving weights") +
      " (version " + std::to_string(version) + ") to " + path;
  return r;
}

}  // namespace adaptive_mvs
