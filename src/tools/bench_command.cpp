// `amvs bench`: latency, throughput, peak memory and achieved GFLOP/s of the network, forward
// only and forward + backward of L_self (one online adaptation step), for the sizes given.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <map>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <filesystem>
#include <regex>
#include <tuple>
#include <torch/cuda.h>
#include <torch/nn/module.h>

#include <torch/csrc/autograd/profiler_legacy.h>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/geometry/warping.h"
#include "adaptive_mvs/loss/self_supervised_loss.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/conv3d_kernels.h"
#include "adaptive_mvs/model/folded_mvs_net.h"
#include "adaptive_mvs/model/flops.h"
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
    throw InputError("--config", "'" + s + "' is not WIDTHxHEIGHTxDEPTHSxSOURCES (e.g. 320x256x64x4)");
  }
  BenchConfig c{std::stol(m[1]), std::stol(m[2]), std::stol(m[3]), std::stol(m[4])};
  if (c.width % 32 || c.height % 32 || c.depths % 8 || c.depths == 0 || c.sources < 1) {
    throw InputError("--config", "'" + s + "': width and height must be multiples of 32, D a "
                                 "multiple of 8, and at least one source");
  }
  return c;
}

// A plausible input: sources translated sideways, random texture, depth 0.5..10 m.
MvsInput MakeInput(const BenchConfig& c, const torch::Device& device) {
  const PinholeCamera cam(0.8 * c.width, 0.8 * c.width, (c.width - 1) / 2.0,
                          (c.height - 1) / 2.0, static_cast<int>(c.width),
                          static_cast<int>(c.height));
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

const char* const kRegularizationLayerNames[] = {"conv0", "conv1", "conv2", "conv3",
                                                 "conv4", "conv5", "conv6", "conv7^T",
                                                 "conv9^T", "conv11^T", "prob"};

// Multiply-adds x 2 of each 3D layer at the 1/4-resolution volume of `c`, counting a
// transposed convolution's real taps only (27 per input voxel and channel pair).
std::vector<double> RegularizationLayerFlops(const FoldedMvsNet& net, const BenchConfig& c) {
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
    seconds.push_back(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return seconds;
}

void Run(BenchOptions& o) {
  if (o.repeats < 1 || o.warmup < 0) throw InputError("--repeats", "need >= 1 repeat, >= 0 warm-up");
  std::vector<BenchConfig> configs;
  for (const auto& s : o.configs) configs.push_back(ParseConfig(s));
  const torch::Device device = ApplyRuntimeOptions(o.runtime);
  AdaptiveMvsNet model = o.checkpoint.empty() ? AdaptiveMvsNet() : LoadCheckpoint(o.checkpoint, device);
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
  std::printf("%-22s %10s %9s %10s %9s %12s %10s %10s %9s %8s %10s\n", "config", "fwd s",
              "views/s", "GFLOP", "GFLOP/s", "fwd peak MiB", "adapt s", "adapt MiB", "fast s",
              "speed-up", "max dd/rng");
  nlohmann::json results = nlohmann::json::array();
  for (const BenchConfig& c : configs) {
    MvsInput input = MakeInput(c, device);
    if (o.runtime.half) input.images = input.images.to(torch::kHalf);
    const MvsNetFlops flops = CountMvsNetFlops(c.width, c.height, c.depths, c.sources);
    model->eval();
    ResetPeakRss();
    const double rss_before = PeakRssMiB();
    std::vector<double> fwd;
    if (!o.fast_only) {
      fwd = Time(o.warmup, o.repeats, device, [&] {
        c10::InferenceMode guard;
        (void)model->forward(input);
      });
    }
    const double fwd_peak = PeakRssMiB();
    const double fwd_median = Median(fwd);
    // The fast path (BatchNorm folded, in-place skips) on the same input, and its largest depth
    // difference from the reference relative to the depth range.
    double fast_median = 0, max_diff = 0, folded_only_median = 0, folded_only_volume_s = 0;
    double coarse_only_median = 0, refine_median = 0, refine_stage_s = 0, refine_max_diff = 0;
    FoldedProfile profile;
    std::vector<double> layer_flops;
    std::map<std::string, double> without_option;  // fast path median with one option off
    if (!o.runtime.half) {
      FoldedInferenceOptions unfused;
      unfused.fused_cost_volume = false;
      const FoldedMvsNet folded_only(*model, unfused);
      FoldedProfile folded_profile;
      if (!o.fast_only) {
        folded_only_median = Median(
            Time(o.warmup, o.repeats, device, [&] { (void)folded_only.forward(input); }));
        (void)folded_only.forward(input, &folded_profile);
        folded_only_volume_s = folded_profile.cost_volume_s - folded_profile.features_s;
      }
      const FoldedMvsNet folded(*model);
      const auto fast = Time(o.warmup, o.repeats, device, [&] { (void)folded.forward(input); });
      fast_median = Median(fast);
      // The profile: per-stage and per-layer seconds, averaged over `repeats` passes.
      for (int i = 0; i < o.repeats; ++i) {
        FoldedProfile p;
        (void)folded.forward(input, &p);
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
      layer_flops = RegularizationLayerFlops(folded, c);
      // What each option of the fast path gives: the fast path with one option off.
      for (const char* option : {"depth_chunk", "onednn_3d", "split_transposed", "channels_last"}) {
        if (o.fast_only) break;
        FoldedInferenceOptions without;
        if (std::string(option) == "depth_chunk") without.depth_chunk = 0;
        if (std::string(option) == "onednn_3d") without.onednn_3d = false;
        if (std::string(option) == "split_transposed") without.split_transposed = false;
        if (std::string(option) == "channels_last") without.channels_last = false;
        const FoldedMvsNet variant(*model, without);
        without_option[option] = Median(
            Time(o.warmup, o.repeats, device, [&] { (void)variant.forward(input); }));
      }
      if (!o.fast_only) without_option["fused_cost_volume"] = folded_only_median;
      if (!o.fast_only) {
        c10::InferenceMode guard;
        const torch::Tensor ref_depth = model->forward(input).finest_depth();
        const torch::Tensor fast_depth = folded.forward(input).finest_depth();
        const double range = in_range(input);
        max_diff = (fast_depth - ref_depth).abs().max().item<double>() / range;
      }
      // The half-resolution refinement: the fast path of the same weights without and with it.
      FoldedInferenceOptions coarse_only;
      coarse_only.refine = false;
      const FoldedMvsNet without_refine(*refined, coarse_only), with_refine(*refined);
      std::tie(coarse_only_median, refine_median) = TimePair(
          o.warmup, o.repeats, device, [&] { (void)without_refine.forward(input); },
          [&] { (void)with_refine.forward(input); });
      FoldedProfile p;
      const MvsOutput fast_refined = with_refine.forward(input, &p);
      refine_stage_s = p.refinement_s;
      if (!o.fast_only) {
        c10::InferenceMode guard;
        const torch::Tensor ref_refined = refined->forward(input).depth_refined;
        refine_max_diff = (fast_refined.depth_refined - ref_refined).abs().max().item<double>() /
                          in_range(input);
      }
    }
    nlohmann::json r = {{"config", c.Name()},
                        {"width", c.width},
                        {"height", c.height},
                        {"depths", c.depths},
                        {"sources", c.sources},
                        {"forward_seconds", fwd},
                        {"forward_median_s", fwd_median},
                        {"views_per_s", fwd_median > 0 ? 1.0 / fwd_median : 0.0},
                        {"gflop", flops.total() / 1e9},
                        {"gflop_feature", flops.feature / 1e9},
                        {"gflop_cost_volume", flops.cost_volume / 1e9},
                        {"gflop_regularization", flops.regularization / 1e9},
                        {"gflops_per_s", fwd_median > 0 ? flops.total() / 1e9 / fwd_median : 0.0},
                        {"forward_peak_rss_mib", fwd_peak},
                        {"rss_before_mib", rss_before},
                        {"fast_forward_median_s", fast_median},
                        {"fast_speedup", fast_median > 0 ? fwd_median / fast_median : 0.0},
                        {"fast_gflops_per_s", fast_median > 0 ? flops.total() / 1e9 / fast_median : 0.0},
                        {"fast_max_depth_difference_of_range", max_diff},
                        {"folded_only_forward_median_s", folded_only_median},
                        {"folded_only_warping_variance_s", folded_only_volume_s},
                        {"fast_profile_s",
                         {{"cost_volume", profile.cost_volume_s},
                          {"features", profile.features_s},
                          {"regularization", profile.regularization_s},
                          {"regression", profile.regression_s},
                          {"refinement", profile.refinement_s},
                          {"regularization_layers", profile.regularization_layer_s},
                          {"regularization_layer_gflop", layer_flops}}},
                        {"fast_without_option_median_s", without_option},
                        {"fast_coarse_only_median_s", coarse_only_median},
                        {"fast_refined_median_s", refine_median},
                        {"fast_refine_ratio",
                         coarse_only_median > 0 ? refine_median / coarse_only_median : 0.0},
                        {"fast_refine_stage_s", refine_stage_s},
                        {"gflop_refinement", RefinementFlops(c) / 1e9},
                        {"fast_refined_max_depth_difference_of_range", refine_max_diff},
                        {"blas", blas}};
    double adapt_median = 0, adapt_peak = 0, adapt_libtorch_median = 0;
    double adapt_reference_volume_median = 0;
    if (o.backward) {
      model->train();
      ResetPeakRss();
      ForwardOptions options;
      options.synthesize_views = true;
      const auto step = [&] {
        model->zero_grad();
        const MvsOutput out = model->forward(input, options);
        SelfSupervisedLoss(out).total.backward();
      };
      const TrainingConvKernels chosen = GetTrainingConvKernels();
      const auto adapt = Time(o.warmup, o.repeats, device, step);
      adapt_median = Median(adapt);
      adapt_peak = PeakRssMiB();
      r["adapt_step_seconds"] = adapt;
      r["adapt_step_median_s"] = adapt_median;
      r["adapt_peak_rss_mib"] = adapt_peak;
      if (!o.trace.empty()) {
        // One more step under LibTorch's profiler: every operator, forward and backward.
        std::string file = o.trace;
        if (o.configs.size() > 1) {
          std::string name = c.Name();
          for (char& ch : name) ch = ch == '/' || ch == '=' ? '_' : ch;
          file += "." + name + ".json";
        }
        {
          torch::autograd::profiler::RecordProfile profile(file);
          step();
        }
        std::printf("%-22s trace of one adaptation step: %s (scripts/trace_summary.py sums it "
                    "by operator)\n", "", file.c_str());
      }
      if (!o.fast_only && device.is_cpu() && !o.runtime.half) {
        // Without the fused cost volume's own backward (autograd through grid_sampler and the
        // reference volume), then also with LibTorch's own choice of 3D convolution kernels:
        // the baseline.
        const bool fused_volume = FusedTrainingCostVolume();
        SetFusedTrainingCostVolume(false);
        adapt_reference_volume_median = Median(Time(o.warmup, o.repeats, device, step));
        SetTrainingConvKernels(TrainingConvKernels::kLibTorch);
        adapt_libtorch_median = Median(Time(o.warmup, o.repeats, device, step));
        SetTrainingConvKernels(chosen);
        SetFusedTrainingCostVolume(fused_volume);
        r["adapt_step_reference_volume_median_s"] = adapt_reference_volume_median;
        r["adapt_step_libtorch_kernels_median_s"] = adapt_libtorch_median;
      }
    }
    // With --fast-only, the forward columns show the fast path.
    const double shown = o.fast_only ? fast_median : fwd_median;
    std::printf("%-22s %10.3f %9.2f %10.1f %9.1f %12.0f %10s %10s %9.3f %8.2f %10.2g\n",
                c.Name().c_str(), shown, shown > 0 ? 1.0 / shown : 0.0, flops.total() / 1e9,
                shown > 0 ? flops.total() / 1e9 / shown : 0.0, fwd_peak,
                o.backward ? std::to_string(adapt_median).substr(0, 6).c_str() : "-",
                o.backward ? std::to_string(static_cast<int>(adapt_peak)).c_str() : "-",
                fast_median, fast_median > 0 ? fwd_median / fast_median : 0.0, max_diff);
    if (fast_median > 0) {
      std::printf("%-22s fast path profile: cost volume %.3f s (2D features %.3f s at %.1f GFLOP/s, "
                  "warping + variance %.3f s), 3D regularisation %.3f s (%.1f GFLOP/s), depth "
                  "regression %.3f s", "",
                  profile.cost_volume_s, profile.features_s,
                  flops.feature / 1e9 / std::max(profile.features_s, 1e-9),
                  profile.cost_volume_s - profile.features_s, profile.regularization_s,
                  flops.regularization / 1e9 / std::max(profile.regularization_s, 1e-9),
                  profile.regression_s);
      if (!o.fast_only) {
        std::printf("; BatchNorm folded alone (reference cost volume): %.3f s, its warping + "
                    "variance %.3f s", folded_only_median, folded_only_volume_s);
      }
      std::printf("\n");
      std::string layers;
      for (size_t l = 0; l < profile.regularization_layer_s.size(); ++l) {
        char item[96];
        std::snprintf(item, sizeof(item), "%s%s %.3f s %.0f GF/s", l ? ", " : "",
                      kRegularizationLayerNames[std::min<size_t>(l, 10)],
                      profile.regularization_layer_s[l],
                      l < layer_flops.size()
                          ? layer_flops[l] / 1e9 / std::max(profile.regularization_layer_s[l], 1e-9)
                          : 0.0);
        layers += item;
      }
      std::printf("%-22s 3D layers: %s\n", "", layers.c_str());
      if (!o.fast_only) {
        std::printf("%-22s fast path with one option off: depth slices %.3f s, oneDNN 3D "
                    "convolutions %.3f s, split transposed %.3f s, channels last %.3f s, fused "
                    "cost volume %.3f s\n", "", without_option["depth_chunk"],
                    without_option["onednn_3d"], without_option["split_transposed"],
                    without_option["channels_last"], without_option["fused_cost_volume"]);
      }
    }
    if (refine_median > 0) {
      std::printf("%-22s half-resolution refinement: fast path %.3f s without, %.3f s with "
                  "(x%.3f; the refinement stage %.3f s, %.2f GFLOP)%s",
                  "", coarse_only_median, refine_median, refine_median / coarse_only_median,
                  refine_stage_s, RefinementFlops(c) / 1e9,
                  model->refine ? "" : ", a fresh refinement on these weights");
      if (!o.fast_only) std::printf("; max dd/rng of the refined depth %.2g", refine_max_diff);
      std::printf("\n");
    }
    if (adapt_libtorch_median > 0) {
      std::printf("%-22s adaptation step %.3f s with the fused cost volume's backward and oneDNN 3D "
                  "kernels; %.3f s with the reference volume; %.3f s with that and LibTorch's "
                  "kernels, the baseline (%.2fx)\n", "", adapt_median,
                  adapt_reference_volume_median, adapt_libtorch_median,
                  adapt_libtorch_median / adapt_median);
    }
    std::fflush(stdout);
    results.push_back(r);
  }
  std::printf("peak MiB: resident set of the whole process (CPU); GFLOP counts the forward pass; "
              "fast = BatchNorm folded (model/folded_mvs_net.h), speed-up = fwd s / fast s, max "
              "dd/rng = largest |depth difference| between the paths / depth range; "
              "refinement: the fast path of the same weights without and with the "
              "half-resolution refinement, timed alternately%s\n",
              o.fast_only ? "; --fast-only: fwd s, views/s and GFLOP/s are the fast path's, "
                            "no reference run" : "");
  if (!o.json.empty()) {
    nlohmann::json doc = {{"device", device.str()},
                          {"threads", at::get_num_threads()},
                          {"repeats", o.repeats},
                          {"warmup", o.warmup},
                          {"results", results}};
    WriteFileAtomically(o.json, [&](std::ostream& out) { out << doc.dump(2) << "\n"; }, false);
    std::printf("wrote %s\n", o.json.c_str());
  }
}

void AddBenchCommand(CLI::App& parent) {
  auto opts = std::make_shared<BenchOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "bench", "Measure network latency, memory and GFLOP/s (forward and adaptation step)");
  cmd->footer("Configurations are WIDTHxHEIGHTxDEPTHSxSOURCES; the defaults are 160x128x48x2, "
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
