#include "adaptive_mvs/loss/self_supervised_loss.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "adaptive_mvs/loss/image_losses.h"
#include "adaptive_mvs/loss/ssim.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {
namespace {

void CheckFinite(const at::Tensor& t, const std::string& what) {
  if (!at::isfinite(t).all().item<bool>()) {
    throw NonFiniteLossError(what +
                             " contains NaN or Inf: the step is skipped (check the "
                             "input images, poses and depth range, or lower the rate)");
  }
}

}  // namespace

std::string LossTerms::ToString() const {
  std::ostringstream s;
  s << "L_self " << (total.defined() ? total.item<double>() : 0.0) << " (photo " << photometric
    << ", ssim " << ssim << ", smooth " << smoothness << ", mask " << mask << ", valid "
    << valid_fraction << ")";
  return s.str();
}

namespace {

// One source's per-pixel errors on its grid, [B,1,h,w] each (means over the channels): the
// photometric L1 weighted by C_tau * C_proj (C_proj alone without the mask) and 1 - SSIM where
// the source is seen. `warped` is the source after the exposure normalisation, if any.
struct ViewMaps {
  at::Tensor warped, weight, photo, ssim;
};

ViewMaps MapsOf(const at::Tensor& reference, const ViewSynthesis& v,
                const SelfSupervisedLossConfig& config) {
  ViewMaps m;
  m.warped = v.warped;
  if (config.normalize_exposure) {
    const at::Tensor count = v.c_proj.sum({2, 3}, true).clamp_min(1.0);
    const at::Tensor ref_mean = (reference * v.c_proj).sum({2, 3}, true) / count;
    const at::Tensor src_mean = (v.warped.detach() * v.c_proj).sum({2, 3}, true) / count;
    m.warped = v.warped * (ref_mean / src_mean.clamp_min(1e-3)).detach();
  }
  m.weight = (config.use_confidence_mask && v.c_tau.defined()) ? v.c_tau * v.c_proj : v.c_proj;
  return m;
}

void AddPixelMaps(const at::Tensor& reference, const ViewSynthesis& v, ViewMaps* m) {
  m->photo = ((reference - m->warped).abs() * m->weight).mean(1, true);
  m->ssim = ((1.0 - Ssim(reference * v.c_proj, m->warped * v.c_proj)) * v.c_proj).mean(1, true);
}

struct ScaleTerms {
  at::Tensor photo, ssim, mask, smooth;
  double valid = 0, confidence = 0;  // summed over views
};

// The terms of one grid: the depth, the pooled reference and the views warped with that depth.
ScaleTerms TermsAt(const at::Tensor& depth, const at::Tensor& reference,
                   const std::vector<ViewSynthesis>& views, const SelfSupervisedLossConfig& config,
                   const std::string& what) {
  CheckFinite(depth, "the predicted " + what);
  CheckFinite(reference, "the reference image");
  ScaleTerms t;
  t.photo = at::zeros({}, depth.options());
  t.ssim = at::zeros({}, depth.options());
  t.mask = at::zeros({}, depth.options());
  const bool min_reduction = config.view_reduction == "min";
  std::vector<at::Tensor> photo_maps, ssim_maps, valid_maps;  // per view [B,1,h,w] ("min")
  for (size_t i = 0; i < views.size(); ++i) {
    const ViewSynthesis& v = views[i];
    CheckFinite(v.warped, "warped source view " + std::to_string(i + 1));
    ViewMaps m = MapsOf(reference, v, config);
    if (min_reduction) {
      AddPixelMaps(reference, v, &m);
      photo_maps.push_back(m.photo);
      ssim_maps.push_back(m.ssim);
      valid_maps.push_back(v.c_proj);
    } else {
      t.photo = t.photo + MaskedPhotometricL1(reference, m.warped, m.weight, v.c_proj);
      t.ssim = t.ssim + MaskedSsimLoss(reference, m.warped, v.c_proj);
    }
    t.valid += v.c_proj.mean().item<double>();
    if (config.use_confidence_mask && v.c_tau.defined()) {
      const at::Tensor count = v.c_proj.sum().clamp_min(1.0);
      t.mask = t.mask - (at::log(v.c_tau.clamp_min(1e-6)) * v.c_proj).sum() / count;
      t.confidence += ((v.c_tau * v.c_proj).sum() / count).item<double>();
    } else {
      t.confidence += 1.0;
    }
  }
  if (min_reduction && !views.empty()) {
    // Per pixel the view with the lowest weighted error among those that see it.
    const at::Tensor photo = at::cat(photo_maps, 1), ssim = at::cat(ssim_maps, 1);  // [B,V,h,w]
    const at::Tensor valid = at::cat(valid_maps, 1) > 0.5;
    const at::Tensor combined = config.gamma_photo * photo + config.gamma_ssim * ssim;
    const at::Tensor best =
        at::where(valid, combined.detach(), at::full_like(combined, 1e9)).argmin(1, true);
    const at::Tensor seen = valid.any(1, true).to(photo.scalar_type());  // [B,1,h,w]
    const at::Tensor count = seen.sum().clamp_min(1.0);
    t.photo = (photo.gather(1, best) * seen).sum() / count;
    t.ssim = (ssim.gather(1, best) * seen).sum() / count;
  }
  t.smooth = EdgeAwareSmoothness(depth, reference);
  return t;
}

}  // namespace

