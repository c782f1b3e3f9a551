// `amvs infer`: run a checkpoint over a dataset and write depth and confidence per reference
// view in the layout MVSNet-style fusion and evaluation tools read.
#include <torch/nn/module.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/visualization.h"
#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/data/sample_transforms.h"
#include "adaptive_mvs/eval/plane_sweep_stereo.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/forward_path.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "adaptive_mvs/pipeline/depth_range.h"
#include "adaptive_mvs/pipeline/depth_upsampling.h"
#include "commands.h"
#include "dataset_options.h"
#include "runtime_options.h"

namespace adaptive_mvs::tools {
namespace {

// The share of a map's values that are NaN or Inf.
double NonFiniteShare(const cv::Mat& m) {
  int64_t bad = 0;
  for (int y = 0; y < m.rows; ++y) {
    for (int x = 0; x < m.cols; ++x) bad += !std::isfinite(m.at<float>(y, x));
  }
  return m.total() > 0 ? static_cast<double>(bad) / static_cast<double>(m.total()) : 0.0;
}
namespace fs = std::filesystem;

struct InferOptions {
  DatasetCliOptions dataset;
  RuntimeOptions runtime;
  std::string checkpoint;
  std::string out;
  int num_views = 0;  // reference + sources; 0 = 1 + --num-sources
  int max_width = 0, max_height = 0;
  size_t limit = 0;
  bool no_images = false;
  std::string path = "fast";
  std::string method = "network";  // network | zncc | sad
  int window = 7;
  std::string depth_range = "auto";         // auto | scene | dataset | checkpoint
  std::string depth_range_planes = "auto";  // auto | all | spacing (the scene pass's planes)
  bool depth_sampling_given = false;        // --depth-sampling on the command line
};

// Readers whose automatic depth range is taken from the ground-truth depth of the reference:
// fine for training, a peek at the answer at inference.
bool RangeFromGroundTruth(const std::string& format) { return format == "rgbd" || format == "tum"; }

// depth_range auto -> what it means for this run.
std::string ResolveDepthRange(const InferOptions& o, bool network) {
  const bool user_range = o.dataset.config.has_depth_range();
  if (o.depth_range != "auto") {
    if (o.depth_range != "dataset" && !network) {
      throw InputError("--depth-range", o.depth_range +
                                            " needs the network's range: use "
                                            "--depth-range dataset with --method " +
                                            o.method);
    }
    if (o.depth_range == "checkpoint" && user_range) {
      throw InputError("--depth-range",
                       "checkpoint, but --depth-min/--depth-max are given; drop "
                       "them, or use --depth-range dataset (or scene: fitted "
                       "inside them)");
    }
    return o.depth_range;
  }
  if (!network || user_range) return "dataset";
  std::string format = o.dataset.format;
  if (format == "auto") format = DetectDatasetFormat(o.dataset.path).format;
  return RangeFromGroundTruth(format) ? "scene" : "dataset";
}

std::string Id(int id) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%08d", id);
  return buffer;
}

// How depth is computed: the checkpoint's network (on its fast or reference forward) or
// plane-sweep stereo.
struct DepthMethod {
  torch::Device device{torch::kCPU};
  bool network = false;
  PlaneSweepConfig sweep;  // plane sweep only
  CheckpointInfo info;     // network only
  AdaptiveMvsNet model{nullptr};
  std::unique_ptr<FusedMvsNet> fast_net;  // network on the fast path
};

// --num-views: the reference and its sources, as --num-sources + 1.
void ApplyNumViews(InferOptions& o) {
  if (o.num_views == 1) throw InputError("--num-views", "needs a reference and >= 1 source (>= 2)");
  if (o.num_views >= 2) o.dataset.config.num_sources = o.num_views - 1;
}

// The device, and the network (--checkpoint, default weights) or the plane sweep's settings.
DepthMethod SetUpMethod(InferOptions& o) {
  DepthMethod m;
  m.device = ApplyRuntimeOptions(o.runtime);
  m.network = o.method == "network";
  if (!m.network) {
    m.sweep.cost = ParseMatchingCost(o.method, "--method");
    m.sweep.window = o.window;
    m.sweep.Validate();
    return m;
  }
  if (o.checkpoint.empty()) o.checkpoint = DefaultModelPath();
  m.model = LoadCheckpoint(o.checkpoint, m.device, &m.info);
  m.model->eval();
  if (o.runtime.half) m.model->to(torch::kHalf);
  m.fast_net = MakeFastNet(*m.model, ChooseForwardPath(o.path == "fast", o.runtime.half));
  return m;
}

// checkpoint / scene: the readers give the checkpoint's hypotheses (or those over
// --depth-min..--depth-max), so that none needs the ground truth for a range; scene then fits a
// second pass to what the first predicted.
void ApplyCheckpointRange(InferOptions& o, const CheckpointInfo& info,
                          const std::string& range_mode) {
  if (range_mode == "dataset") return;
  DatasetConfig& dc = o.dataset.config;
  if (!dc.has_depth_range()) {
    if (!(info.config.depth_min > 0 && info.config.depth_max > info.config.depth_min)) {
      throw InputError(o.checkpoint, "the checkpoint has no depth range for --depth-range " +
                                         range_mode + "; give --depth-min/--depth-max");
    }
    dc.depth_min = info.config.depth_min;
    dc.depth_max = info.config.depth_max;
  }
  if (dc.num_depths <= 0) dc.num_depths = info.config.num_depths;
  if (!o.depth_sampling_given) o.dataset.depth_sampling = ToString(info.config.depth_sampling);
}

void ValidateMaxSize(const InferOptions& o) {
  for (const auto& [option, value] :
       {std::pair<const char*, int>{"--max-width", o.max_width}, {"--max-height", o.max_height}}) {
    if (value != 0 && (value < 32 || value > 16384)) {
      throw InputError(option,
                       "must be 0 (no limit) or 32..16384 pixels (the network takes "
                       "multiples of 32), got " +
                           std::to_string(value));
    }
  }
}

// What the run gathers over its reference views, for the pair files and the summary.
struct InferStats {
  std::map<std::string, std::vector<PairEntry>> pairs;  // per scene
  std::vector<double> ms;
  std::vector<double> fitted_min, fitted_max, fitted_planes;  // scene: the fitted second passes
  int64_t unfitted = 0;
  std::string first_unfitted;
};

// One reference view's depth and confidence on the network's depth grid.
struct ViewDepth {
  cv::Mat depth, confidence;
};

// Weights that load but compute garbage (scaled, half-trained, diverged) give NaN: an error, not
// files of NaN with exit code 0.
void RequireFiniteDepth(const std::string& checkpoint, const std::string& name,
                        const ViewDepth& v) {
  const double bad = NonFiniteShare(v.depth), bad_confidence = NonFiniteShare(v.confidence);
  if (bad > 0.5 || bad_confidence > 0.5) {
    throw InputError(checkpoint,
                     name + ": the network's depth is NaN or Inf at " +
                         std::to_string(static_cast<int>(std::lround(100 * bad))) +
                         " % of the pixels and its confidence at " +
                         std::to_string(static_cast<int>(std::lround(100 * bad_confidence))) +
                         " %: these weights do not compute depth (diverged, scaled or "
                         "damaged); use other weights (amvs check FILE.pt)");
  }
}

// One forward pass of the network over the sample's hypotheses.
ViewDepth Predict(const DepthMethod& m, const InferOptions& o, const MultiViewSample& sample) {
  // A window far too large for this machine is refused with the figures before LibTorch
  // fails somewhere inside with an allocation error.
  if (m.device.is_cpu()) {
    const ViewData& r = sample.reference();
    const double bytes = ForwardBytesEstimate(r.image.cols, r.image.rows,
                                              static_cast<int>(sample.depth_hypotheses.size()));
    RequireMemory(bytes,
                  sample.name + ": a forward pass at " + std::to_string(r.image.cols) + "x" +
                      std::to_string(r.image.rows) +
                      " with D = " + std::to_string(sample.depth_hypotheses.size()),
                  "--num-depths", "lower --num-depths or --max-width/--max-height");
  }
  MvsInput input = SampleToInput(sample, o.dataset.config.num_sources, m.device);
  if (o.runtime.half) input.images = input.images.to(torch::kHalf);
  const MvsOutput out = InferenceForward(m.fast_net.get(), *m.model.ptr(), input);
  // The finest depth: the refinement's at 1/2 of the input size when the checkpoint has
  // one, else the cost volume's at 1/4 (`amvs fuse` and `amvs evaluate` take either).
  ViewDepth v;
  v.depth = MapTensorToMat(out.finest_depth()[0]);
  v.confidence = MapTensorToMat(out.finest_confidence()[0]);
  RequireFiniteDepth(o.checkpoint, sample.name, v);
  return v;
}

// The second pass of --depth-range scene: it spans what the first (over the whole range)
// predicted with confidence, as the mapping pipeline fits its windows (DepthRangeConfig).
// Replaces the sample's hypotheses and *v when the fit succeeds; else keeps the first pass.
void RefitToConfidentDepth(const DepthMethod& m, const InferOptions& o,
                           const DepthRangeConfig& range_config, MultiViewSample* sample,
                           ViewDepth* v, InferStats* stats) {
  std::vector<float> confident;
  for (int y = 0; y < v->depth.rows; ++y) {
    for (int x = 0; x < v->depth.cols; ++x) {
      if (v->confidence.at<float>(y, x) >= range_config.min_confidence) {
        confident.push_back(v->depth.at<float>(y, x));
      }
    }
  }
  const DepthRangeFit fit =
      FitDepthRange(confident, range_config, sample->depth_min, sample->depth_max);
  if (!fit.fitted) {
    ++stats->unfitted;
    if (stats->first_unfitted.empty()) stats->first_unfitted = sample->name + ": " + fit.reason;
    return;
  }
  sample->depth_hypotheses =
      FittedHypotheses(fit.depth_min, fit.depth_max, sample->depth_hypotheses,
                       o.dataset.config.depth_sampling, range_config);
  sample->depth_min = sample->depth_hypotheses.front();
  sample->depth_max = sample->depth_hypotheses.back();
  stats->fitted_planes.push_back(static_cast<int>(sample->depth_hypotheses.size()));
  stats->fitted_min.push_back(sample->depth_min);
  stats->fitted_max.push_back(sample->depth_max);
  *v = Predict(m, o, *sample);
}

// The view's depth by the run's method (the network: one pass, two with --depth-range scene).
ViewDepth EstimateDepth(const DepthMethod& m, const InferOptions& o, const std::string& range_mode,
                        const DepthRangeConfig& range_config, MultiViewSample* sample,
                        InferStats* stats) {
  if (m.network) {
    ViewDepth v = Predict(m, o, *sample);
    if (range_mode == "scene") RefitToConfidentDepth(m, o, range_config, sample, &v, stats);
    return v;
  }
  // Matched at full resolution, reported on the network's depth grid (every 4th pixel) so
  // that both methods' outputs are scored and fused the same way.
  const PlaneSweepResult r = PlaneSweepStereo(*sample, m.sweep);
  ViewDepth v;
  v.depth = SampleOnGrid(r.depth, 1);
  v.confidence = SampleOnGrid(r.confidence, 1);
  return v;
}

// The view's files under `scene_dir`: depth and confidence maps, their colour-mapped PNGs, the
// ground truth when the dataset has it, the camera and the image.
void WriteViewOutputs(const fs::path& scene_dir, const MultiViewSample& sample, const ViewDepth& v,
                      bool no_images) {
  const ViewData& ref = sample.reference();
  const std::string id = Id(ref.id);
  const int D = static_cast<int>(sample.depth_hypotheses.size());
  WritePfm((scene_dir / "depth_est" / (id + ".pfm")).string(), v.depth);
  WritePfm((scene_dir / "confidence" / (id + ".pfm")).string(), v.confidence);
  if (sample.has_depth_gt()) {
    // The reference's ground truth as the network saw it (resized and cropped with the image;
    // 7-Scenes: re-projected into the colour camera), 0 = invalid, for `amvs evaluate`.
    cv::Mat gt = sample.depth_gt.clone();
    if (!sample.mask_gt.empty()) gt.setTo(0.0f, sample.mask_gt == 0);
    CreateDirectories((scene_dir / "depth_gt").string());
    WritePfm((scene_dir / "depth_gt" / (id + ".pfm")).string(), gt);
  }
  WriteImageAtomically((scene_dir / "depth_vis" / (id + ".png")).string(),
                       ColorizeDepth(v.depth, sample.depth_min, sample.depth_max));
  WriteImageAtomically((scene_dir / "confidence_vis" / (id + ".png")).string(),
                       ColorizeConfidence(v.confidence));
  MvsnetCam cam;
  cam.T_cam_world = ref.T_world_cam.inverse().matrix();
  cam.K = ref.camera.K();
  cam.depth_min = sample.depth_min;
  cam.depth_interval = (sample.depth_max - sample.depth_min) / std::max(1, D - 1);
  cam.depth_num = D;
  cam.depth_max = sample.depth_max;
  WriteMvsnetCam((scene_dir / "cams" / (id + "_cam.txt")).string(), cam);
  if (!no_images) {
    WriteImageAtomically((scene_dir / "images" / (id + ".jpg")).string(),
                         RgbFloatToBgr8(ref.image));
  }
}

// The pair.txt entry of the sample: its sources in their order, each of score 1.
PairEntry PairOf(const MultiViewSample& sample) {
  PairEntry pair;
  pair.ref = sample.reference().id;
  for (size_t v = 1; v < sample.views.size(); ++v)
    pair.sources.push_back({sample.views[v].id, 1.0});
  return pair;
}

// Loads view i at the network's size, predicts its depth and writes its files; returns the
// milliseconds of the prediction.
double InferView(const MultiViewDataset& dataset, size_t i, size_t count, const DepthMethod& m,
                 const InferOptions& o, const std::string& range_mode,
                 const DepthRangeConfig& range_config, InferStats* stats) {
  NetworkSizeConfig size;
  size.max_width = o.max_width;
  size.max_height = o.max_height;
  MultiViewSample sample = MakeNetworkCompatible(dataset.Load(i), size);
  const int D = static_cast<int>(sample.depth_hypotheses.size());
  if (D % 8 != 0) {
    throw InputError(sample.name, "D = " + std::to_string(D) +
                                      " depth hypotheses: the network needs a multiple of 8 "
                                      "(set --num-depth)");
  }
  const fs::path scene_dir = fs::path(o.out) / sample.scene;
  for (const char* sub :
       {"depth_est", "confidence", "depth_vis", "confidence_vis", "cams", "images"}) {
    CreateDirectories((scene_dir / sub).string());
  }
  const auto t0 = std::chrono::steady_clock::now();
  const ViewDepth v = EstimateDepth(m, o, range_mode, range_config, &sample, stats);
  const double elapsed =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  WriteViewOutputs(scene_dir, sample, v, o.no_images);
  stats->pairs[sample.scene].push_back(PairOf(sample));
  const ViewData& ref = sample.reference();
  std::cerr << "\r  [" << i + 1 << "/" << count << "] " << sample.name << " " << ref.image.cols
            << "x" << ref.image.rows << " D=" << sample.depth_hypotheses.size() << " " << elapsed
            << " ms   " << std::flush;
  return elapsed;
}

// The summary's line on the network: the checkpoint, and the depth range it ran over.
void PrintNetworkSummary(const InferOptions& o, const CheckpointInfo& info,
                         const std::string& range_mode, const InferStats& s) {
  std::cout << "  checkpoint: " << o.checkpoint << " (D trained " << info.config.num_depths << ", "
            << info.config.input_width << "x" << info.config.input_height
            << (info.config.refine ? ", refined: depth at 1/2 of the input size"
                                   : ", depth at 1/4 of the input size")
            << ")\n";
  std::cout << "  depth range: " << range_mode;
  if (range_mode == "scene") {
    auto median = [](std::vector<double> v) {
      if (v.empty()) return 0.0;
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      return v[v.size() / 2];
    };
    std::cout << " (two passes: the first over " << o.dataset.config.depth_min << ".."
              << o.dataset.config.depth_max << " m, the second fitted to its confident depth; "
              << s.fitted_min.size() << " view(s) fitted, median range " << median(s.fitted_min)
              << ".." << median(s.fitted_max) << " m over " << median(s.fitted_planes) << " planes";
    if (s.unfitted > 0) {
      std::cout << "; " << s.unfitted << " kept the first pass, e.g. " << s.first_unfitted;
    }
    std::cout << ")";
  } else if (range_mode == "checkpoint") {
    std::cout << " (" << o.dataset.config.depth_min << ".." << o.dataset.config.depth_max << " m)";
  } else {
    std::cout << " (the dataset's"
              << (o.dataset.config.has_depth_range() ? ": --depth-min/--depth-max" : "") << ")";
  }
  std::cout << "\n";
}

void PrintSummary(const InferOptions& o, const DepthMethod& m, const std::string& range_mode,
                  const InferStats& s) {
  std::vector<double> sorted = s.ms;
  std::sort(sorted.begin(), sorted.end());
  double total = 0;
  for (double ms : s.ms) total += ms;
  std::cout << "amvs infer summary\n";
  if (m.network) {
    PrintNetworkSummary(o, m.info, range_mode, s);
  } else {
    std::cout << "  method: plane-sweep stereo, " << o.method << " cost, " << o.window << "x"
              << o.window << " window, winner-take-all\n";
  }
  std::cout << "  reference views: " << s.ms.size() << " in " << s.pairs.size() << " scene(s)\n"
            << "  ms per view: median " << (sorted.empty() ? 0 : sorted[sorted.size() / 2])
            << ", mean " << (s.ms.empty() ? 0 : total / s.ms.size())
            << " (first includes warm-up)\n"
            << "  peak memory: " << PeakRssMiB() << " MiB resident\n"
            << "  output: " << o.out << "/<scene>/{depth_est,confidence}/<id>.pfm, "
            << "{depth_vis,confidence_vis}/<id>.png, cams/, images/, pair.txt\n";
}

void Run(InferOptions& o) {
  ApplyNumViews(o);
  const DepthMethod m = SetUpMethod(o);
  const std::string range_mode = ResolveDepthRange(o, m.network);
  DepthRangeConfig range_config;
  range_config.planes = ResolvePlanes(o.depth_range_planes, m.info.config.per_sample_range);
  ApplyCheckpointRange(o, m.info, range_mode);
  ValidateMaxSize(o);
  const auto dataset = OpenDatasetFromCli(o.dataset);
  const size_t count = o.limit > 0 ? std::min(o.limit, dataset->size()) : dataset->size();
  std::cerr << "infer: " << count << " reference view(s) of " << dataset->format() << " data, "
            << dataset->scenes().size() << " scene(s), " << o.dataset.config.num_sources
            << " source(s), device " << m.device << ", " << at::get_num_threads() << " thread(s)\n";
  for (const auto& s : dataset->skipped()) std::cerr << "  skipped: " << s << "\n";
  CreateDirectories(o.out);
  InferStats stats;
  ResetPeakRss();
  for (size_t i = 0; i < count; ++i) {
    stats.ms.push_back(InferView(*dataset, i, count, m, o, range_mode, range_config, &stats));
  }
  std::cerr << "\n";
  for (const auto& [scene, entries] : stats.pairs) {
    WritePairFile((fs::path(o.out) / scene / "pair.txt").string(), entries);
  }
  PrintSummary(o, m, range_mode, stats);
}

void AddInferCommand(CLI::App& parent) {
  auto opts = std::make_shared<InferOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "infer", "Predict depth and confidence for every reference view of a dataset");
  cmd->footer(std::string("Writes OUT/<scene>/depth_est/<id>.pfm and confidence/<id>.pfm (at 1/4 "
                          "of the network input size; 1/2 with a checkpoint that has the "
                          "refinement), colour-mapped PNGs, the network-size "
                          "images/ and cams/ and a pair.txt, so `amvs fuse` and MVSNet-style "
                          "tools can fuse them. With ground truth in the dataset, also "
                          "depth_gt/<id>.pfm: the reference's true depth at the network input "
                          "size (0 = invalid), for `amvs evaluate --gt-depth-dir`.\n\n") +
              kDatasetFormatsHelp);
  AddDatasetOptions(cmd, opts->dataset);
  AddRuntimeOptions(cmd, opts->runtime);
  cmd->add_option("-c,--checkpoint", opts->checkpoint,
                  "Checkpoint (.pt) to run (default: models/adaptive_mvs_default.pt)")
      ->check(CLI::ExistingFile);
  cmd->add_option("-o,--out", opts->out, "Output folder")->required();
  cmd->add_option("--num-views", opts->num_views,
                  "Views per sample including the reference (MVSNet's --num_view); overrides "
                  "--num-sources");
  cmd->add_option("--max-width", opts->max_width,
                  "Scale inputs down to at most this width (32 or more; 0 = no limit)")
      ->capture_default_str();
  cmd->add_option("--max-height", opts->max_height,
                  "Scale inputs down to at most this height (32 or more; 0 = no limit)")
      ->capture_default_str();
  cmd->add_option("--limit", opts->limit, "Only the first K reference views");
  cmd->add_flag("--no-images", opts->no_images, "Do not write the images/ folder");
  cmd->add_option("--path", opts->path,
                  "fast (fused cost volume, oneDNN 3D kernels) | reference (the plain forward "
                  "pass); the same depth within 1e-4 of the depth range")
      ->check(CLI::IsMember({"fast", "reference"}))
      ->capture_default_str();
  cmd->add_option("--method", opts->method,
                  "network (the checkpoint) | zncc | sad: classical plane-sweep stereo over the "
                  "same depth hypotheses, winner-take-all, no training")
      ->capture_default_str();
  cmd->add_option("--window", opts->window, "zncc / sad: matching window side (odd)")
      ->capture_default_str();
  cmd->add_option("--depth-range", opts->depth_range,
                  "Range of the depth hypotheses: scene (two passes: the checkpoint's range, or "
                  "--depth-min..--depth-max, then a range fitted to the first pass's confident "
                  "depth), checkpoint (the checkpoint's range and sampling), dataset (what the "
                  "reader gives). auto: scene for rgbd and tum data without --depth-min/"
                  "--depth-max (their readers would take the range from the ground-truth "
                  "depth), dataset otherwise (MVSNet cams, Middlebury, COLMAP points, "
                  "--depth-min/--depth-max, --method zncc/sad)")
      ->check(CLI::IsMember({"auto", "scene", "dataset", "checkpoint"}))
      ->capture_default_str();
  cmd->add_option("--depth-range-planes", opts->depth_range_planes,
                  "Planes of the fitted (scene) pass: all (the checkpoint's D over the fitted "
                  "range), spacing (the checkpoint's plane step, so fewer planes: weights "
                  "trained on one fixed range), auto (all for weights trained per sample, "
                  "else spacing)")
      ->check(CLI::IsMember({"auto", "all", "spacing"}))
      ->capture_default_str();
  cmd->callback([opts, cmd]() {
    opts->depth_sampling_given = cmd->count("--depth-sampling") > 0;
    Run(*opts);
  });
}

const CommandRegistration kRegistration(30, AddInferCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
