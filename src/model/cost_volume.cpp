// The two implementations of the variance cost volume: the reference (plane-sweep warping with
// grid_sampler, autograd's backward) and the fused CPU kernel (one pass per hypothesis and
// pixel, its own backward). See model/cost_volume.h.
#include "adaptive_mvs/model/cost_volume.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <c10/core/GradMode.h>
#include <torch/csrc/autograd/custom_function.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/model/feature_net.h"

namespace adaptive_mvs {

torch::Tensor VarianceCostVolume(const MvsInput& in, const FeatureFunction& features) {
  const int64_t V = in.images.size(1);
  const int64_t h = in.images.size(3) / FeatureNetImpl::kStride;
  const int64_t w = in.images.size(4) / FeatureNetImpl::kStride;
  const torch::Tensor K_small = ScaledIntrinsics(in.intrinsics, 1.0 / FeatureNetImpl::kStride);

  const torch::Tensor ref_feature = features(in.images.select(1, 0));  // [B,32,h,w]
  const torch::Tensor ref_volume = ref_feature.unsqueeze(2);           // [B,32,1,h,w]
  torch::Tensor volume_sum, volume_sq_sum;                             // [B,32,D,h,w]
  for (int64_t v = 1; v < V; ++v) {
    const torch::Tensor src_feature = features(in.images.select(1, v));
    const torch::Tensor T_src_ref =
        at::matmul(at::inverse(in.T_world_cam.select(1, v)), in.T_world_cam.select(1, 0));
    torch::Tensor warped = PlaneSweepWarp(src_feature, K_small.select(1, 0), K_small.select(1, v),
                                          T_src_ref, in.depth_values, h, w);
    // Squares as products: the backward of pow(x, 2) evaluates pow(x, 1) element by element,
    // several times slower than the backward of x * x on these volumes.
    if (!volume_sum.defined()) {
      volume_sum = warped + ref_volume;
      volume_sq_sum = warped * warped + ref_volume * ref_volume;
    } else if (c10::GradMode::is_enabled()) {
      volume_sum = volume_sum + warped;
      volume_sq_sum = at::addcmul(volume_sq_sum, warped, warped);
    } else {
      volume_sum.add_(warped);
      volume_sq_sum.addcmul_(warped, warped);
    }
  }
  const double inv_views = 1.0 / static_cast<double>(V);
  // Variance over views: E[x^2] - E[x]^2.
  if (c10::GradMode::is_enabled()) {
    const torch::Tensor mean = volume_sum * inv_views;
    return at::addcmul(volume_sq_sum * inv_views, mean, mean, -1.0);
  }
  volume_sum.mul_(inv_views);
  return volume_sq_sum.mul_(inv_views).sub_(volume_sum.mul_(volume_sum));
}

namespace {

// Bilinear taps of one source sample: the point d * (A [x y 1]^T) + b (A = K_src R K_ref^-1,
// b = K_src t, at the feature grid), sampled with zero padding as grid_sampler(align_corners=
// true) does. Writes up to 4 (offset into the Hs x Ws grid, weight) pairs and returns their
// number; none for a point behind the source camera or outside the image.
int SourceTaps(const double* A, const double* b, double depth, int64_t x, int64_t y, int64_t Hs,
               int64_t Ws, int64_t* offset, float* weight) {
  const double X = depth * (A[0] * x + A[1] * y + A[2]) + b[0];
  const double Y = depth * (A[3] * x + A[4] * y + A[5]) + b[1];
  const double Z = depth * (A[6] * x + A[7] * y + A[8]) + b[2];
  if (!(Z > 1e-6)) return 0;
  const double u = X / Z, v = Y / Z;
  if (!(u > -1.0 && v > -1.0 && u < static_cast<double>(Ws) && v < static_cast<double>(Hs))) {
    return 0;
  }
  const int64_t x0 = static_cast<int64_t>(std::floor(u));
  const int64_t y0 = static_cast<int64_t>(std::floor(v));
  const float fx = static_cast<float>(u - x0), fy = static_cast<float>(v - y0);
  const float w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  const int64_t xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
  int n = 0;
  for (int k = 0; k < 4; ++k) {
    if (xs[k] < 0 || xs[k] >= Ws || ys[k] < 0 || ys[k] >= Hs) continue;
    offset[n] = ys[k] * Ws + xs[k];
    weight[n] = w[k];
    ++n;
  }
  return n;
}

// The geometry and the views of one batch element of the fused cost volume.
struct FusedViews {
  const float* feats;   // [V, H, W, C]: view 0 is the reference; channels last
  const double* A;      // [V, 9]; row 0 unused
  const double* b;      // [V, 3]; row 0 unused
  const float* depths;  // [D]
  int64_t V, D, H, W, C;
};

// Element strides of a [C, D, H, W] volume of one batch element, in any memory layout.
struct VolumeStrides {
  int64_t c, d, y, x;
  int64_t operator()(int64_t ch, int64_t d_, int64_t y_, int64_t x_) const {
    return ch * c + d_ * d + y_ * y + x_ * x;
  }
};

VolumeStrides StridesOf(const torch::Tensor& volume /*[C,D,H,W]*/) {
  return {volume.stride(0), volume.stride(1), volume.stride(2), volume.stride(3)};
}

// Samples every source at hypothesis d and reference pixel (x, y): vals [V, C] (row 0 the
// reference feature, a source without taps all zeros), taps [V] with their offsets/weights.
// kC > 0: the channel count known at compile time (the network's 32), so that the channel loops
// become a few vector instructions; 0: f.C.
template <int64_t kC>
inline __attribute__((always_inline)) void SampleViews(const FusedViews& f, int64_t d, int64_t y,
                                                       int64_t x, float* vals, int* taps,
                                                       int64_t* offsets, float* weights) {
  const int64_t C = kC > 0 ? kC : f.C, plane = f.H * f.W * C;
  const float* r = f.feats + (y * f.W + x) * C;
  for (int64_t c = 0; c < C; ++c) vals[c] = r[c];
  for (int64_t v = 1; v < f.V; ++v) {
    float* a = vals + v * C;
    for (int64_t c = 0; c < C; ++c) a[c] = 0.0f;
    taps[v] = SourceTaps(f.A + 9 * v, f.b + 3 * v, f.depths[d], x, y, f.H, f.W, offsets + 4 * v,
                         weights + 4 * v);
    const float* src = f.feats + v * plane;
    for (int k = 0; k < taps[v]; ++k) {
      const float* p = src + offsets[4 * v + k] * C;
      const float wk = weights[4 * v + k];
      for (int64_t c = 0; c < C; ++c) a[c] += wk * p[c];
    }
  }
}

// Scratch space of one thread: every view's samples of one pixel and their taps.
struct SampleScratch {
  explicit SampleScratch(const FusedViews& f)
      : vals(f.V * f.C),
        weights(4 * f.V),
        mean(f.C),
        coeff(f.C),
        g(f.C),
        offsets(4 * f.V),
        taps(f.V) {}
  std::vector<float> vals, weights, mean, coeff, g;
  std::vector<int64_t> offsets;
  std::vector<int> taps;
};

// Rows [begin, end) of (d, y) of the variance over views E[x^2] - E[x]^2.
template <int64_t kC>
inline __attribute__((always_inline)) void ForwardRows(const FusedViews& f, int64_t begin,
                                                       int64_t end, float* out,
                                                       const VolumeStrides& so, SampleScratch& w) {
  const int64_t C = kC > 0 ? kC : f.C;
  const float inv_views = 1.0f / static_cast<float>(f.V);
  float* vals = w.vals.data();
  for (int64_t row = begin; row < end; ++row) {
    const int64_t d = row / f.H, y = row % f.H;
    for (int64_t x = 0; x < f.W; ++x) {
      SampleViews<kC>(f, d, y, x, vals, w.taps.data(), w.offsets.data(), w.weights.data());
      float* s = w.mean.data();
      float* q = w.coeff.data();
      for (int64_t c = 0; c < C; ++c) {
        s[c] = vals[c];
        q[c] = vals[c] * vals[c];
      }
      for (int64_t v = 1; v < f.V; ++v) {
        const float* a = vals + v * C;
        for (int64_t c = 0; c < C; ++c) {
          s[c] += a[c];
          q[c] += a[c] * a[c];
        }
      }
      float* o = out + so(0, d, y, x);
      if (so.c == 1) {  // channels last: one contiguous store
        for (int64_t c = 0; c < C; ++c)
          o[c] = q[c] * inv_views - (s[c] * inv_views) * (s[c] * inv_views);
      } else {
        for (int64_t c = 0; c < C; ++c) {
          o[c * so.c] = q[c] * inv_views - (s[c] * inv_views) * (s[c] * inv_views);
        }
      }
    }
  }
}

// Rows [begin, end) of the backward (VarianceBackward).
template <int64_t kC>
inline __attribute__((always_inline)) void BackwardRows(const FusedViews& f, int64_t begin,
                                                        int64_t end, const float* grad,
                                                        const VolumeStrides& sg, float* g_feats,
                                                        SampleScratch& w) {
  const int64_t C = kC > 0 ? kC : f.C, plane = f.H * f.W * C;
  const float two_over_views = 2.0f / static_cast<float>(f.V);
  const float inv_views = 1.0f / static_cast<float>(f.V);
  float* vals = w.vals.data();
  float* mean = w.mean.data();
  float* coeff = w.coeff.data();
  float* g = w.g.data();
  for (int64_t row = begin; row < end; ++row) {
    const int64_t d = row / f.H, y = row % f.H;
    for (int64_t x = 0; x < f.W; ++x) {
      SampleViews<kC>(f, d, y, x, vals, w.taps.data(), w.offsets.data(), w.weights.data());
      const float* gp = grad + sg(0, d, y, x);
      if (sg.c == 1) {
        for (int64_t c = 0; c < C; ++c) g[c] = gp[c] * two_over_views;
      } else {
        for (int64_t c = 0; c < C; ++c) g[c] = gp[c * sg.c] * two_over_views;
      }
      for (int64_t c = 0; c < C; ++c) mean[c] = vals[c];
      for (int64_t v = 1; v < f.V; ++v) {
        for (int64_t c = 0; c < C; ++c) mean[c] += vals[v * C + c];
      }
      for (int64_t c = 0; c < C; ++c) mean[c] *= inv_views;
      float* gr = g_feats + (y * f.W + x) * C;
      for (int64_t c = 0; c < C; ++c) gr[c] += g[c] * (vals[c] - mean[c]);
      for (int64_t v = 1; v < f.V; ++v) {
        const int taps = w.taps[v];
        if (taps == 0) continue;
        const float* a = vals + v * C;
        for (int64_t c = 0; c < C; ++c) coeff[c] = g[c] * (a[c] - mean[c]);
        float* gs = g_feats + v * plane;
        for (int k = 0; k < taps; ++k) {
          float* p = gs + w.offsets[4 * v + k] * C;
          const float wk = w.weights[4 * v + k];
          for (int64_t c = 0; c < C; ++c) p[c] += wk * coeff[c];
        }
      }
    }
  }
}

// The hot loops, compiled for AVX-512, AVX2 and the x86-64 baseline (GCC picks the clone for
// the CPU when the library loads), for 32 channels and for any count.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define AMVS_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define AMVS_VECTOR_CLONES
#endif

AMVS_VECTOR_CLONES void ForwardRows32(const FusedViews& f, int64_t begin, int64_t end, float* out,
                                      const VolumeStrides& so, SampleScratch& w) {
  ForwardRows<32>(f, begin, end, out, so, w);
}
void ForwardRowsAny(const FusedViews& f, int64_t begin, int64_t end, float* out,
                    const VolumeStrides& so, SampleScratch& w) {
  ForwardRows<0>(f, begin, end, out, so, w);
}
AMVS_VECTOR_CLONES void BackwardRows32(const FusedViews& f, int64_t begin, int64_t end,
                                       const float* grad, const VolumeStrides& sg, float* g_feats,
                                       SampleScratch& w) {
  BackwardRows<32>(f, begin, end, grad, sg, g_feats, w);
}
void BackwardRowsAny(const FusedViews& f, int64_t begin, int64_t end, const float* grad,
                     const VolumeStrides& sg, float* g_feats, SampleScratch& w) {
  BackwardRows<0>(f, begin, end, grad, sg, g_feats, w);
}

// The variance over views E[x^2] - E[x]^2 of every hypothesis, pixel and channel, written once
// into out [C, D, H, W] (strides `so`); no warped volume and no running sums are held.
void VarianceForward(const FusedViews& f, float* out, const VolumeStrides& so) {
  at::parallel_for(0, f.D * f.H, 1, [&](int64_t begin, int64_t end) {
    SampleScratch w(f);
    (f.C == 32 ? ForwardRows32 : ForwardRowsAny)(f, begin, end, out, so, w);
  });
}

// The gradient of the variance with respect to every view's features: d var / d x_v =
// 2 (x_v - mean) / V, gathered straight back for the reference and scattered through the
// bilinear taps for the sources. Each thread scatters into its own copy of the (small) feature
// maps, summed at the end, so no two threads write the same place.
void VarianceBackward(const FusedViews& f, const float* grad /*[C,D,H,W], strides sg*/,
                      const VolumeStrides& sg, float* grad_feats /*[V,H,W,C], zeroed*/) {
  const int64_t size = f.V * f.H * f.W * f.C;
  const int threads = std::max(1, at::get_num_threads());
  std::vector<float> partial(static_cast<size_t>(threads) * size, 0.0f);
  at::parallel_for(0, f.D * f.H, 1, [&](int64_t begin, int64_t end) {
    const int t = std::min(std::max(0, at::get_thread_num()), threads - 1);
    SampleScratch w(f);
    (f.C == 32 ? BackwardRows32 : BackwardRowsAny)(
        f, begin, end, grad, sg, partial.data() + static_cast<size_t>(t) * size, w);
  });
  at::parallel_for(0, size, 4096, [&](int64_t begin, int64_t end) {
    for (int t = 0; t < threads; ++t) {
      const float* p = partial.data() + static_cast<size_t>(t) * size;
      for (int64_t i = begin; i < end; ++i) grad_feats[i] += p[i];
    }
  });
}

FusedViews ViewsOf(const torch::Tensor& feats, const torch::Tensor& A, const torch::Tensor& b,
                   const torch::Tensor& depths, int64_t i) {
  return {feats[i].data_ptr<float>(),
          A[i].data_ptr<double>(),
          b[i].data_ptr<double>(),
          depths[i].data_ptr<float>(),
          feats.size(1),
          depths.size(1),
          feats.size(2),
          feats.size(3),
          feats.size(4)};
}

// feats [B,V,H,W,C] fp32, A [B,V,9] and b [B,V,3] fp64, depths [B,D] fp32, all contiguous;
// returns the variance [B,C,D,H,W], contiguous or with channels-last strides.
torch::Tensor RunVarianceForward(const torch::Tensor& feats, const torch::Tensor& A,
                                 const torch::Tensor& b, const torch::Tensor& depths,
                                 bool channels_last) {
  const int64_t B = feats.size(0), D = depths.size(1);
  const int64_t H = feats.size(2), W = feats.size(3), C = feats.size(4);
  const torch::Tensor out =
      channels_last ? at::empty({B, D, H, W, C}, feats.options()).permute({0, 4, 1, 2, 3})
                    : at::empty({B, C, D, H, W}, feats.options());
  for (int64_t i = 0; i < B; ++i) {
    const torch::Tensor o = out[i];
    VarianceForward(ViewsOf(feats, A, b, depths, i), o.data_ptr<float>(), StridesOf(o));
  }
  return out;
}

// The cost volume as an autograd node: the forward kernel above, and its own backward into
// the features (the geometry carries no gradient). First-order only: the backward is not
// itself differentiable.
class FusedVarianceFunction : public torch::autograd::Function<FusedVarianceFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& feats,
                               const torch::Tensor& A, const torch::Tensor& b,
                               const torch::Tensor& depths) {
    ctx->save_for_backward({feats, A, b, depths});
    // Contiguous: LibTorch 1.13's oneDNN 3D convolution (forward and backward) turns a
    // channels-last volume into a contiguous one first, a slow transposing copy of 42 MB at
    // 320x256/D=64.
    return RunVarianceForward(feats, A, b, depths, /*channels_last=*/false);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor& feats = saved[0];
    const torch::Tensor grad = grads[0].to(at::kFloat);  // any layout: read by its strides
    torch::Tensor grad_feats = at::zeros_like(feats, at::MemoryFormat::Contiguous);
    for (int64_t i = 0; i < feats.size(0); ++i) {
      const torch::Tensor g = grad[i];
      VarianceBackward(ViewsOf(feats, saved[1], saved[2], saved[3], i), g.data_ptr<float>(),
                       StridesOf(g), grad_feats[i].data_ptr<float>());
    }
    return {grad_feats, torch::Tensor(), torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor FusedVarianceCostVolume(const MvsInput& in, const FeatureFunction& features) {
  const bool cpu_float = in.images.device().is_cpu() && in.images.scalar_type() == at::kFloat;
  if (!cpu_float) return VarianceCostVolume(in, features);
  const int64_t B = in.images.size(0), V = in.images.size(1);
  const int64_t H = in.images.size(3) / FeatureNetImpl::kStride;
  const int64_t W = in.images.size(4) / FeatureNetImpl::kStride;
  const torch::Tensor K =
      ScaledIntrinsics(in.intrinsics.to(at::kDouble), 1.0 / FeatureNetImpl::kStride);
  const torch::Tensor T = in.T_world_cam.to(at::kDouble);
  const torch::Tensor depths = in.depth_values.to(at::kFloat).contiguous();
  torch::Tensor A = at::zeros({B, V, 9}, K.options()), b = at::zeros({B, V, 3}, K.options());
  std::vector<torch::Tensor> views;
  for (int64_t v = 0; v < V; ++v) {
    views.push_back(features(in.images.select(1, v)));  // [B,C,h,w]
    TORCH_CHECK(views.back().size(2) == H && views.back().size(3) == W, "features are ",
                views.back().sizes(), ", expected ", H, "x", W);
    if (v == 0) continue;
    const torch::Tensor T_src_ref = at::matmul(at::inverse(T.select(1, v)), T.select(1, 0));
    const torch::Tensor R = T_src_ref.slice(1, 0, 3).slice(2, 0, 3);
    const torch::Tensor t = T_src_ref.slice(1, 0, 3).slice(2, 3, 4);
    A.select(1, v).copy_(
        at::matmul(at::matmul(K.select(1, v), R), at::inverse(K.select(1, 0))).reshape({B, 9}));
    b.select(1, v).copy_(at::matmul(K.select(1, v), t).reshape({B, 3}));
  }
  // [B,V,h,w,C]: all C channels of a source pixel in one place.
  const torch::Tensor feats = at::stack(views, 1).permute({0, 1, 3, 4, 2}).contiguous();
  // Inference: [B,C,D,H,W] with channels-last strides, the layout the fast path's slices want.
  return c10::GradMode::is_enabled() && feats.requires_grad()
             ? FusedVarianceFunction::apply(feats, A, b, depths)
             : RunVarianceForward(feats, A, b, depths, /*channels_last=*/true);
}
}  // namespace adaptive_mvs
