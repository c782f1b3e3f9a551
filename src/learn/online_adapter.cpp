// The online adapter: its buffers, its worker and its steps on the candidate; the guard check
// that judges the candidate is online_adapter_guard.cpp.
#include "adaptive_mvs/learn/online_adapter.h"

#include <ATen/Parallel.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adam.h>
#include <torch/optim/sgd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/core.hpp>
#include <set>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/learn/objectives.h"
#include "adaptive_mvs/learn/worker_thread.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "adaptive_mvs/synthetic/scene_renderer.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"

namespace adaptive_mvs {
namespace {

double NowSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// The guard's score: photometric + SSIM reconstruction error where the views overlap, with no
// learned mask (tau could otherwise hide errors) and no smoothness prior.
SelfSupervisedLossConfig GuardLoss(SelfSupervisedLossConfig loss) {
  loss.gamma_smooth = 0;
  loss.gamma_mask = 0;
  loss.use_confidence_mask = false;
  return loss;
}

// The step's terms: its one window's, or the mean over its windows (total: the step's loss).
LossTerms MeanTerms(const std::vector<LossTerms>& window_terms, double loss) {
  LossTerms terms = window_terms.front();
  if (window_terms.size() == 1) return terms;
  terms.total = torch::tensor(loss);
  for (size_t i = 1; i < window_terms.size(); ++i) {
    const LossTerms& t = window_terms[i];
    terms.photometric += t.photometric;
    terms.ssim += t.ssim;
    terms.smoothness += t.smoothness;
    terms.mask += t.mask;
    terms.valid_fraction += t.valid_fraction;
    terms.mean_confidence += t.mean_confidence;
  }
  const double k = static_cast<double>(window_terms.size());
  for (double* v : {&terms.photometric, &terms.ssim, &terms.smoothness, &terms.mask,
                    &terms.valid_fraction, &terms.mean_confidence}) {
    *v /= k;
  }
  return terms;
}

}  // namespace

std::shared_ptr<const WeightSet> CaptureWeights(AdaptiveMvsNetImpl& model, int64_t version) {
  auto w = std::make_shared<WeightSet>();
  w->version = version;
  torch::NoGradGuard no_grad;
  for (const auto& p : model.parameters(true)) w->tensors.push_back(p.detach().clone());
  for (const auto& b : model.buffers(true)) w->tensors.push_back(b.detach().clone());
  return w;
}

void LoadWeights(const WeightSet& weights, AdaptiveMvsNetImpl& model) {
  std::vector<torch::Tensor> targets = model.parameters(true);
  for (const auto& b : model.buffers(true)) targets.push_back(b);
  if (targets.size() != weights.tensors.size()) {
    throw InputError("weights", "a weight set of " + std::to_string(weights.tensors.size()) +
                                    " tensors does not fit a model with " +
                                    std::to_string(targets.size()));
  }
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < targets.size(); ++i) {
    if (!targets[i].sizes().equals(weights.tensors[i].sizes())) {
      throw InputError("weights", "tensor " + std::to_string(i) + " has another shape");
    }
    targets[i].copy_(weights.tensors[i]);
  }
}

OnlineAdapter::OnlineAdapter(Config config, AdaptiveMvsNetImpl& initial, const CheckpointInfo& info,
                             const torch::Device& device)
    : config_(std::move(config)), info_(info), device_(device), rng_(config_.seed) {
  config_.Validate();
  enabled_ = config_.enabled;
  holdout_loss_ = GuardLoss(config_.loss);
  initial_ = CaptureWeights(initial, 0);
  candidate_ = AdaptiveMvsNet(info.config);
  serving_model_ = AdaptiveMvsNet(info.config);
  candidate_->to(device_);
  serving_model_->to(device_);
  LoadWeights(*initial_, *serving_model_);
  serving_model_->eval();
  for (auto& p : serving_model_->parameters(true)) p.set_requires_grad(false);
  if ((config_.guard && config_.revert_to_initial) || config_.keep_weight > 0) {
    initial_model_ = AdaptiveMvsNet(info.config);
    initial_model_->to(device_);
    LoadWeights(*initial_, *initial_model_);
    initial_model_->eval();
    for (auto& p : initial_model_->parameters(true)) p.set_requires_grad(false);
  }
  SelectTrainedParameters(info);
  serving_ = CaptureWeights(*serving_model_, 0);
  std::lock_guard<std::mutex> lock(model_mutex_);
  RestartCandidate();
  stats_.lr = ReportedRate();
  stats_.state = enabled_ ? "idle" : "disabled";
}

