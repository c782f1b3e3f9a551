// The choice of inference forward (model/forward_path.h): the fast path only where it is asked
// for and the weights are fp32, its network only on that path, and one forward pass through
// either path giving the network's depth.
#include "adaptive_mvs/model/forward_path.h"

#include <ATen/ATen.h>
#include <c10/core/InferenceMode.h>
#include <gtest/gtest.h>

#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"

namespace adaptive_mvs {
namespace {

MvsInput SmallInput(int64_t num_views, int64_t H, int64_t W, int64_t D) {
  const PinholeCamera cam(0.8 * W, 0.8 * W, (W - 1) / 2.0, (H - 1) / 2.0, W, H);
  std::vector<at::Tensor> Ks, Ts;
  for (int64_t v = 0; v < num_views; ++v) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.08 * v, 0.015 * v, 0.0);
    Ks.push_back(IntrinsicsTensor(cam, at::kFloat).squeeze(0));
    Ts.push_back(PoseTensor(T, at::kFloat).squeeze(0));
  }
  MvsInput in;
  in.images = at::rand({1, num_views, 3, H, W});
  in.intrinsics = at::stack(Ks).unsqueeze(0);
  in.T_world_cam = at::stack(Ts).unsqueeze(0);
  in.depth_values = at::linspace(0.5, 4.0, D).unsqueeze(0);
  return in;
}

TEST(ForwardPathTest, FastOnlyWhereAskedForAndInFp32) {
  EXPECT_EQ(ChooseForwardPath(/*fast_requested=*/true, /*half_precision=*/false),
            ForwardPath::kFast);
  EXPECT_EQ(ChooseForwardPath(true, true), ForwardPath::kReference);
  EXPECT_EQ(ChooseForwardPath(false, false), ForwardPath::kReference);
  EXPECT_EQ(ChooseForwardPath(false, true), ForwardPath::kReference);
}

TEST(ForwardPathTest, FastNetOnlyOnTheFastPath) {
  MvsNetConfig config;
  config.num_depths = 8;
  AdaptiveMvsNet net(config);
  EXPECT_NE(MakeFastNet(*net, ForwardPath::kFast), nullptr);
  EXPECT_EQ(MakeFastNet(*net, ForwardPath::kReference), nullptr);
}

TEST(ForwardPathTest, BothPathsGiveTheNetworksDepth) {
  at::manual_seed(5);
  MvsNetConfig config;
  config.num_depths = 16;
  AdaptiveMvsNet net(config);
  net->eval();
  const MvsInput in = SmallInput(3, 64, 96, 16);
  MvsOutput own;
  {
    c10::InferenceMode guard;
    own = net->forward(in);
  }
  // The reference path is the network's own forward, without autograd.
  const MvsOutput reference = InferenceForward(nullptr, *net, in);
  EXPECT_FALSE(reference.depth.requires_grad());
  EXPECT_TRUE(reference.depth.equal(own.depth));
  EXPECT_TRUE(reference.photometric_confidence.equal(own.photometric_confidence));
  // The fast path: the same depth within 1e-4 of the range (3.5 m), the same confidence.
  const auto fast_net = MakeFastNet(*net, ForwardPath::kFast);
  const MvsOutput fast = InferenceForward(fast_net.get(), *net, in);
  ASSERT_EQ(fast.depth.sizes(), own.depth.sizes());
  EXPECT_LE((fast.depth - own.depth).abs().max().item<double>(), 1e-4 * 3.5);
  EXPECT_LE((fast.photometric_confidence - own.photometric_confidence).abs().max().item<double>(),
            1e-3);
}

}  // namespace
}  // namespace adaptive_mvs
