#include "adaptive_mvs/learn/pose_refinement.h"

#include <ATen/ATen.h>
#include <torch/optim/adam.h>

#include <cmath>

namespace adaptive_mvs {
namespace {

// [N,6] twists (rotation vector, translation) -> [N,4,4] rigid transforms exp(xi^).
torch::Tensor TwistExp(const torch::Tensor& xi) {
  const int64_t n = xi.size(0);
  const torch::Tensor w = xi.narrow(1, 0, 3), t = xi.narrow(1, 3, 3);
  const torch::Tensor zero = torch::zeros({n}, xi.options());
  const torch::Tensor wx =
      torch::stack({zero, -w.select(1, 2), w.select(1, 1), w.select(1, 2), zero, -w.select(1, 0),
                    -w.select(1, 1), w.select(1, 0), zero},
                   1)
          .view({n, 3, 3});
  const torch::Tensor top = torch::cat({wx, t.unsqueeze(2)}, 2);  // [N,3,4]
  const torch::Tensor twist = torch::cat({top, torch::zeros({n, 1, 4}, xi.options())}, 1);
  return at::matrix_exp(twist);
}

double Loss(const MvsInput& in, const torch::Tensor& depth, const SelfSupervisedLossConfig& c,
            int64_t stride, torch::Tensor* total) {
  MvsOutput out;
  out.depth = depth;
  out.views = SynthesizeViews(in, depth, &out.reference_small, stride);
  LossTerms terms = SelfSupervisedLoss(out, c);
  if (total) *total = terms.total;
  return terms.total.item<double>();
}

}  // namespace

PoseRefinementResult RefineSourcePoses(const MvsInput& input, const torch::Tensor& depth_in,
                                       const PoseRefinementConfig& config, int64_t stride) {
  SelfSupervisedLossConfig loss = config.loss;
  loss.use_confidence_mask = false;
  loss.gamma_smooth = 0;  // the depth is fixed
  loss.gamma_mask = 0;
  const torch::Tensor depth = depth_in.detach();
  const int64_t sources = input.images.size(1) - 1;
  PoseRefinementResult r;
  torch::Tensor xi =
      torch::zeros({sources, 6}, input.T_world_cam.options()).set_requires_grad(true);
  torch::optim::Adam opt({xi}, torch::optim::AdamOptions(config.lr));
  const torch::Tensor T = input.T_world_cam.detach();
  auto with_poses = [&](const torch::Tensor& x) {
    MvsInput in = input;
    const torch::Tensor src = torch::matmul(T[0].narrow(0, 1, sources), TwistExp(x));
    in.T_world_cam = torch::cat({T[0].narrow(0, 0, 1), src}, 0).unsqueeze(0);
    return in;
  };
  {
    torch::NoGradGuard no_grad;
    r.initial_loss = Loss(input, depth, loss, stride, nullptr);
  }
  for (int it = 0; it < config.iterations; ++it) {
    opt.zero_grad();
    torch::Tensor total;
    Loss(with_poses(xi), depth, loss, stride, &total);
    total.backward();
    opt.step();
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor x = xi.detach();
  r.input = with_poses(x);
  r.final_loss = Loss(r.input, depth, loss, stride, nullptr);
  r.max_rotation_deg = x.narrow(1, 0, 3).norm(2, 1).max().item<double>() * 180.0 / M_PI;
  r.max_translation = x.narrow(1, 3, 3).norm(2, 1).max().item<double>();
  return r;
}

}  // namespace adaptive_mvs