void OnlineAdapter::SelectTrainedParameters(const CheckpointInfo& info) {
  std::vector<std::string> no_rate;
  const std::vector<std::string> parts = config_.PartList();
  std::set<std::string> parts_found;
  const auto in_parts = [&](const std::string& key) {
    if (parts.empty()) return true;
    const std::string part = key.substr(0, key.find('.'));
    if (std::find(parts.begin(), parts.end(), part) == parts.end()) return false;
    parts_found.insert(part);
    return true;
  };
  size_t index = 0;
  for (const auto& p : candidate_->named_parameters(true)) {
    const bool trained = !IsConfidenceParameter(p.key()) && in_parts(p.key());  // tau frozen
    p.value().set_requires_grad(trained);
    const torch::Tensor& start = initial_->tensors[index++];  // parameters first, model order
    if (!trained) continue;
    trained_params_.push_back(p.value());
    anchor_.push_back(start.to(device_));
    // A tensor that starts at zero (a bias) may still move by max_drift of a typical weight.
    anchor_norms_.push_back(std::max(start.norm().item<double>(),
                                     1e-3 * std::sqrt(static_cast<double>(start.numel()))));
    if (config_.optimizer != "meta_sgd") continue;
    const auto rate = info.inner_rates.find(p.key());
    if (rate == info.inner_rates.end()) {
      no_rate.push_back(p.key());
    } else {
      param_rates_.push_back(rate->second * config_.rate_scale);
    }
  }
  for (const std::string& part : parts) {
    if (parts_found.count(part) == 0) {
      throw InputError(
          "adaptation_parts",
          "these weights have no part '" + part + "' to adapt" +
              (part == "refine" ? " (they were trained without the refinement)" : std::string()) +
              ": leave it out of adaptation_parts ('" + config_.parts + "')");
    }
  }
  if (!no_rate.empty()) {
    throw InputError(
        "adaptation_optimizer",
        "meta_sgd steps each tensor at the inner rate meta-learning learned for it, and " +
            (info.inner_rates.empty()
                 ? std::string("these weights carry none")
                 : "these weights lack it for " + std::to_string(no_rate.size()) + " of " +
                       std::to_string(trained_params_.size()) + " tensors (" + no_rate.front() +
                       ", ...)") +
            ": use weights trained with amvs train --mode meta --meta-learn-rates true, or "
            "adaptation_optimizer adam or sgd");
  }
}

OnlineAdapter::~OnlineAdapter() { Stop(); }

double OnlineAdapter::ReportedRate() const {
  if (param_rates_.empty()) return config_.lr;
  std::vector<double> sorted = param_rates_;  // meta_sgd: the median tensor's rate
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  return sorted[sorted.size() / 2];
}

void OnlineAdapter::RestartCandidate() {
  LoadWeights(*CaptureWeights(*serving_model_, 0), *candidate_);
  if (config_.optimizer == "adam") {
    optimizer_ = std::make_unique<torch::optim::Adam>(trained_params_,
                                                      torch::optim::AdamOptions(config_.lr));
  } else if (config_.optimizer == "meta_sgd") {
    std::vector<torch::optim::OptimizerParamGroup> groups;
    for (size_t i = 0; i < trained_params_.size(); ++i) {
      groups.emplace_back(std::vector<torch::Tensor>{trained_params_[i]},
                          std::make_unique<torch::optim::SGDOptions>(param_rates_[i]));
    }
    optimizer_ = std::make_unique<torch::optim::SGD>(std::move(groups),
                                                     torch::optim::SGDOptions(param_rates_[0]));
  } else {
    optimizer_ =
        std::make_unique<torch::optim::SGD>(trained_params_, torch::optim::SGDOptions(config_.lr));
  }
}

void OnlineAdapter::ApplyTrainMode() {
  candidate_->train(true);
  candidate_->confidence->eval();  // tau frozen, its BatchNorm statistics too
  if (!config_.freeze_bn) return;
  for (const auto& m : candidate_->modules(/*include_self=*/false)) {
    if (m->as<torch::nn::BatchNorm2d>() || m->as<torch::nn::BatchNorm3d>()) m->eval();
  }
}

