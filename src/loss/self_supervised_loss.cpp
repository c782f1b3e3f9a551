#include "adaptive_mvs/loss/self_supervised_loss.h"

#include <ATen/ATen.h>

#include <sstream>

#include "adaptive_mvs/loss/image_losses.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {
namespace {

void CheckFinite(const at::Tensor& t, const std::string& what) {
  if (!at::isfinite(t).all().item<bool>()) {
    throw NonFiniteLossError(what + " contains NaN or Inf: the step is skipped (check the "
                                    "input images, poses and depth range, or lower the rate)");
  }
}

}  // namespace

std::string LossTerms::ToString() const {
  std::ostringstream s;
  s << "L_self " << (total.defined() ? total.item<double>() : 0.0) << " (photo " << photometric
    << ", ssim " << ssim << ", smooth " << smoothness << ", mask " << mask << ", valid " << valid_fraction << ")";
  return s.str();
}

LossTerms SelfSupervisedLoss(const MvsOutput& out, const SelfSupervisedLossConfig& config) {
  TORCH_CHECK(!out.views.empty() && out.reference_small.defined(),
              "SelfSupervisedLoss needs a forward pass with synthesize_views = true");
  CheckFinite(out.depth, "the predicted depth");
  CheckFinite(out.reference_small, "the reference image");
  LossTerms terms;
  at::Tensor photo = at::zeros({}, out.depth.options());
  at::Tensor ssim = at::zeros({}, out.depth.options());
  at::Tensor mask = at::zeros({}, out.depth.options());
  double valid = 0, confidence = 0;
  for (size_t i = 0; i < out.views.size(); ++i) {
    const ViewSynthesis& v = out.views[i];
    CheckFinite(v.warped, "warped source view " + std::to_string(i + 1));
    const at::Tensor weight =
        (config.use_confidence_mask && v.c_tau.defined()) ? v.c_tau * v.c_proj : v.c_proj;
    photo = photo + MaskedPhotometricL1(out.reference_small, v.warped, weight, v.c_proj);
    ssim = ssim + MaskedSsimLoss(out.reference_small, v.warped, v.c_proj);
    valid += v.c_proj.mean().item<double>();
    if (config.use_confidence_mask && v.c_tau.defined()) {
      const at::Tensor count = v.c_proj.sum().clamp_min(1.0);
      mask = mask - (at::log(v.c_tau.clamp_min(1e-6)) * v.c_proj).sum() / count;
      confidence += ((v.c_tau * v.c_proj).sum() / count).item<double>();
    } else {
      confidence += 1.0;
    }
  }
  const at::Tensor smooth = EdgeAwareSmoothness(out.depth, out.reference_small);
  terms.total = config.gamma_photo * photo + config.gamma_ssim * ssim +
                config.gamma_smooth * smooth + config.gamma_mask * mask;
  CheckFinite(terms.total, "the self-supervised loss");
  terms.photometric = config.gamma_photo * photo.item<double>();
  terms.ssim = config.gamma_ssim * ssim.item<double>();
  terms.smoothness = config.gamma_smooth * smooth.item<double>();
  terms.mask = config.gamma_mask * mask.item<double>();
  terms.valid_fraction = valid / out.views.size();
  terms.mean_confidence = confidence / out.views.size();
  return terms;
}

}  // namespace adaptive_mvs
