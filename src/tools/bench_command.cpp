// `amvs bench`: latency, throughput, peak memory and achieved GFLOP/s of the network, forward
// only and forward + backward of L_self (one online adaptation step), for the sizes given.
#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/cuda.h>
#include <torch/nn/module.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <tuple>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/flops.h"
#include "adaptive_mvs/model/fused_mvs_net.h"
#include "commands.h"
#include "runtime_options.h"

namespace adaptive_mvs::tools {
namespace {

struct BenchConfig {
  int64_t width, height, depths, sources;
  std::string Name() const {
    return std::to_string(width) + "x" + std::to_string(height) + "/D=" + std::to_string(depths) +
           "/N=" + std::to_string(sources);
  }
};

struct BenchOptions {
  RuntimeOptions runtime;
  std::vector<std::string> configs = {"160x128x48x2", "320x256x64x4", "640x512x256x4"};
  std::string checkpoint;
  int repeats = 5;
  int warmup = 1;
  bool backward = true;
  bool fast_only = false;  // the fast path alone (scaling tables): no reference, no variants
  std::string json;
  std::string trace;  // a Chrome trace of one adaptation step per configuration
};

BenchConfig ParseConfig(const std::string& s) {
  static const std::regex re(R"((\d+)x(\d+)x(\d+)x(\d+))");
  std::smatch m;
  if (!std::regex_match(s, m, re)) {
    throw InputError("--config",
                     "'" + s + "' is not WIDTHxHEIGHTxDEPTHSxSOURCES (e.g. 320x256x64x4)");
  }
  for (int i = 1; i <= 4; ++i) {
    if (m[i].length() > 9) {
      throw InputError("--config", "'" + s + "': " + m[i].str() + " is out of range");
    }
  }
  BenchConfig c{std::stol(m[1]), std::stol(m[2]), std::stol(m[3]), std::stol(m[4])};
  if (c.width % 32 || c.height % 32 || c.depths % 8 || c.depths == 0 || c.sources < 1) {
    throw InputError("--config", "'" + s +
                                     "': width and height must be multiples of 32, D a "
                                     "multiple of 8, and at least one source");
  }
  return c;
}

// A plausible input: sources translated sideways, random texture, depth 0.5..10 m.
MvsInput MakeInput(const BenchConfig& c, const torch::Device& device) {
  const PinholeCamera cam(0.8 * c.width, 0.8 * c.width, (c.width - 1) / 2.0, (c.height - 1) / 2.0,
                          static_cast<int>(c.width), static_cast<int>(c.height));
  std::vector<torch::Tensor> Ks, Ts;
  for (int64_t v = 0; v <= c.sources; ++v) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.1 * v, 0.02 * v, 0.0);
    Ks.push_back(IntrinsicsTensor(cam, torch::kFloat).squeeze(0));
    Ts.push_back(PoseTensor(T, torch::kFloat).squeeze(0));
  }
  MvsInput in;
  in.images = torch::rand({1, c.sources + 1, 3, c.height, c.width}).to(device);
  in.intrinsics = torch::stack(Ks).unsqueeze(0).to(device);
  in.T_world_cam = torch::stack(Ts).unsqueeze(0).to(device);
  in.depth_values = torch::linspace(0.5, 10.0, c.depths).unsqueeze(0).to(device);
  return in;
}

double in_range(const MvsInput& in) {
  return (in.depth_values.max() - in.depth_values.min()).item<double>();
}

void Synchronize(const torch::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize();
}

// The BLAS library this process loaded (Debian: the libblas.so.3 alternative, the reference
// implementation unless OpenBLAS is installed; LD_LIBRARY_PATH can pick another).
std::string LoadedBlas() {
  std::ifstream maps("/proc/self/maps");
  std::string line, openblas;
  while (std::getline(maps, line)) {
    const size_t slash = line.find('/');
    if (slash == std::string::npos) continue;
    const std::string path = line.substr(slash);
    std::error_code ec;
    const std::string real = std::filesystem::canonical(path, ec).string();
    // libblas.so.3 is what LibTorch links; an OpenBLAS LAPACK may be loaded beside it.
    if (path.find("libblas.so") != std::string::npos) return ec ? path : real;
    if (openblas.empty() && path.find("libopenblas") != std::string::npos) {
      openblas = ec ? path : real;
    }
  }
  return openblas.empty() ? "none loaded" : openblas;
}