LossTerms SelfSupervisedLoss(const MvsOutput& out, const SelfSupervisedLossConfig& config) {
  TORCH_CHECK(!out.views.empty() && out.reference_small.defined(),
              "SelfSupervisedLoss needs a forward pass with synthesize_views = true");
  ScaleTerms t = TermsAt(out.depth, out.reference_small, out.views, config, "depth");
  // With the refinement, the same loss on its grid with the refined depth, added (as MVSNet
  // adds the refined depth's supervised loss): the refinement learns from the sources too.
  if (!out.views_refined.empty()) {
    TORCH_CHECK(out.reference_half.defined() && out.depth_refined.defined(),
                "refined views without the refined depth and reference");
    const ScaleTerms f =
        TermsAt(out.depth_refined, out.reference_half, out.views_refined, config, "refined depth");
    t.photo = t.photo + f.photo;
    t.ssim = t.ssim + f.ssim;
    t.mask = t.mask + f.mask;
    t.smooth = t.smooth + f.smooth;
    t.valid += f.valid;
    t.confidence += f.confidence;
  }
  const double views = static_cast<double>(out.views.size() + out.views_refined.size());
  LossTerms terms;
  terms.total = config.gamma_photo * t.photo + config.gamma_ssim * t.ssim +
                config.gamma_smooth * t.smooth + config.gamma_mask * t.mask;
  CheckFinite(terms.total, "the self-supervised loss");
  terms.photometric = config.gamma_photo * t.photo.item<double>();
  terms.ssim = config.gamma_ssim * t.ssim.item<double>();
  terms.smoothness = config.gamma_smooth * t.smooth.item<double>();
  terms.mask = config.gamma_mask * t.mask.item<double>();
  terms.valid_fraction = t.valid / views;
  terms.mean_confidence = t.confidence / views;
  return terms;
}

std::vector<ReconstructionErrorMap> ReconstructionErrorMaps(
    const MvsOutput& out, const SelfSupervisedLossConfig& config) {
  TORCH_CHECK(!out.views.empty() && out.reference_small.defined(),
              "ReconstructionErrorMaps needs a forward pass with synthesize_views = true");
  std::vector<ReconstructionErrorMap> maps;
  const auto grid = [&](const at::Tensor& reference, const std::vector<ViewSynthesis>& views) {
    std::vector<at::Tensor> errors, seen;
    for (const ViewSynthesis& v : views) {
      ViewMaps m = MapsOf(reference, v, config);
      AddPixelMaps(reference, v, &m);
      errors.push_back(config.gamma_photo * m.photo + config.gamma_ssim * m.ssim);
      seen.push_back(v.c_proj > 0.5);
    }
    const at::Tensor error = at::cat(errors, 1), valid = at::cat(seen, 1);  // [B,V,h,w]
    ReconstructionErrorMap map;
    map.seen = valid.any(1, true);
    if (config.view_reduction == "min") {
      map.error = at::where(valid, error, at::full_like(error, INFINITY)).amin(1, true);
    } else {
      const at::Tensor v = valid.to(error.scalar_type());
      map.error = (error * v).sum(1, true) / v.sum(1, true).clamp_min(1.0);
    }
    map.error = at::where(map.seen, map.error, at::zeros_like(map.error));
    maps.push_back(map);
  };
  grid(out.reference_small, out.views);
  if (!out.views_refined.empty()) grid(out.reference_half, out.views_refined);
  return maps;
}

double PairedTileGain(const std::vector<ReconstructionErrorMap>& before,
                      const std::vector<ReconstructionErrorMap>& after, int tile) {
  TORCH_CHECK(before.size() == after.size(), "PairedTileGain needs maps of the same grids");
  TORCH_CHECK(tile >= 1, "PairedTileGain: tile must be >= 1");
  std::vector<at::Tensor> gains;
  for (size_t i = 0; i < before.size(); ++i) {
    const ReconstructionErrorMap& a = before[i];
    const ReconstructionErrorMap& b = after[i];
    TORCH_CHECK(a.error.sizes() == b.error.sizes() && a.error.dim() == 4,
                "PairedTileGain: maps of grid ", i, " differ in size");
    const at::Tensor both = (a.seen & b.seen).to(at::kDouble);
    const at::Tensor gain = (a.error.to(at::kDouble) - b.error.to(at::kDouble)) * both;
    const int64_t th = std::min<int64_t>(tile, a.error.size(2));
    const int64_t tw = std::min<int64_t>(tile, a.error.size(3));
    // Sums per tile: pooling means times the tile's area.
    const at::Tensor sums = at::avg_pool2d(gain, {th, tw}, {th, tw}) * double(th * tw);
    const at::Tensor counts = at::avg_pool2d(both, {th, tw}, {th, tw}) * double(th * tw);
    const at::Tensor kept = counts >= 0.5 * double(th * tw);  // tiles mostly seen by both
    gains.push_back((sums / counts.clamp_min(1.0)).masked_select(kept));
  }
  if (gains.empty()) return NAN;
  const at::Tensor g = at::cat(gains);
  const int64_t n = g.numel();
  if (n < 2) return NAN;
  const double mean = g.mean().item<double>();
  const double sd = g.std().item<double>();
  if (!(sd > 0)) return mean > 0 ? INFINITY : mean < 0 ? -INFINITY : 0.0;
  return mean / (sd / std::sqrt(static_cast<double>(n)));
}

}  // namespace adaptive_mvs