void OnlineAdapter::AddWindow(const TrainingExample& window) {
  // The window was made on the caller's stream (CUDA); the worker reads it on its own.
  SynchronizeCurrentStream(device_);
  // Self-training targets: how much of the depth grid they cover.
  double coverage = NAN, plane_coverage = 0;
  if (window.depth_target.defined() && window.mask_target.defined()) {
    torch::NoGradGuard no_grad;
    coverage = window.mask_target.to(torch::kFloat).mean().item<double>();
    if (window.mask_target_plane.defined()) {
      plane_coverage = window.mask_target_plane.to(torch::kFloat).mean().item<double>();
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (std::isfinite(coverage)) {
    const auto n = static_cast<double>(++stats_.target_windows);
    stats_.target_coverage += (coverage - stats_.target_coverage) / n;
    stats_.target_plane_coverage += (plane_coverage - stats_.target_plane_coverage) / n;
  }
  ++windows_seen_;
  if (windows_seen_ % config_.holdout_every == 0) {
    holdout_.push_back(window);
    const int newest = config_.holdout_size - config_.holdout_old;
    while (static_cast<int>(holdout_.size()) > newest) {
      // Reservoir sampling: every window pushed out has the same chance of a place.
      ++holdout_evicted_;
      if (static_cast<int>(holdout_old_.size()) < config_.holdout_old) {
        holdout_old_.push_back(holdout_.front());
      } else if (config_.holdout_old > 0) {
        const int64_t slot = std::uniform_int_distribution<int64_t>(0, holdout_evicted_ - 1)(rng_);
        if (slot < config_.holdout_old) holdout_old_[slot] = holdout_.front();
      }
      holdout_.pop_front();
    }
  } else {
    replay_.push_back(window);
    while (static_cast<int>(replay_.size()) > config_.replay_size) replay_.pop_front();
  }
  cv_.notify_all();
}

void OnlineAdapter::AuditTarget(const TargetAudit& a) {
  if (a.target_pixels <= 0 || a.served_pixels <= 0) return;
  std::lock_guard<std::mutex> lock(mutex_);
  TargetAudit& s = target_sums_;
  s.target_sum += a.target_sum;
  s.target_pixels += a.target_pixels;
  s.served_sum += a.served_sum;
  s.served_pixels += a.served_pixels;
  stats_.target_audited_pixels = s.target_pixels;
  stats_.target_abs_rel = s.target_sum / static_cast<double>(s.target_pixels);
  stats_.target_served_abs_rel = s.served_sum / static_cast<double>(s.served_pixels);
  if (a.plane_pixels > 0) {
    s.plane_sum += a.plane_sum;
    s.plane_served_sum += a.plane_served_sum;
    s.plane_pixels += a.plane_pixels;
    stats_.target_plane_audited_pixels = s.plane_pixels;
    stats_.target_plane_abs_rel = s.plane_sum / static_cast<double>(s.plane_pixels);
    stats_.target_plane_served_abs_rel = s.plane_served_sum / static_cast<double>(s.plane_pixels);
  }
}

void OnlineAdapter::PrepareRehearsal(int width, int height) {
  if (!rehearsal_.empty()) return;
  SyntheticSequenceRequest request;
  request.domain = config_.rehearsal_domain;
  request.seed = config_.seed;
  request.num_views = config_.rehearsal_windows + 2;
  request.width = width;
  request.height = height;
  request.frame_stride = 6;
  request.supersampling = 1;
  const SyntheticSequence seq = BuildSyntheticSequence(request);
  SceneRendererConfig rc;
  rc.num_threads = std::max(1, config_.threads);
  const SceneRenderer renderer(seq.scene, rc);
  std::vector<RenderedView> views;
  for (size_t i = 0; i < seq.T_world_cam.size(); ++i) {
    views.push_back(renderer.Render(seq.camera, seq.T_world_cam[i], seq.render_options[i]));
  }
  const MvsNetConfig& net = info_.config;
  for (size_t i = 1; i + 1 < views.size(); ++i) {
    MultiViewSample s;
    s.scene = "rehearsal";
    s.name = "rehearsal " + seq.name + " view " + std::to_string(i);
    for (size_t j : {i, i - 1, i + 1}) {
      ViewData v;
      v.id = static_cast<int>(j);
      v.image = views[j].image;
      v.camera = seq.camera;
      v.T_world_cam = seq.T_world_cam[j];
      s.views.push_back(v);
    }
    s.depth_gt = views[i].depth;
    s.mask_gt = views[i].depth > 0;
    double lo = net.depth_min, hi = net.depth_max;
    if (net.per_sample_range) {  // as the weights were trained: the sample's own range
      double mn = 0, mx = 0;
      cv::minMaxLoc(views[i].depth, nullptr, &mx);
      cv::Mat masked = views[i].depth.clone();
      masked.setTo(mx, views[i].depth <= 0);
      cv::minMaxLoc(masked, &mn, nullptr);
      if (mn > 0 && mx > mn) {
        lo = std::max(net.depth_min, 0.9 * mn);
        hi = std::min(net.depth_max, 1.1 * mx);
      }
    }
    s.depth_hypotheses = SampleDepthHypotheses(lo, hi, net.num_depths, net.depth_sampling);
    s.depth_min = s.depth_hypotheses.front();
    s.depth_max = s.depth_hypotheses.back();
    TrainingExample ex;
    ex.name = s.name;
    ex.input = SampleToInput(s, -1, device_);
    const int64_t h = height / 4, w = width / 4;
    auto [depth, mask] = GroundTruthOnDepthGrid(s, h, w, device_);
    auto [depth_fine, mask_fine] = GroundTruthOnDepthGrid(s, 2 * h, 2 * w, device_);
    ex.depth_gt = depth;
    ex.mask_gt = mask > 0.5;
    ex.depth_gt_fine = depth_fine;
    ex.mask_gt_fine = mask_fine > 0.5;
    rehearsal_.push_back(ex);
  }
}

std::vector<TrainingExample> OnlineAdapter::HoldoutWindowsLocked() const {
  std::vector<TrainingExample> windows(holdout_old_.begin(), holdout_old_.end());
  windows.insert(windows.end(), holdout_.begin(), holdout_.end());
  return windows;
}

double OnlineAdapter::ApplyAnchor() {
  torch::NoGradGuard no_grad;
  // The distance is summed on the device and read once: a step pays one synchronisation for
  // it, not one per tensor.
  torch::Tensor moved = torch::zeros({}, torch::kDouble);
  double start = 0;
  for (size_t i = 0; i < trained_params_.size(); ++i) {
    torch::Tensor& p = trained_params_[i];
    if (config_.max_drift > 0) {
      const torch::Tensor d = p - anchor_[i];
      const double norm = d.norm().item<double>();
      const double bound = config_.max_drift * anchor_norms_[i];
      if (norm > bound) p.copy_(anchor_[i] + d * (bound / norm));
    }
    moved = moved.to(p.device()) + (p - anchor_[i]).pow(2).sum().to(torch::kDouble);
    start += anchor_norms_[i] * anchor_norms_[i];
  }
  return std::sqrt(moved.item<double>() / std::max(start, 1e-30));
}

void OnlineAdapter::Start() {
  if (worker_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = false;
  }
  worker_ = std::thread([this] { WorkerLoop(); });
}

void OnlineAdapter::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void OnlineAdapter::WorkerLoop() {
  // Per-thread with OpenMP: this worker's thread count does not change inference's.
  at::set_num_threads(config_.threads > 0 ? config_.threads
                                          : static_cast<int>(std::thread::hardware_concurrency()));
  const WorkerStream stream(device_);  // CUDA: steps on a stream of their own
  const std::string nice_error = NiceCallingThread(config_.nice);
  if (!nice_error.empty()) {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.last_event = "adaptation_nice " + std::to_string(config_.nice) + " not applied (" +
                        nice_error + "); the worker runs at normal priority";
  }
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      const bool continuous = config_.budget == "continuous";
      cv_.wait(lock, [&] {
        return stop_ || ((continuous || pending_ > 0) && enabled_ && !replay_.empty());
      });
      if (stop_) return;
      // A continuous budget with a rate limit: the next step no earlier than 1 / rate after
      // the last one began (a stop or a pause ends the wait).
      if (continuous && config_.max_steps_per_second > 0 && last_step_start_ > 0) {
        const double due = last_step_start_ + 1.0 / config_.max_steps_per_second;
        const double wait_s = due - NowSeconds();
        if (wait_s > 0) {
          cv_.wait_for(lock, std::chrono::duration<double>(wait_s),
                       [&] { return stop_ || !enabled_; });
          continue;  // re-check everything, then step
        }
      }
      last_step_start_ = NowSeconds();
      busy_ = true;
    }
    try {
      StepOnce();
    } catch (const std::exception& e) {
      // Anything else (out of memory, a bad window) must not kill the worker: note it, go on.
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.last_event = std::string("step failed: ") + e.what();
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (pending_ > 0) --pending_;
      busy_ = false;
    }
    cv_.notify_all();
  }
}

