// Which forward pass computes depth at inference, for `amvs infer` and the mapping pipeline
// alike: the fast path (model/fused_mvs_net.h: fused cost volume, oneDNN 3D kernels, BatchNorm
// folded) or the reference path (the network's own forward in eval mode). Both give the same
// depth within 1e-4 of the depth range (docs/PERFORMANCE.md, "The two paths").
#pragma once

#include <memory>

#include "adaptive_mvs/model/fused_mvs_net.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

enum class ForwardPath { kFast, kReference };

// The fast path where it is asked for (`amvs infer --path fast`, the pipeline's
// fast_inference) and the weights are fp32: the fast path folds and runs fp32 weights, so a
// network in half precision (`--half`) keeps the reference forward.
ForwardPath ChooseForwardPath(bool fast_requested, bool half_precision);

// The fast path's network for `model`'s current weights on kFast, else null (the reference
// forward). A snapshot: build it again after the weights change.
std::unique_ptr<FusedMvsNet> MakeFastNet(AdaptiveMvsNetImpl& model, ForwardPath path);

// One inference forward pass: through `fast_net` when it is not null, else `model`'s own
// forward without autograd (c10::InferenceMode); `model` is in eval mode.
MvsOutput InferenceForward(const FusedMvsNet* fast_net, AdaptiveMvsNetImpl& model,
                           const MvsInput& input);

}  // namespace adaptive_mvs
