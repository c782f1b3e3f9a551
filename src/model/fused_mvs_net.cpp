#include "adaptive_mvs/model/fused_mvs_net.h"

#include <ATen/ATen.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>

#include <algorithm>
#include <chrono>

#include "adaptive_mvs/model/conv3d_kernels.h"
#include "adaptive_mvs/model/cost_volume.h"

namespace adaptive_mvs {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// y = gamma (x - mean) / sqrt(var + eps) + beta after a convolution without bias.
template <typename BatchNorm>
FoldedConv Fold(const torch::Tensor& weight, const torch::Tensor& bias, const BatchNorm* bn,
                int64_t stride, bool transposed, bool relu, int dims) {
  FoldedConv c;
  c.stride = stride;
  c.padding = weight.size(2) / 2;
  c.transposed = transposed;
  c.relu = relu;
  c.dims = dims;
  const torch::Tensor w = weight.detach();
  const int64_t out_channels = transposed ? w.size(1) : w.size(0);
  if (bn == nullptr) {
    c.weight = w.clone();
    c.bias = bias.defined() ? bias.detach().clone() : at::zeros({out_channels}, w.options());
    return c;
  }
  const double eps = bn->options.eps();
  const torch::Tensor scale = bn->weight.detach() / (bn->running_var.detach() + eps).sqrt();
  torch::Tensor shift = bn->bias.detach() - bn->running_mean.detach() * scale;
  if (bias.defined()) shift = shift + bias.detach() * scale;
  std::vector<int64_t> shape(w.dim(), 1);
  shape[transposed ? 1 : 0] = out_channels;
  c.weight = (w * scale.view(shape)).contiguous();
  c.bias = shift.contiguous();
  return c;
}

template <typename Block>
FoldedConv FoldBlock(Block& block, int dims) {
  const int64_t stride = (*block.conv->options.stride())[0];
  FoldedConv c =
      Fold(block.conv->weight, torch::Tensor(), block.bn.get(), stride, false, true, dims);
  c.dilation = (*block.conv->options.dilation())[0];
  c.padding *= c.dilation;  // "same" padding of a dilated odd kernel
  return c;
}

FoldedConv FoldUp(torch::nn::Sequential& up) {
  auto* conv = up->ptr(0)->as<torch::nn::ConvTranspose3dImpl>();
  auto* bn = up->ptr(1)->as<torch::nn::BatchNorm3dImpl>();
  TORCH_CHECK(conv != nullptr && bn != nullptr, "unexpected up-sampling block layout");
  return Fold(conv->weight, conv->options.bias() ? conv->bias : torch::Tensor(), bn, 2, true, true,
              3);
}

}  // namespace

void SplitTransposed(FoldedConv& conv) {
  TORCH_CHECK(conv.transposed && conv.dims == 3 && conv.stride == 2 && conv.padding == 1,
              "SplitTransposed: expected a 3x3x3 transposed convolution with stride 2");
  conv.parity_weights = ParityWeights(conv.weight);
}

torch::Tensor FoldedConv::operator()(const torch::Tensor& x) const {
  torch::Tensor y;
  if (dims == 2) {
    y = at::conv2d(x, weight, bias, {stride, stride}, {padding, padding}, {dilation, dilation});
  } else if (!transposed) {
    y = onednn && OneDnnUsable(x)
            ? OneDnnConv3d(x, weight, bias, stride, padding)
            : at::conv3d(x, weight, bias, {stride, stride, stride}, {padding, padding, padding});
  } else if (!parity_weights.empty()) {
    y = ParityTransposedConv3d(x, parity_weights, bias, onednn);
  } else {
    y = at::conv_transpose3d(x, weight, bias, {stride, stride, stride}, {padding, padding, padding},
                             {1, 1, 1});
  }
  return relu ? y.relu_() : y;
}