void OnlineAdapter::Grant(int steps, bool block) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!enabled_ || config_.budget == "continuous") return;
  for (int i = 0; i < steps; ++i) {
    if (pending_ >= config_.max_pending_steps) {
      if (!block) {
        ++stats_.dropped_steps;
        continue;
      }
      cv_.wait(lock, [&] {
        return stop_ || !enabled_ || !worker_.joinable() || pending_ < config_.max_pending_steps;
      });
      if (stop_ || !enabled_ || !worker_.joinable()) return;
    }
    ++pending_;
    cv_.notify_all();
  }
}

void OnlineAdapter::WaitIdle() {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [&] {
    return stop_ || !worker_.joinable() || !enabled_ ||
           (!busy_ && (pending_ == 0 || replay_.empty()));
  });
}

bool OnlineAdapter::DrawStepWindows(std::vector<TrainingExample>* batch) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!enabled_ || replay_.empty()) return false;
  const size_t n = replay_.size();
  if (config_.step_windows <= 1) {
    batch->push_back(replay_[std::uniform_int_distribution<size_t>(0, n - 1)(rng_)]);
  } else {
    // The newest window, then others drawn without repetition from the rest of the buffer.
    batch->push_back(replay_.back());
    std::vector<size_t> rest(n - 1);
    for (size_t i = 0; i + 1 < n; ++i) rest[i] = i;
    const size_t extra = std::min(rest.size(), static_cast<size_t>(config_.step_windows - 1));
    for (size_t i = 0; i < extra; ++i) {
      std::swap(rest[i], rest[std::uniform_int_distribution<size_t>(i, rest.size() - 1)(rng_)]);
      batch->push_back(replay_[rest[i]]);
    }
  }
  stats_.state = "running";
  stats_.window_width = static_cast<int>(batch->front().input.images.size(-1));
  stats_.window_height = static_cast<int>(batch->front().input.images.size(-2));
  return true;
}

