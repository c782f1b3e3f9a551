#include "adaptive_mvs/model/folded_mvs_net.h"

#include "adaptive_mvs/model/conv3d_kernels.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>

#include <ATen/Parallel.h>

#include <chrono>
#include <cmath>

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
  return Fold(block.conv->weight, torch::Tensor(), block.bn.get(), stride, false, true, dims);
}

FoldedConv FoldUp(torch::nn::Sequential& up) {
  auto* conv = up->ptr(0)->as<torch::nn::ConvTranspose3dImpl>();
  auto* bn = up->ptr(1)->as<torch::nn::BatchNorm3dImpl>();
  TORCH_CHECK(conv != nullptr && bn != nullptr, "unexpected up-sampling block layout");
  return Fold(conv->weight, conv->options.bias() ? conv->bias : torch::Tensor(), bn, 2, true,
              true, 3);
}


// Adds one source's plane-sweep samples to the running sums of the variance cost volume:
// for every hypothesis d and reference pixel (x, y) the source point is d * A [x y 1]^T + b
// (A = K_src R K_ref^-1, b = K_src t, at the feature grid), bilinearly sampled with zero
// padding as grid_sampler(align_corners=true) does, all C channels of a source pixel read from
// one place (src is [Hs, Ws, C]); sum and sq are [D, H, W, C] (channels last: every write
// contiguous). Never materialises the warped volume.
void AccumulateSource(const float* src, int64_t Hs, int64_t Ws, int64_t C, const double* A,
                      const double* b, const float* depths, int64_t D, int64_t H, int64_t W,
                      float* sum, float* sq) {
  at::parallel_for(0, D * H, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> acc(C);
    for (int64_t row = begin; row < end; ++row) {
      const int64_t d = row / H, y = row % H;
      const double depth = depths[d];
      for (int64_t x = 0; x < W; ++x) {
        const double X = depth * (A[0] * x + A[1] * y + A[2]) + b[0];
        const double Y = depth * (A[3] * x + A[4] * y + A[5]) + b[1];
        const double Z = depth * (A[6] * x + A[7] * y + A[8]) + b[2];
        if (!(Z > 1e-6)) continue;
        const double u = X / Z, v = Y / Z;
        if (!(u > -1.0 && v > -1.0 && u < static_cast<double>(Ws) &&
              v < static_cast<double>(Hs))) {
          continue;
        }
        const int64_t x0 = static_cast<int64_t>(std::floor(u));
        const int64_t y0 = static_cast<int64_t>(std::floor(v));
        const float fx = static_cast<float>(u - x0), fy = static_cast<float>(v - y0);
        const float w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
        const int64_t xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
        std::fill(acc.begin(), acc.end(), 0.0f);
        for (int k = 0; k < 4; ++k) {
          if (xs[k] < 0 || xs[k] >= Ws || ys[k] < 0 || ys[k] >= Hs) continue;
          const float* p = src + (ys[k] * Ws + xs[k]) * C;
          const float wk = w[k];
          for (int64_t c = 0; c < C; ++c) acc[c] += wk * p[c];
        }
        float* s = sum + ((d * H + y) * W + x) * C;
        float* q = sq + ((d * H + y) * W + x) * C;
        for (int64_t c = 0; c < C; ++c) {
          s[c] += acc[c];
          q[c] += acc[c] * acc[c];
        }
      }
    }
  });
}

}  // namespace

torch::Tensor FusedVarianceCostVolume(const MvsInput& in, const FeatureFunction& features) {
  const bool cpu_float = in.images.device().is_cpu() && in.images.scalar_type() == at::kFloat;
  if (!cpu_float) return VarianceCostVolume(in, features);
  const int64_t B = in.images.size(0), V = in.images.size(1), D = in.depth_values.size(1);
  const int64_t H = in.images.size(3) / FeatureNetImpl::kStride;
  const int64_t W = in.images.size(4) / FeatureNetImpl::kStride;
  const torch::Tensor K = in.intrinsics.to(at::kDouble).clone();
  K.narrow(-2, 0, 2).mul_(1.0 / FeatureNetImpl::kStride);
  const torch::Tensor T = in.T_world_cam.to(at::kDouble);
  const torch::Tensor depths = in.depth_values.to(at::kFloat).contiguous();
  const torch::Tensor ref = features(in.images.select(1, 0));  // [B,C,h,w]
  const int64_t C = ref.size(1);
  TORCH_CHECK(ref.size(2) == H && ref.size(3) == W, "features are ", ref.sizes(),
              ", expected ", H, "x", W);
  // Sums start from the reference view, broadcast over the hypotheses; [B,D,H,W,C].
  torch::Tensor sum = ref.permute({0, 2, 3, 1}).unsqueeze(1).expand({B, D, H, W, C}).contiguous();
  torch::Tensor sq = sum.square();
  for (int64_t v = 1; v < V; ++v) {
    const torch::Tensor src = features(in.images.select(1, v)).permute({0, 2, 3, 1}).contiguous();
    const torch::Tensor T_src_ref = at::matmul(at::inverse(T.select(1, v)), T.select(1, 0));
    const torch::Tensor R = T_src_ref.slice(1, 0, 3).slice(2, 0, 3);
    const torch::Tensor t = T_src_ref.slice(1, 0, 3).slice(2, 3, 4);
    const torch::Tensor A =
        at::matmul(at::matmul(K.select(1, v), R), at::inverse(K.select(1, 0))).contiguous();
    const torch::Tensor bb = at::matmul(K.select(1, v), t).contiguous();
    for (int64_t i = 0; i < B; ++i) {
      AccumulateSource(src[i].data_ptr<float>(), src.size(1), src.size(2), C,
                       A[i].data_ptr<double>(), bb[i].data_ptr<double>(),
                       depths[i].data_ptr<float>(), D, H, W, sum[i].data_ptr<float>(),
                       sq[i].data_ptr<float>());
    }
  }
  const double inv_views = 1.0 / static_cast<double>(V);
  sum.mul_(inv_views);
  // [B,C,D,H,W] with channels-last strides (what oneDNN's 3D convolution prefers).
  return sq.mul_(inv_views).sub_(sum.mul_(sum)).permute({0, 4, 1, 2, 3});
}