FusedMvsNet::FusedMvsNet(MvsNetImpl& model, const FusedMvsNetVariant& variant) : variant_(variant) {
  at::NoGradGuard no_grad;
  FeatureNetImpl& f = *model.feature;
  for (ConvBnRelu2d* block :
       {&f.conv0, &f.conv1, &f.conv2, &f.conv3, &f.conv4, &f.conv5, &f.conv6}) {
    feature_.push_back(FoldBlock(**block, 2));
  }
  feature_.push_back(Fold<torch::nn::BatchNorm2dImpl>(f.feature->weight, f.feature->bias, nullptr,
                                                      1, false, false, 2));
  CostRegNetImpl& r = *model.cost_regularization;
  for (ConvBnRelu3d* block :
       {&r.conv0, &r.conv1, &r.conv2, &r.conv3, &r.conv4, &r.conv5, &r.conv6}) {
    cost_.push_back(FoldBlock(**block, 3));
  }
  for (torch::nn::Sequential* up : {&r.conv7, &r.conv9, &r.conv11}) cost_.push_back(FoldUp(*up));
  cost_.push_back(
      Fold<torch::nn::BatchNorm3dImpl>(r.prob->weight, r.prob->bias, nullptr, 1, false, false, 3));
  // Channels-last (NDHWC) weights and volumes, the layout the fused kernel writes.
  for (FoldedConv& c : cost_) c.weight = c.weight.contiguous(at::MemoryFormat::ChannelsLast3d);
  for (FoldedConv& c : cost_) {
    c.onednn = variant_.onednn_3d;
    if (c.transposed && variant_.split_transposed) SplitTransposed(c);
  }
  if (model.refine && variant_.refine) {
    RefineNetImpl& g = *model.refine;
    for (ConvBnRelu2d* block : {&g.conv0, &g.conv1, &g.conv2}) {
      refine_.push_back(FoldBlock(**block, 2));
    }
    refine_.push_back(Fold<torch::nn::BatchNorm2dImpl>(g.residual->weight, g.residual->bias,
                                                       nullptr, 1, false, false, 2));
  }
}

torch::Tensor FusedMvsNet::Features(const torch::Tensor& images, torch::Tensor* half) const {
  // conv4, the last layer at half resolution (FeatureNetImpl::kHalfChannels).
  constexpr size_t kHalfLayer = 4;
  torch::Tensor x = images;
  for (size_t i = 0; i < feature_.size(); ++i) {
    x = feature_[i](x);
    if (half && i == kHalfLayer) *half = x;
  }
  return x;
}

torch::Tensor FusedMvsNet::Layer(size_t i, const torch::Tensor& x,
                                 FusedMvsNetProfile* profile) const {
  if (!profile) return cost_[i](x);
  const auto t0 = Clock::now();
  torch::Tensor y = cost_[i](x);
  profile->regularization_layer_s[i] += Since(t0);
  return y;
}

torch::Tensor FusedMvsNet::Regularize(const torch::Tensor& variance,
                                      FusedMvsNetProfile* profile) const {
  return RegularizeFrom(Layer(0, variance.contiguous(at::MemoryFormat::ChannelsLast3d), profile),
                        profile);
}

torch::Tensor FusedMvsNet::RegularizeFrom(const torch::Tensor& c0,
                                          FusedMvsNetProfile* profile) const {
  const torch::Tensor c2 = Layer(2, Layer(1, c0, profile), profile);
  const torch::Tensor c4 = Layer(4, Layer(3, c2, profile), profile);
  torch::Tensor x = Layer(6, Layer(5, c4, profile), profile);
  x = Layer(7, x, profile).add_(c4);
  x = Layer(8, x, profile).add_(c2);
  x = Layer(9, x, profile).add_(c0);
  return Layer(10, x, profile).squeeze(1).contiguous();
}

torch::Tensor FusedMvsNet::ChunkedFirstLayer(const MvsInput& in, FusedMvsNetProfile* profile,
                                             torch::Tensor* guide) const {
  const int64_t V = in.images.size(1), D = in.depth_values.size(1);
  // The 2D features of every view, once; the slices' cost volumes look them up by view.
  const auto f0 = Clock::now();
  std::vector<torch::Tensor> views, feats;
  for (int64_t v = 0; v < V; ++v) {
    views.push_back(in.images.select(1, v));
    feats.push_back(Features(views.back(), v == 0 ? guide : nullptr));
  }
  if (profile) profile->features_s = Since(f0);
  const FeatureFunction cached = [&](const torch::Tensor& x) {
    for (size_t v = 0; v < views.size(); ++v) {
      if (x.data_ptr() == views[v].data_ptr()) return feats[v];
    }
    return Features(x);
  };
  const FoldedConv& first = cost_[0];
  TORCH_CHECK(
      !first.transposed && first.stride == 1 && first.padding == 1 && first.weight.size(2) == 3,
      "the first 3D layer is expected to be a 3x3x3 convolution with stride 1");
  torch::Tensor c0;
  const int64_t grid =
      in.images.size(3) / FeatureNetImpl::kStride * (in.images.size(4) / FeatureNetImpl::kStride);
  const int64_t chunk = variant_.depth_chunk > 0
                            ? variant_.depth_chunk
                            : std::max<int64_t>(1, 8 * 80 * 64 / std::max<int64_t>(1, grid));
  for (int64_t lo = 0; lo < D; lo += chunk) {
    const int64_t hi = std::min(D, lo + chunk);
    const int64_t a = std::max<int64_t>(0, lo - 1), b = std::min(D, hi + 1);  // with the halo
    MvsInput part = in;
    part.depth_values = in.depth_values.slice(1, a, b);
    torch::Tensor v = FusedVarianceCostVolume(part, cached);  // [B,C,b-a,H,W], channels last
    // Zero hypotheses beyond the ends of the volume, as the whole-volume convolution's padding.
    if (a == lo || b == hi)
      v = at::constant_pad_nd(v, {0, 0, 0, 0, a == lo ? 1 : 0, b == hi ? 1 : 0});
    const auto t0 = Clock::now();
    torch::Tensor y = first.onednn && OneDnnUsable(v)
                          ? at::mkldnn_convolution(v, first.weight, first.bias, {0, 1, 1},
                                                   {1, 1, 1}, {1, 1, 1}, 1)
                          : at::conv3d(v, first.weight, first.bias, {1, 1, 1}, {0, 1, 1});
    y.relu_();
    if (!c0.defined()) {
      c0 = at::empty({y.size(0), y.size(1), D, y.size(3), y.size(4)}, y.options(),
                     y.suggest_memory_format());
    }
    c0.slice(2, lo, hi).copy_(y);
    if (profile) profile->regularization_layer_s[0] += Since(t0);
  }
  return c0;
}