void OnlineAdapter::WindowGradients(const std::vector<TrainingExample>& batch,
                                    std::vector<LossTerms>* window_terms, StepRecord* r) {
  // L_self averaged over the step's windows: one backward pass per window (they may differ
  // in their number of views), the gradients accumulate.
  const double share = 1.0 / static_cast<double>(batch.size());
  r->loss = 0;
  for (const TrainingExample& w : batch) {
    if (config_.oracle) {  // measurements only: the window's ground truth as the label
      if (!w.depth_gt.defined()) continue;
      LossTerms t;
      t.total = SupervisedObjective(*candidate_, w, nullptr, /*relative=*/true);
      r->loss += share * t.total.item<double>();
      (t.total * share).backward();
      t.total = t.total.detach();
      window_terms->push_back(t);
      continue;
    }
    // Targets alone (self_weight 0): a window without them has nothing to learn from, and a
    // zero gradient would still let Adam's momentum move the weights.
    const bool targets_only = config_.self_weight <= 0;
    if (targets_only && !w.depth_target.defined()) continue;
    MvsOutput out;
    window_terms->push_back(SelfSupervisedObjective(*candidate_, w, config_.loss, &out));
    torch::Tensor total = window_terms->back().total * config_.self_weight;
    if (config_.selftrain_weight > 0) {
      const torch::Tensor target_loss = TargetLoss(out, w);
      if (target_loss.defined()) {
        total = total + config_.selftrain_weight * target_loss;
        r->selftrain_loss = target_loss.item<double>();
      } else if (targets_only) {
        window_terms->pop_back();
        continue;
      }
    }
    if (config_.keep_weight > 0) {
      const torch::Tensor keep = KeepLoss(out, w, *initial_model_);
      if (keep.defined()) total = total + config_.keep_weight * keep;
    }
    const double l = total.item<double>();
    r->loss += share * l;
    if (!std::isfinite(l)) break;
    (total * share).backward();
    window_terms->back().total = total.detach();
  }
}

double OnlineAdapter::RehearsalGradient(const TrainingExample& window) {
  PrepareRehearsal(static_cast<int>(window.input.images.size(-1)),
                   static_cast<int>(window.input.images.size(-2)));
  const TrainingExample& r = rehearsal_[rehearsal_next_++ % rehearsal_.size()];
  const torch::Tensor sup =
      SupervisedObjective(*candidate_, r, nullptr, /*relative=*/true) * config_.rehearsal_weight;
  sup.backward();
  return sup.item<double>();
}

