// The field tables and Validate of the mapping pipeline's settings and of its output settings;
// the other parts' tables sit beside their structs (keyframe_selector, depth_range,
// online_adapter_config, incremental_map).
#include <algorithm>
#include <cmath>
#include <set>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"

namespace adaptive_mvs {

const std::vector<ConfigField<PipelineOutputConfig>>& PipelineOutputConfigFields() {
  static const std::vector<ConfigField<PipelineOutputConfig>> fields = [] {
    using O = PipelineOutputConfig;
    std::vector<ConfigField<PipelineOutputConfig>> f;
    f.push_back(MakeConfigField("depth_upsample", "bilinear | guided", &O::upsample));
    f.push_back(MakeConfigField("depth_upsample_factor", "1 | 2 | 4 (4 = network input size)",
                                &O::upsample_factor));
    f.push_back(MakeConfigField("depth_min_confidence",
                                "published depth invalid below this confidence",
                                &O::depth_min_confidence));
    f.push_back(MakeConfigField("cloud_min_confidence", "per-keyframe cloud: confidence above this",
                                &O::cloud_min_confidence));
    return f;
  }();
  return fields;
}

void PipelineOutputConfig::Validate() const {
  const ConfigFieldNamer name(PipelineOutputConfigFields(), *this);
  RequireField(upsample == "bilinear" || upsample == "guided", name(upsample),
               "must be bilinear or guided, not '" + upsample + "'");
  RequireField(upsample_factor == 1 || upsample_factor == 2 || upsample_factor == 4,
               name(upsample_factor), "must be 1, 2 or 4 (4 = the network's input size)");
  RequireField(depth_min_confidence >= 0 && depth_min_confidence <= 1, name(depth_min_confidence),
               "must be in [0, 1]");
  RequireField(cloud_min_confidence >= 0 && cloud_min_confidence <= 1, name(cloud_min_confidence),
               "must be in [0, 1]");
}

void MappingPipelineConfig::Validate() const {
  const ConfigFieldNamer name(MappingPipelineConfigFields(), *this);
  RequireField(!model_path.empty(), name(model_path),
               "is empty: give the checkpoint to run (e.g. models/adaptive_mvs_default.pt)");
  RequireField(device == "auto" || device == "cpu" || device.rfind("cuda", 0) == 0, name(device),
               "must be auto, cpu, cuda or cuda:N, not '" + device + "'");
  RequireField(inference_threads >= 0, name(inference_threads), "must be >= 0 (0 = all cores)");
  RequireField(max_input_width >= 32 && max_input_height >= 32,
               name(max_input_width) + "/" + name(max_input_height), "must be >= 32 pixels");
  RequireField(num_depths == 0 || (num_depths >= 8 && num_depths % 8 == 0 && num_depths <= 1024),
               name(num_depths),
               "must be 0 (the checkpoint's) or a multiple of 8 up to 1024 (the cost volume of D "
               "planes at 320x256 takes about 5 MB per plane: 1024 planes are 5 GB), got " +
                   std::to_string(num_depths));
  RequireField(max_input_width <= 4096 && max_input_height <= 4096,
               name(max_input_width) + "/" + name(max_input_height),
               "must be <= 4096 pixels (the cost volume grows with the area)");
  if (!depth_sampling.empty()) {
    try {
      ParseDepthSampling(depth_sampling);
    } catch (const InputError& e) {
      throw InputError(name(depth_sampling), e.what());
    }
  }
  RequireField(
      std::isfinite(depth_min) && std::isfinite(depth_max) && depth_min >= 0 && depth_max >= 0,
      name(depth_min) + "/" + name(depth_max), "must be >= 0 (both 0 = the checkpoint's range)");
  RequireField((depth_min == 0 && depth_max == 0) || (depth_min > 0 && depth_max > depth_min),
               name(depth_min) + "/" + name(depth_max),
               "need 0 < depth_min < depth_max (or both 0)");
  depth_range.Validate();
  const bool fixed_range = depth_min > 0 && depth_max > 0;
  RequireField(
      depth_range.mode != "fixed" || fixed_range, name(depth_range.mode),
      "is fixed, but depth_min/depth_max are not set; set both, or use depth_range: scene");
  RequireField(
      depth_range.mode != "checkpoint" || !fixed_range, name(depth_range.mode),
      "is checkpoint, but depth_min/depth_max are set; leave them at 0, or use depth_range: "
      "fixed");
  RequireField(inference_queue_size >= 1, name(inference_queue_size), "must be >= 1");
  RequireField(queue_policy == "drop_oldest" || queue_policy == "block", name(queue_policy),
               "must be drop_oldest (live) or block (offline), not '" + queue_policy + "'");
  keyframes.Validate();
  windows.Validate();
  adaptation.Validate();
  map.Validate();
  output.Validate();
}

const std::vector<ConfigField<MappingPipelineConfig>>& MappingPipelineConfigFields() {
  static const std::vector<ConfigField<MappingPipelineConfig>> fields = [] {
    using C = MappingPipelineConfig;
    std::vector<ConfigField<C>> f;
    f.push_back(MakeConfigField("model_path", "checkpoint (.pt) to start from", &C::model_path));
    f.push_back(MakeConfigField("device", "auto | cpu | cuda | cuda:N", &C::device));
    f.push_back(MakeConfigField("inference_threads", "intra-op threads of inference (0 = all)",
                                &C::inference_threads));
    f.push_back(MakeConfigField("max_input_width",
                                "network input: scale down to fit, then crop "
                                "to multiples of 32",
                                &C::max_input_width));
    f.push_back(
        MakeConfigField("max_input_height", "network input height limit", &C::max_input_height));
    f.push_back(
        MakeConfigField("num_depths", "depth hypotheses D (0 = the checkpoint's)", &C::num_depths));
    f.push_back(MakeConfigField("depth_sampling",
                                "uniform_depth | inverse_depth (empty = the "
                                "checkpoint's)",
                                &C::depth_sampling));
    f.push_back(MakeConfigField("depth_min",
                                "nearest hypothesis, metres (set with depth_max: a "
                                "fixed range)",
                                &C::depth_min));
    f.push_back(MakeConfigField("depth_max", "farthest hypothesis, metres (0 = per depth_range)",
                                &C::depth_max));
    AppendNestedConfigFields(DepthRangeConfigFields(), &C::depth_range, &f);
    f.push_back(MakeConfigField("inference_queue_size", "keyframes waiting for inference",
                                &C::inference_queue_size));
    f.push_back(
        MakeConfigField("queue_policy", "drop_oldest (live) | block (offline)", &C::queue_policy));
    f.push_back(
        MakeConfigField("integrate_map", "fuse keyframes into the global map", &C::integrate_map));
    f.push_back(MakeConfigField("fast_inference",
                                "folded-BatchNorm inference path (false: reference forward)",
                                &C::fast_inference));
    AppendNestedConfigFields(KeyframeSelectorConfigFields(), &C::keyframes, &f);
    AppendNestedConfigFields(WindowConfigFields(), &C::windows, &f);
    AppendNestedConfigFields(OnlineAdapterConfigFields(), &C::adaptation, &f);
    AppendNestedConfigFields(IncrementalMapConfigFields(), &C::map, &f);
    AppendNestedConfigFields(PipelineOutputConfigFields(), &C::output, &f);
    return f;
  }();
  return fields;
}

void LoadMappingPipelineConfigYaml(const std::string& path, MappingPipelineConfig* config,
                                   const std::vector<std::string>& other_keys) {
  const std::set<std::string> skip(other_keys.begin(), other_keys.end());
  std::vector<std::pair<std::string, std::string>> values;
  for (auto& kv : ReadYamlKeyValues(path)) {
    if (!skip.count(kv.first)) values.push_back(std::move(kv));
  }
  ApplyConfigValues(values, MappingPipelineConfigFields(), path, config);
}

}  // namespace adaptive_mvs