MvsOutput FusedMvsNet::forward(const MvsInput& all_views, FusedMvsNetProfile* profile) const {
  const MvsInput in = CostVolumeInput(all_views);  // no view synthesis here: loss views unused
  CheckMvsInput(in);
  TORCH_CHECK(in.images.scalar_type() == feature_.front().weight.scalar_type(), "images are ",
              in.images.scalar_type(), " but the folded weights are ",
              feature_.front().weight.scalar_type());
  c10::InferenceMode guard;
  if (profile) {
    *profile = FusedMvsNetProfile();
    profile->regularization_layer_s.assign(cost_.size(), 0.0);
  }
  auto t0 = Clock::now();
  torch::Tensor cost;
  torch::Tensor guide;  // the refinement's: the reference's half-resolution features
  torch::Tensor* const want_guide = refines() ? &guide : nullptr;
  const bool fused = variant_.fused_cost_volume && in.images.device().is_cpu() &&
                     in.images.scalar_type() == at::kFloat;
  if (fused && variant_.depth_chunk != 0) {
    const torch::Tensor c0 = ChunkedFirstLayer(in, profile, want_guide);
    if (profile) {
      // The slices' first layer counts as regularisation, the rest as cost volume.
      profile->cost_volume_s = Since(t0) - profile->regularization_layer_s[0];
    }
    t0 = Clock::now();
    cost = RegularizeFrom(c0, profile);
    if (profile) profile->regularization_s = Since(t0) + profile->regularization_layer_s[0];
  } else {
    double features_s = 0;
    const auto volume = variant_.fused_cost_volume ? FusedVarianceCostVolume : VarianceCostVolume;
    const torch::Tensor reference = in.images.select(1, 0);
    const torch::Tensor variance = volume(in, [&](const torch::Tensor& x) {
      const auto f0 = Clock::now();
      torch::Tensor f = Features(x, x.data_ptr() == reference.data_ptr() ? want_guide : nullptr);
      features_s += Since(f0);
      return f;
    });
    if (profile) {
      profile->cost_volume_s = Since(t0);
      profile->features_s = features_s;
    }
    t0 = Clock::now();
    cost = Regularize(variance, profile);
    if (profile) profile->regularization_s = Since(t0);
  }
  t0 = Clock::now();
  MvsOutput out;
  RegressDepth(cost, in.depth_values, refines(), &out);
  if (profile) profile->regression_s = Since(t0);
  if (refines()) {
    t0 = Clock::now();
    TORCH_CHECK(guide.defined(), "the refinement's guide features were not computed");
    const RefineInputs r =
        PrepareRefineInputs(out.depth, out.photometric_confidence, in.depth_values,
                            DownsampleToGrid(in.images.select(1, 0), 2), guide);
    torch::Tensor x = r.features;
    for (const FoldedConv& c : refine_) x = c(x);
    out.depth_refined = ApplyRefineResidual(r.depth_up, x, in.depth_values);
    out.confidence_refined = RefinedConfidence(out.prob_volume, in.depth_values, out.depth_refined);
    out.prob_volume = torch::Tensor();
    if (profile) profile->refinement_s = Since(t0);
  }
  return out;
}

}  // namespace adaptive_mvs