std::string OnlineAdapter::UpdateCandidate(double loss, double running, int64_t steps,
                                           double* drift) {
  if (!std::isfinite(loss)) return "non-finite L_self";
  if (steps >= config_.divergence_warmup && running > 0 &&
      loss > config_.divergence_factor * running) {
    return "L_self " + std::to_string(loss) + " is above " +
           std::to_string(config_.divergence_factor) + " x its running mean " +
           std::to_string(running);
  }
  if (config_.anchor_weight > 0) {
    // L2-SP: the gradient of anchor_weight / 2 x |theta - theta_0|^2.
    torch::NoGradGuard no_grad;
    for (size_t i = 0; i < trained_params_.size(); ++i) {
      torch::Tensor& p = trained_params_[i];
      if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
      p.mutable_grad().add_(p.detach() - anchor_[i], config_.anchor_weight);
    }
  }
  const double norm = torch::nn::utils::clip_grad_norm_(
      trained_params_, config_.grad_clip > 0 ? config_.grad_clip : INFINITY);
  if (!std::isfinite(norm)) return "non-finite gradient";
  optimizer_->step();
  *drift = ApplyAnchor();
  return "";
}

bool OnlineAdapter::RecordStep(const std::string& window, const StepRecord& r, double ms) {
  std::lock_guard<std::mutex> lock(mutex_);
  stats_.last_step_ms = ms;
  if (!r.diverged.empty()) {
    ++stats_.rollbacks;
    stats_.state = "rolled-back";
    stats_.last_event = window + ": " + r.diverged + "; rolled back to the last good weights";
    stats_.loss = r.loss;
    return false;
  }
  ++stats_.steps;
  stats_.mean_step_ms += (ms - stats_.mean_step_ms) / static_cast<double>(stats_.steps);
  stats_.loss = r.loss;
  stats_.loss_running = stats_.steps == 1 ? r.loss
                                          : config_.loss_running_decay * stats_.loss_running +
                                                (1 - config_.loss_running_decay) * r.loss;
  stats_.last_terms = r.terms;
  stats_.last_terms.total = torch::Tensor();
  stats_.drift = r.drift;
  if (std::isfinite(r.selftrain_loss)) stats_.selftrain_loss = r.selftrain_loss;
  if (std::isfinite(r.rehearsal_loss)) {
    stats_.rehearsal_loss = r.rehearsal_loss;
    ++stats_.rehearsal_steps;
  }
  return ++steps_since_check_ >= config_.validate_every;
}

bool OnlineAdapter::StepOnce() {
  std::vector<TrainingExample> batch;  // views of the buffer's tensors (shared, not copied)
  if (!DrawStepWindows(&batch)) return false;
  const TrainingExample& ex = batch.front();
  std::lock_guard<std::mutex> model_lock(model_mutex_);
  const double t0 = NowSeconds();
  double running;
  int64_t steps;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    running = stats_.loss_running;
    steps = stats_.steps;
  }
  StepRecord r;
  try {
    ApplyTrainMode();
    optimizer_->zero_grad();
    std::vector<LossTerms> window_terms;
    WindowGradients(batch, &window_terms, &r);
    // Nothing to learn from: the oracle without ground truth, targets alone without targets.
    if (window_terms.empty()) return false;
    // Rehearsal: a rendered window's supervised loss beside every rehearsal_every-th step.
    if (std::isfinite(r.loss) && config_.rehearsal_every > 0 &&
        (steps + 1) % config_.rehearsal_every == 0) {
      r.rehearsal_loss = RehearsalGradient(ex);
    }
    r.terms = MeanTerms(window_terms, r.loss);
    r.diverged = UpdateCandidate(r.loss, running, steps, &r.drift);
  } catch (const NonFiniteLossError& e) {
    r.diverged = e.what();
  }
  const double ms = (NowSeconds() - t0) * 1000.0;
  const bool check_due = RecordStep(ex.name, r, ms);
  if (!r.diverged.empty()) {
    optimizer_->zero_grad();
    RestartCandidate();
  } else if (check_due) {
    CheckModelLocked();
  }
  MaybeSnapshot();
  return true;
}

std::vector<GuardDecision> OnlineAdapter::guard_decisions() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return decisions_;
}

