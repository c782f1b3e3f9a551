// Photometric refinement of a window's source poses for a given reference depth: a small
// rigid correction per source (twist xi in se(3), T_world_src' = T_world_src exp(xi)) that
// minimises the self-supervised reconstruction error of the sources warped with that depth.
// The depth is held fixed. Used to tell pose error from depth error: where the ground-truth
// depth reconstructs worse than the network's with the recorded poses but better once both
// have their poses refined, the poses (or the camera model) are what the photometric error sees.
#pragma once

#include <torch/types.h>

#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

struct PoseRefinementConfig {
  int iterations = 40;
  double lr = 1e-3;               // Adam, on rotation (rad) and translation (m) alike
  SelfSupervisedLossConfig loss;  // what is minimised (C_tau is not used)
};

struct PoseRefinementResult {
  MvsInput input;           // the window with the refined source poses (detached)
  double initial_loss = 0;  // with the recorded poses
  double final_loss = 0;    // with the refined ones
  double max_rotation_deg = 0, max_translation = 0;  // the largest correction applied
};

// depth [1,h,w] on the stride-`stride` grid of input.images. No gradient reaches the depth.
PoseRefinementResult RefineSourcePoses(const MvsInput& input, const torch::Tensor& depth,
                                       const PoseRefinementConfig& config, int64_t stride = 4);

}  // namespace adaptive_mvs
