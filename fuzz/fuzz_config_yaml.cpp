// YAML config files through the field tables: the first byte picks the mapping pipeline's
// (config/default.yaml) or the trainer's (config/train.yaml) table, the rest is the file.
#include "adaptive_mvs/learn/train_config.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const bool train = data[0] & 1;
  const std::string path = amvs_fuzz::WriteInput(data + 1, size - 1, "config.yaml");
  amvs_fuzz::ExpectCleanResult([&] {
    if (train) {
      adaptive_mvs::TrainConfig config;
      adaptive_mvs::LoadTrainConfigYaml(path, &config);
      config.Validate();
      (void)adaptive_mvs::TrainConfigToYaml(config);
    } else {
      adaptive_mvs::MappingPipelineConfig config;
      adaptive_mvs::LoadMappingPipelineConfigYaml(path, &config, {"model_path", "world_frame"});
      config.Validate();
    }
  });
  return 0;
}