void SplitTransposed(FoldedConv& conv) {
  TORCH_CHECK(conv.transposed && conv.dims == 3 && conv.stride == 2 && conv.padding == 1,
              "SplitTransposed: expected a 3x3x3 transposed convolution with stride 2");
  conv.parity_weights = ParityWeights(conv.weight);
}

torch::Tensor FoldedConv::operator()(const torch::Tensor& x) const {
  torch::Tensor y;
  if (dims == 2) {
    y = at::conv2d(x, weight, bias, {stride, stride}, {padding, padding});
  } else if (!transposed) {
    y = onednn && OneDnnUsable(x)
            ? OneDnnConv3d(x, weight, bias, stride, padding)
            : at::conv3d(x, weight, bias, {stride, stride, stride}, {padding, padding, padding});
  } else if (!parity_weights.empty()) {
    y = ParityTransposedConv3d(x, parity_weights, bias, onednn);
  } else {
    y = at::conv_transpose3d(x, weight, bias, {stride, stride, stride},
                             {padding, padding, padding}, {1, 1, 1});
  }
  return relu ? y.relu_() : y;
}

FoldedMvsNet::FoldedMvsNet(MvsNetImpl& model, FoldedInferenceOptions options)
    : options_(options) {
  at::NoGradGuard no_grad;
  FeatureNetImpl& f = *model.feature;
  for (ConvBnRelu2d* block : {&f.conv0, &f.conv1, &f.conv2, &f.conv3, &f.conv4, &f.conv5,
                              &f.conv6}) {
    feature_.push_back(FoldBlock(**block, 2));
  }
  feature_.push_back(Fold<torch::nn::BatchNorm2dImpl>(f.feature->weight, f.feature->bias,
                                                      nullptr, 1, false, false, 2));
  CostRegNetImpl& r = *model.cost_regularization;
  for (ConvBnRelu3d* block : {&r.conv0, &r.conv1, &r.conv2, &r.conv3, &r.conv4, &r.conv5,
                              &r.conv6}) {
    cost_.push_back(FoldBlock(**block, 3));
  }
  for (torch::nn::Sequential* up : {&r.conv7, &r.conv9, &r.conv11}) cost_.push_back(FoldUp(*up));
  cost_.push_back(
      Fold<torch::nn::BatchNorm3dImpl>(r.prob->weight, r.prob->bias, nullptr, 1, false, false, 3));
  if (options_.channels_last) {
    for (FoldedConv& c : cost_) c.weight = c.weight.contiguous(at::MemoryFormat::ChannelsLast3d);
  }
  for (FoldedConv& c : cost_) {
    c.onednn = options_.onednn_3d;
    if (c.transposed && options_.split_transposed) SplitTransposed(c);
  }
}

torch::Tensor FoldedMvsNet::Features(const torch::Tensor& images) const {
  torch::Tensor x = images;
  for (const FoldedConv& c : feature_) x = c(x);
  return x;
}

torch::Tensor FoldedMvsNet::Layer(size_t i, const torch::Tensor& x, FoldedProfile* profile) const {
  if (!profile) return cost_[i](x);
  const auto t0 = Clock::now();
  torch::Tensor y = cost_[i](x);
  profile->regularization_layer_s[i] += Since(t0);
  return y;
}

torch::Tensor FoldedMvsNet::Regularize(const torch::Tensor& variance,
                                       FoldedProfile* profile) const {
  torch::Tensor v = variance;
  v = options_.channels_last ? v.contiguous(at::MemoryFormat::ChannelsLast3d) : v.contiguous();
  return RegularizeFrom(Layer(0, v, profile), profile);
}

