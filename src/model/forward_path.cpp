#include "adaptive_mvs/model/forward_path.h"

#include <c10/core/InferenceMode.h>

namespace adaptive_mvs {

ForwardPath ChooseForwardPath(bool fast_requested, bool half_precision) {
  return fast_requested && !half_precision ? ForwardPath::kFast : ForwardPath::kReference;
}

std::unique_ptr<FusedMvsNet> MakeFastNet(AdaptiveMvsNetImpl& model, ForwardPath path) {
  if (path != ForwardPath::kFast) return nullptr;
  return std::make_unique<FusedMvsNet>(model);
}

MvsOutput InferenceForward(const FusedMvsNet* fast_net, AdaptiveMvsNetImpl& model,
                           const MvsInput& input) {
  if (fast_net) return fast_net->forward(input);
  c10::InferenceMode guard;
  return model.forward(input);
}

}  // namespace adaptive_mvs