void OnlineAdapter::SkipWindow(const std::string& why) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.skipped_windows;
  stats_.last_event = why;
}

void OnlineAdapter::Publish() {
  LoadWeights(*CaptureWeights(*candidate_, 0), *serving_model_);
  serving_is_initial_ = false;
  PublishServing();
}

void OnlineAdapter::PublishServing() {
  std::shared_ptr<const WeightSet> published;
  PublishCallback cb;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    published = CaptureWeights(*serving_model_, ++version_);
    serving_ = published;
    stats_.weights_version = version_;
    cb = publish_;
  }
  // CUDA: the copies are complete before inference reads them on its stream.
  SynchronizeCurrentStream(device_);
  if (cb) cb(published);
}

void OnlineAdapter::MaybeSnapshot() {
  if (config_.snapshot_every_s <= 0 || config_.snapshot_path.empty()) return;
  const double now = NowSeconds();
  if (last_snapshot_time_ == 0) last_snapshot_time_ = now;
  if (now - last_snapshot_time_ < config_.snapshot_every_s) return;
  last_snapshot_time_ = now;
  try {
    CheckpointInfo info = info_;
    info.description = "online adaptation snapshot (" + info_.description + ")";
    SaveCheckpoint(config_.snapshot_path, *serving_model_, info);
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.snapshots_written;
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.last_event = std::string("snapshot failed: ") + e.what();
  }
}

std::shared_ptr<const WeightSet> OnlineAdapter::serving() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return serving_;
}

void OnlineAdapter::SetPublishCallback(PublishCallback cb) {
  std::lock_guard<std::mutex> lock(mutex_);
  publish_ = std::move(cb);
}

void OnlineAdapter::SetEnabled(bool enabled) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    enabled_ = enabled;
    if (!enabled) {
      pending_ = 0;
      paused_ = true;
    }
    stats_.state = enabled ? "idle" : "paused";
  }
  cv_.notify_all();
}

bool OnlineAdapter::enabled() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return enabled_;
}

void OnlineAdapter::Reset() {
  std::lock_guard<std::mutex> model_lock(model_mutex_);
  LoadWeights(*initial_, *serving_model_);
  serving_is_initial_ = true;
  RestartCandidate();
  std::shared_ptr<const WeightSet> published;
  PublishCallback cb;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    replay_.clear();
    holdout_.clear();
    holdout_old_.clear();
    holdout_evicted_ = 0;
    target_sums_ = TargetAudit{};
    pending_ = 0;
    windows_seen_ = 0;
    steps_since_check_ = 0;
    consecutive_rejections_ = 0;
    const std::string state = enabled_ ? "idle" : paused_ ? "paused" : "disabled";
    stats_ = AdaptationStats();
    decisions_.clear();
    stats_.state = state;
    stats_.lr = ReportedRate();
    published = CaptureWeights(*serving_model_, ++version_);
    serving_ = published;
    stats_.weights_version = version_;
    stats_.last_event = "reset to the initial weights";
    cb = publish_;
  }
  cv_.notify_all();
  if (cb) cb(published);
}

void OnlineAdapter::SaveWeights(const std::string& path, const std::string& description) const {
  // From the published weight set, not the serving model: a save (~save_weights, the end of
  // an interrupted replay) never waits for an adaptation step in progress, which holds
  // model_mutex_ for seconds on a CPU.
  CheckpointInfo info = info_;
  info.description =
      description.empty() ? "adapted online from: " + info_.description : description;
  std::shared_ptr<const WeightSet> serving;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    info.step = stats_.steps;
    serving = serving_;
  }
  AdaptiveMvsNet copy(info_.config);
  LoadWeights(*serving, *copy);
  SaveCheckpoint(path, *copy, info);
}

std::vector<std::string> OnlineAdapter::holdout_names() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> names;
  for (const TrainingExample& w : HoldoutWindowsLocked()) names.push_back(w.name);
  return names;
}

AdaptationStats OnlineAdapter::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  AdaptationStats s = stats_;
  s.pending_steps = pending_;
  s.replay_size = static_cast<int>(replay_.size());
  s.holdout_windows = static_cast<int>(holdout_.size() + holdout_old_.size());
  // "disabled": off from the start (config); "paused": switched off while running.
  if (!enabled_) s.state = paused_ ? "paused" : "disabled";
  return s;
}

}  // namespace adaptive_mvs