torch::Tensor FoldedMvsNet::RegularizeFrom(const torch::Tensor& c0, FoldedProfile* profile) const {
  const torch::Tensor c2 = Layer(2, Layer(1, c0, profile), profile);
  const torch::Tensor c4 = Layer(4, Layer(3, c2, profile), profile);
  torch::Tensor x = Layer(6, Layer(5, c4, profile), profile);
  x = Layer(7, x, profile).add_(c4);
  x = Layer(8, x, profile).add_(c2);
  x = Layer(9, x, profile).add_(c0);
  return Layer(10, x, profile).squeeze(1).contiguous();
}

torch::Tensor FoldedMvsNet::ChunkedFirstLayer(const MvsInput& in, FoldedProfile* profile) const {
  const int64_t V = in.images.size(1), D = in.depth_values.size(1);
  // The 2D features of every view, once; the slices' cost volumes look them up by view.
  const auto f0 = Clock::now();
  std::vector<torch::Tensor> views, feats;
  for (int64_t v = 0; v < V; ++v) {
    views.push_back(in.images.select(1, v));
    feats.push_back(Features(views.back()));
  }
  if (profile) profile->features_s = Since(f0);
  const FeatureFunction cached = [&](const torch::Tensor& x) {
    for (size_t v = 0; v < views.size(); ++v) {
      if (x.data_ptr() == views[v].data_ptr()) return feats[v];
    }
    return Features(x);
  };
  const FoldedConv& first = cost_[0];
  TORCH_CHECK(!first.transposed && first.stride == 1 && first.padding == 1 &&
                  first.weight.size(2) == 3,
              "the first 3D layer is expected to be a 3x3x3 convolution with stride 1");
  torch::Tensor c0;
  const int64_t grid = in.images.size(3) / FeatureNetImpl::kStride * (in.images.size(4) / FeatureNetImpl::kStride);
  const int64_t chunk = options_.depth_chunk > 0
                            ? options_.depth_chunk
                            : std::max<int64_t>(1, 8 * 80 * 64 / std::max<int64_t>(1, grid));
  for (int64_t lo = 0; lo < D; lo += chunk) {
    const int64_t hi = std::min(D, lo + chunk);
    const int64_t a = std::max<int64_t>(0, lo - 1), b = std::min(D, hi + 1);  // with the halo
    MvsInput part = in;
    part.depth_values = in.depth_values.slice(1, a, b);
    torch::Tensor v = FusedVarianceCostVolume(part, cached);  // [B,C,b-a,H,W], channels last
    v = options_.channels_last ? v.contiguous(at::MemoryFormat::ChannelsLast3d) : v.contiguous();
    // Zero hypotheses beyond the ends of the volume, as the whole-volume convolution's padding.
    if (a == lo || b == hi) v = at::constant_pad_nd(v, {0, 0, 0, 0, a == lo ? 1 : 0, b == hi ? 1 : 0});
    const auto t0 = Clock::now();
    torch::Tensor y =
        first.onednn && OneDnnUsable(v)
            ? at::mkldnn_convolution(v, first.weight, first.bias, {0, 1, 1}, {1, 1, 1}, {1, 1, 1}, 1)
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

MvsOutput FoldedMvsNet::forward(const MvsInput& in, FoldedProfile* profile) const {
  CheckMvsInput(in);
  TORCH_CHECK(in.images.scalar_type() == feature_.front().weight.scalar_type(), "images are ",
              in.images.scalar_type(), " but the folded weights are ",
              feature_.front().weight.scalar_type());
  c10::InferenceMode guard;
  if (profile) {
    *profile = FoldedProfile();
    profile->regularization_layer_s.assign(cost_.size(), 0.0);
  }
  auto t0 = Clock::now();
  torch::Tensor cost;
  const bool fused = options_.fused_cost_volume && in.images.device().is_cpu() &&
                     in.images.scalar_type() == at::kFloat;
  if (fused && options_.depth_chunk != 0) {
    const torch::Tensor c0 = ChunkedFirstLayer(in, profile);
    if (profile) {
      // The slices' first layer counts as regularisation, the rest as cost volume.
      profile->cost_volume_s = Since(t0) - profile->regularization_layer_s[0];
    }
    t0 = Clock::now();
    cost = RegularizeFrom(c0, profile);
    if (profile) profile->regularization_s = Since(t0) + profile->regularization_layer_s[0];
  } else {
    double features_s = 0;
    const auto volume = options_.fused_cost_volume ? FusedVarianceCostVolume : VarianceCostVolume;
    const torch::Tensor variance = volume(in, [&](const torch::Tensor& x) {
      const auto f0 = Clock::now();
      torch::Tensor f = Features(x);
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
  RegressDepth(cost, in.depth_values, false, &out);
  if (profile) profile->regression_s = Since(t0);
  return out;
}

}  // namespace adaptive_mvs