const char* const kRegularizationLayerNames[] = {"conv0",   "conv1",    "conv2", "conv3",
                                                 "conv4",   "conv5",    "conv6", "conv7^T",
                                                 "conv9^T", "conv11^T", "prob"};

// Multiply-adds x 2 of each 3D layer at the 1/4-resolution volume of `c`, counting a
// transposed convolution's real taps only (27 per input voxel and channel pair).
std::vector<double> RegularizationLayerFlops(const FusedMvsNet& net, const BenchConfig& c) {
  std::vector<double> flops;
  double voxels = static_cast<double>(c.depths) * (c.height / 4) * (c.width / 4);
  for (const FoldedConv& l : net.regularization_layers()) {
    const double taps = static_cast<double>(l.weight.size(2) * l.weight.size(3) * l.weight.size(4));
    const double in_c = static_cast<double>(l.weight.size(l.transposed ? 0 : 1));
    const double out_c = static_cast<double>(l.weight.size(l.transposed ? 1 : 0));
    if (l.transposed) {
      flops.push_back(2 * voxels * taps * in_c * out_c);  // over input voxels
      voxels *= 8;
    } else {
      if (l.stride == 2) voxels /= 8;
      flops.push_back(2 * voxels * taps * in_c * out_c);
    }
  }
  return flops;
}

