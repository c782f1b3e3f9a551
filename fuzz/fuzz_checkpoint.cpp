// Checkpoints (.pt, LibTorch's zip archive): ReadCheckpointInfo, then LoadCheckpoint, which builds
// the model the metadata describes and copies the tensors in. A metadata set that passes must
// give a model whose every weight is finite.
#include <torch/torch.h>

#include <cstdio>
#include <cstdlib>

#include "adaptive_mvs/model/checkpoint.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  torch::set_num_threads(1);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = amvs_fuzz::WriteInput(data, size, "weights.pt");
  amvs_fuzz::ExpectCleanResult([&] {
    (void)adaptive_mvs::ReadCheckpointInfo(path);
    adaptive_mvs::AdaptiveMvsNet model = adaptive_mvs::LoadCheckpoint(path, torch::kCPU);
    for (const auto& p : model->parameters()) {
      if (!torch::isfinite(p).all().item<bool>()) {
        std::fprintf(stderr, "LoadCheckpoint accepted a non-finite weight\n");
        std::abort();
      }
    }
  });
  return 0;
}