// Multiply-adds x 2 of the half-resolution refinement (model/refine_net.h): four 3x3
// convolutions, 21 -> 32 -> 32 -> 32 -> 1 channels, at every pixel of the stride-2 grid.
double RefinementFlops(const BenchConfig& c) {
  const double per_pixel =
      2.0 * 9.0 *
      (RefineNetImpl::kInputChannels * RefineNetImpl::kHidden +
       2.0 * RefineNetImpl::kHidden * RefineNetImpl::kHidden + RefineNetImpl::kHidden);
  return per_pixel * static_cast<double>(c.width / 2) * static_cast<double>(c.height / 2);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// Two functions timed in alternation (A, B, A, B, ...), so that a machine whose load changes
// during the run slows both alike: the medians of each.
template <typename F, typename G>
std::pair<double, double> TimePair(int warmup, int repeats, const torch::Device& device, F&& a,
                                   G&& b) {
  for (int i = 0; i < warmup; ++i) {
    a();
    b();
  }
  Synchronize(device);
  std::vector<double> ta, tb;
  for (int i = 0; i < repeats; ++i) {
    for (int k = 0; k < 2; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      k == 0 ? a() : b();
      Synchronize(device);
      (k == 0 ? ta : tb)
          .push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  return {Median(ta), Median(tb)};
}

template <typename F>
std::vector<double> Time(int warmup, int repeats, const torch::Device& device, F&& f) {
  for (int i = 0; i < warmup; ++i) f();
  Synchronize(device);
  std::vector<double> seconds;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    Synchronize(device);
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return seconds;
}

// The forward-pass figures of one configuration: the reference path, the fast path (profile,
// per-layer seconds, each technique turned off in turn) and the refinement's cost.
struct InferenceFigures {
  std::vector<double> forward_s;  // the reference path's runs (none with --fast-only)
  double forward_median = 0, forward_peak_mib = 0, rss_before_mib = 0;
  double fast_median = 0, max_diff = 0;
  // The fast path with the reference cost volume (BatchNorm folded alone) and its warping.
  double folded_only_median = 0, folded_only_volume_s = 0;
  FusedMvsNetProfile profile;  // averaged over the repeats
  std::vector<double> layer_flops;
  std::map<std::string, double> without_option;  // fast path median with one option off
  double coarse_only_median = 0, refine_median = 0, refine_stage_s = 0, refine_max_diff = 0;
};

InferenceFigures BenchInference(const BenchOptions& o, const BenchConfig& c, AdaptiveMvsNet& model,
                                AdaptiveMvsNet& refined, const MvsInput& input,
                                const torch::Device& device) {
  InferenceFigures f;
  model->eval();
  ResetPeakRss();
  f.rss_before_mib = PeakRssMiB();
  if (!o.fast_only) {
    f.forward_s = Time(o.warmup, o.repeats, device, [&] {
      c10::InferenceMode guard;
      (void)model->forward(input);
    });
  }
  f.forward_peak_mib = PeakRssMiB();
  f.forward_median = Median(f.forward_s);
  if (o.runtime.half) return f;  // the fast path is CPU fp32 / CUDA fp32 only
  if (!o.fast_only) {
    FusedMvsNetVariant unfused;
    unfused.fused_cost_volume = false;
    const FusedMvsNet folded_only(*model, unfused);
    FusedMvsNetProfile profile;
    f.folded_only_median =
        Median(Time(o.warmup, o.repeats, device, [&] { (void)folded_only.forward(input); }));
    (void)folded_only.forward(input, &profile);
    f.folded_only_volume_s = profile.cost_volume_s - profile.features_s;
  }
  const FusedMvsNet fast_net(*model);
  f.fast_median = Median(Time(o.warmup, o.repeats, device, [&] { (void)fast_net.forward(input); }));
  // The profile: per-stage and per-layer seconds, averaged over `repeats` passes.
  FusedMvsNetProfile& profile = f.profile;
  for (int i = 0; i < o.repeats; ++i) {
    FusedMvsNetProfile p;
    (void)fast_net.forward(input, &p);
    profile.cost_volume_s += p.cost_volume_s / o.repeats;
    profile.features_s += p.features_s / o.repeats;
    profile.regularization_s += p.regularization_s / o.repeats;
    profile.regression_s += p.regression_s / o.repeats;
    profile.refinement_s += p.refinement_s / o.repeats;
    profile.regularization_layer_s.resize(p.regularization_layer_s.size(), 0.0);
    for (size_t l = 0; l < p.regularization_layer_s.size(); ++l) {
      profile.regularization_layer_s[l] += p.regularization_layer_s[l] / o.repeats;
    }
  }
  f.layer_flops = RegularizationLayerFlops(fast_net, c);
  if (!o.fast_only) {
    // What each technique of the fast path gives: the fast path with one of them off.
    for (const char* option : {"depth_chunk", "onednn_3d", "split_transposed"}) {
      FusedMvsNetVariant without;
      if (std::string(option) == "depth_chunk") without.depth_chunk = 0;
      if (std::string(option) == "onednn_3d") without.onednn_3d = false;
      if (std::string(option) == "split_transposed") without.split_transposed = false;
      const FusedMvsNet variant(*model, without);
      f.without_option[option] =
          Median(Time(o.warmup, o.repeats, device, [&] { (void)variant.forward(input); }));
    }
    f.without_option["fused_cost_volume"] = f.folded_only_median;
    c10::InferenceMode guard;
    const torch::Tensor ref_depth = model->forward(input).finest_depth();
    const torch::Tensor fast_depth = fast_net.forward(input).finest_depth();
    f.max_diff = (fast_depth - ref_depth).abs().max().item<double>() / in_range(input);
  }
  // The half-resolution refinement: the fast path of the same weights without and with it.
  FusedMvsNetVariant coarse_only;
  coarse_only.refine = false;
  const FusedMvsNet without_refine(*refined, coarse_only), with_refine(*refined);
  std::tie(f.coarse_only_median, f.refine_median) = TimePair(
      o.warmup, o.repeats, device, [&] { (void)without_refine.forward(input); },
      [&] { (void)with_refine.forward(input); });
  FusedMvsNetProfile p;
  const MvsOutput fast_refined = with_refine.forward(input, &p);
  f.refine_stage_s = p.refinement_s;
  if (!o.fast_only) {
    c10::InferenceMode guard;
    const torch::Tensor ref_refined = refined->forward(input).depth_refined;
    f.refine_max_diff =
        (fast_refined.depth_refined - ref_refined).abs().max().item<double>() / in_range(input);
  }
  return f;
}

// One adaptation step (forward + backward of L_self) with this project's training kernels,
// then, for the comparison, with the reference cost volume and with LibTorch's kernels too.
struct AdaptationFigures {
  std::vector<double> step_s;
  double median = 0, peak_mib = 0;
  double reference_volume_median = 0, libtorch_median = 0;  // 0: not measured
};

AdaptationFigures BenchAdaptation(const BenchOptions& o, const BenchConfig& c,
                                  AdaptiveMvsNet& model, const MvsInput& input,
                                  const torch::Device& device) {
  AdaptationFigures f;
  model->train();
  ResetPeakRss();
  ForwardOptions options;
  options.synthesize_views = true;
  const auto step = [&] {
    model->zero_grad();
    const MvsOutput out = model->forward(input, options);
    SelfSupervisedLoss(out).total.backward();
  };
  f.step_s = Time(o.warmup, o.repeats, device, step);
  f.median = Median(f.step_s);
  f.peak_mib = PeakRssMiB();
  if (!o.trace.empty()) {
    // One more step under LibTorch's profiler: every operator, forward and backward.
    std::string file = o.trace;
    if (o.configs.size() > 1) {
      std::string name = c.Name();
      for (char& ch : name) ch = ch == '/' || ch == '=' ? '_' : ch;
      file += "." + name + ".json";
    }
    std::error_code ec;
    std::filesystem::remove(file, ec);  // an earlier trace must not pass for this one
    {
      torch::autograd::profiler::RecordProfile profile(file);
      step();
    }
    // The profiler writes when it ends and says nothing when it cannot (a read-only folder).
    if (!std::filesystem::is_regular_file(file, ec) || std::filesystem::file_size(file, ec) == 0) {
      throw InputError("--trace", "could not write the trace to '" + file +
                                      "' (is its folder writable?); nothing was written");
    }
    std::printf(
        "%-22s trace of one adaptation step: %s (scripts/trace_summary.py sums it "
        "by operator)\n",
        "", file.c_str());
  }
  if (!o.fast_only && device.is_cpu() && !o.runtime.half) {
    // Without the fused cost volume's own backward (autograd through grid_sampler and the
    // reference volume), then also with LibTorch's own choice of 3D convolution kernels:
    // the baseline.
    options.training_kernels.fused_cost_volume = false;
    f.reference_volume_median = Median(Time(o.warmup, o.repeats, device, step));
    options.training_kernels.onednn_3d = false;
    f.libtorch_median = Median(Time(o.warmup, o.repeats, device, step));
  }
  return f;
}

nlohmann::json FiguresJson(const BenchConfig& c, const MvsNetFlops& flops,
                           const InferenceFigures& i, const AdaptationFigures* a,
                           const std::string& blas) {
  const double fwd = i.forward_median, fast = i.fast_median;
  nlohmann::json r = {{"config", c.Name()},
                      {"width", c.width},
                      {"height", c.height},
                      {"depths", c.depths},
                      {"sources", c.sources},
                      {"forward_seconds", i.forward_s},
                      {"forward_median_s", fwd},
                      {"views_per_s", fwd > 0 ? 1.0 / fwd : 0.0},
                      {"gflop", flops.total() / 1e9},
                      {"gflop_feature", flops.feature / 1e9},
                      {"gflop_cost_volume", flops.cost_volume / 1e9},
                      {"gflop_regularization", flops.regularization / 1e9},
                      {"gflops_per_s", fwd > 0 ? flops.total() / 1e9 / fwd : 0.0},
                      {"forward_peak_rss_mib", i.forward_peak_mib},
                      {"rss_before_mib", i.rss_before_mib},
                      {"fast_forward_median_s", fast},
                      {"fast_speedup", fast > 0 ? fwd / fast : 0.0},
                      {"fast_gflops_per_s", fast > 0 ? flops.total() / 1e9 / fast : 0.0},
                      {"fast_max_depth_difference_of_range", i.max_diff},
                      {"folded_only_forward_median_s", i.folded_only_median},
                      {"folded_only_warping_variance_s", i.folded_only_volume_s},
                      {"fast_profile_s",
                       {{"cost_volume", i.profile.cost_volume_s},
                        {"features", i.profile.features_s},
                        {"regularization", i.profile.regularization_s},
                        {"regression", i.profile.regression_s},
                        {"refinement", i.profile.refinement_s},
                        {"regularization_layers", i.profile.regularization_layer_s},
                        {"regularization_layer_gflop", i.layer_flops}}},
                      {"fast_without_option_median_s", i.without_option},
                      {"fast_coarse_only_median_s", i.coarse_only_median},
                      {"fast_refined_median_s", i.refine_median},
                      {"fast_refine_ratio",
                       i.coarse_only_median > 0 ? i.refine_median / i.coarse_only_median : 0.0},
                      {"fast_refine_stage_s", i.refine_stage_s},
                      {"gflop_refinement", RefinementFlops(c) / 1e9},
                      {"fast_refined_max_depth_difference_of_range", i.refine_max_diff},
                      {"blas", blas}};
  if (a) {
    r["adapt_step_seconds"] = a->step_s;
    r["adapt_step_median_s"] = a->median;
    r["adapt_peak_rss_mib"] = a->peak_mib;
    if (a->libtorch_median > 0) {
      r["adapt_step_reference_volume_median_s"] = a->reference_volume_median;
      r["adapt_step_libtorch_kernels_median_s"] = a->libtorch_median;
    }
  }
  return r;
}

// The table row of one configuration and its detail lines.
void PrintFigures(const BenchOptions& o, const BenchConfig& c, const MvsNetFlops& flops,
                  const InferenceFigures& i, const AdaptationFigures* a, bool has_refinement) {
  const double fwd = i.forward_median, fast = i.fast_median;
  // With --fast-only, the forward columns show the fast path.
  const double shown = o.fast_only ? fast : fwd;
  std::printf("%-22s %10.3f %9.2f %10.1f %9.1f %12.0f %10s %10s %9.3f %8.2f %10.2g\n",
              c.Name().c_str(), shown, shown > 0 ? 1.0 / shown : 0.0, flops.total() / 1e9,
              shown > 0 ? flops.total() / 1e9 / shown : 0.0, i.forward_peak_mib,
              a ? std::to_string(a->median).substr(0, 6).c_str() : "-",
              a ? std::to_string(static_cast<int>(a->peak_mib)).c_str() : "-", fast,
              fast > 0 ? fwd / fast : 0.0, i.max_diff);
  if (fast > 0) {
    const FusedMvsNetProfile& profile = i.profile;
    std::printf(
        "%-22s fast path profile: cost volume %.3f s (2D features %.3f s at %.1f GFLOP/s, "
        "warping + variance %.3f s), 3D regularisation %.3f s (%.1f GFLOP/s), depth "
        "regression %.3f s",
        "", profile.cost_volume_s, profile.features_s,
        flops.feature / 1e9 / std::max(profile.features_s, 1e-9),
        profile.cost_volume_s - profile.features_s, profile.regularization_s,
        flops.regularization / 1e9 / std::max(profile.regularization_s, 1e-9),
        profile.regression_s);
    if (!o.fast_only) {
      std::printf(
          "; BatchNorm folded alone (reference cost volume): %.3f s, its warping + "
          "variance %.3f s",
          i.folded_only_median, i.folded_only_volume_s);
    }
    std::printf("\n");
    std::string layers;
    for (size_t l = 0; l < profile.regularization_layer_s.size(); ++l) {
      char item[96];
      std::snprintf(item, sizeof(item), "%s%s %.3f s %.0f GF/s", l ? ", " : "",
                    kRegularizationLayerNames[std::min<size_t>(l, 10)],
                    profile.regularization_layer_s[l],
                    l < i.layer_flops.size()
                        ? i.layer_flops[l] / 1e9 / std::max(profile.regularization_layer_s[l], 1e-9)
                        : 0.0);
      layers += item;
    }
    std::printf("%-22s 3D layers: %s\n", "", layers.c_str());
    if (!o.fast_only) {
      const auto& w = i.without_option;
      std::printf(
          "%-22s fast path with one option off: depth slices %.3f s, oneDNN 3D "
          "convolutions %.3f s, split transposed %.3f s, fused cost volume %.3f s\n",
          "", w.at("depth_chunk"), w.at("onednn_3d"), w.at("split_transposed"),
          w.at("fused_cost_volume"));
    }
  }
  if (i.refine_median > 0) {
    std::printf(
        "%-22s half-resolution refinement: fast path %.3f s without, %.3f s with "
        "(x%.3f; the refinement stage %.3f s, %.2f GFLOP)%s",
        "", i.coarse_only_median, i.refine_median, i.refine_median / i.coarse_only_median,
        i.refine_stage_s, RefinementFlops(c) / 1e9,
        has_refinement ? "" : ", a fresh refinement on these weights");
    if (!o.fast_only) std::printf("; max dd/rng of the refined depth %.2g", i.refine_max_diff);
    std::printf("\n");
  }
  if (a && a->libtorch_median > 0) {
    std::printf(
        "%-22s adaptation step %.3f s with the fused cost volume's backward and oneDNN 3D "
        "kernels; %.3f s with the reference volume; %.3f s with that and LibTorch's "
        "kernels, the baseline (%.2fx)\n",
        "", a->median, a->reference_volume_median, a->libtorch_median,
        a->libtorch_median / a->median);
  }
  std::fflush(stdout);
}

void Run(BenchOptions& o) {
  if (o.repeats < 1 || o.warmup < 0)
    throw InputError("--repeats", "need >= 1 repeat, >= 0 warm-up");
  std::vector<BenchConfig> configs;
  for (const auto& s : o.configs) configs.push_back(ParseConfig(s));
  const torch::Device device = ApplyRuntimeOptions(o.runtime);
  for (const BenchConfig& c : configs) {  // refused with the figures before LibTorch fails
    if (!device.is_cpu()) break;
    const int w = static_cast<int>(std::min<int64_t>(c.width, 1 << 30));
    const int h = static_cast<int>(std::min<int64_t>(c.height, 1 << 30));
    const int d = static_cast<int>(std::min<int64_t>(c.depths, 1 << 30));
    const int n = static_cast<int>(std::min<int64_t>(c.sources, 1 << 30));
    const double bytes =
        o.backward ? TrainStepBytesEstimate(w, h, d, n, 1) : ForwardBytesEstimate(w, h, d);
    RequireMemory(
        bytes,
        std::string(o.backward ? "an adaptation step" : "a forward pass") + " at " + c.Name(),
        "--config", "give a smaller WIDTHxHEIGHTxDEPTHSxSOURCES");
  }
  AdaptiveMvsNet model =
      o.checkpoint.empty() ? AdaptiveMvsNet() : LoadCheckpoint(o.checkpoint, device);
  model->to(device);
  if (o.runtime.half) model->to(torch::kHalf);
  // The refinement's cost is timed in every run: weights without one get a fresh one here (its
  // zero-initialised last layer costs what a trained one does).
  AdaptiveMvsNet refined = model;
  if (!model->refine) {
    MvsNetConfig with_refine = model->config();
    with_refine.refine = true;
    refined = AdaptiveMvsNet(with_refine);
    LoadNamedTensors(NamedTensors(*model), *refined, "bench", {"refine."});
    refined->to(device);
    if (o.runtime.half) refined->to(torch::kHalf);
  }
  refined->eval();
  std::printf("amvs bench: device %s%s, %d thread(s), %d repeat(s) after %d warm-up, %s weights\n",
              device.str().c_str(), o.runtime.half ? " fp16" : " fp32", at::get_num_threads(),
              o.repeats, o.warmup, o.checkpoint.empty() ? "random" : o.checkpoint.c_str());
  const std::string blas = LoadedBlas();
  std::printf("BLAS: %s\n", blas.c_str());
  std::printf("%-22s %10s %9s %10s %9s %12s %10s %10s %9s %8s %10s\n", "config", "fwd s", "views/s",
              "GFLOP", "GFLOP/s", "fwd peak MiB", "adapt s", "adapt MiB", "fast s", "speed-up",
              "max dd/rng");
  nlohmann::json results = nlohmann::json::array();
  for (const BenchConfig& c : configs) {
    MvsInput input = MakeInput(c, device);
    if (o.runtime.half) input.images = input.images.to(torch::kHalf);
    const MvsNetFlops flops = CountMvsNetFlops(c.width, c.height, c.depths, c.sources);
    const InferenceFigures inference = BenchInference(o, c, model, refined, input, device);
    AdaptationFigures adaptation;
    if (o.backward) adaptation = BenchAdaptation(o, c, model, input, device);
    const AdaptationFigures* a = o.backward ? &adaptation : nullptr;
    PrintFigures(o, c, flops, inference, a, static_cast<bool>(model->refine));
    results.push_back(FiguresJson(c, flops, inference, a, blas));
  }
  std::printf(
      "peak MiB: resident set of the whole process (CPU); GFLOP counts the forward pass; "
      "fast = the fast path (model/fused_mvs_net.h), speed-up = fwd s / fast s, max "
      "dd/rng = largest |depth difference| between the paths / depth range; "
      "refinement: the fast path of the same weights without and with the "
      "half-resolution refinement, timed alternately%s\n",
      o.fast_only ? "; --fast-only: fwd s, views/s and GFLOP/s are the fast path's, "
                    "no reference run"
                  : "");
  if (!o.json.empty()) {
    nlohmann::json doc = {{"device", device.str()},
                          {"threads", at::get_num_threads()},
                          {"repeats", o.repeats},
                          {"warmup", o.warmup},
                          {"results", results}};
    WriteFileAtomically(
        o.json, [&](std::ostream& out) { out << doc.dump(2) << "\n"; }, false);
    std::printf("wrote %s\n", o.json.c_str());
  }
}

void AddBenchCommand(CLI::App& parent) {
  auto opts = std::make_shared<BenchOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "bench", "Measure network latency, memory and GFLOP/s (forward and adaptation step)");
  cmd->footer(
      "Configurations are WIDTHxHEIGHTxDEPTHSxSOURCES; the defaults are 160x128x48x2, "
      "320x256x64x4 and the paper's 640x512x256x4. Timings are medians of --repeats "
      "runs after --warmup runs.");
  AddRuntimeOptions(cmd, opts->runtime);
  cmd->add_option("--config", opts->configs, "Sizes to measure")->capture_default_str();
  cmd->add_option("-c,--checkpoint", opts->checkpoint, "Weights (default: random)");
  cmd->add_option("--repeats", opts->repeats, "Timed runs per measurement")->capture_default_str();
  cmd->add_option("--warmup", opts->warmup, "Untimed runs first")->capture_default_str();
  cmd->add_flag("!--no-backward", opts->backward, "Skip the forward+backward (adaptation) timing");
  cmd->add_flag("--fast-only", opts->fast_only,
                "Time the fast path alone (no reference path, no per-option runs; for scaling "
                "tables)");
  cmd->add_option("--json", opts->json, "Also write the figures to this JSON file");
  cmd->add_option("--trace", opts->trace,
                  "Write a Chrome trace (chrome://tracing) of one adaptation step to this file "
                  "(several configurations: one file each, the configuration appended)");
  cmd->callback([opts]() { Run(*opts); });
}

const CommandRegistration kRegistration(70, AddBenchCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
