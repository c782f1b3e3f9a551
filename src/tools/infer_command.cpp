// `amvs infer`: run a checkpoint over a dataset and write depth and confidence per reference
// view in the layout MVSNet-style fusion and evaluation tools read.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <torch/nn/module.h>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/visualization.h"
#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/model/folded_mvs_net.h"
#include "adaptive_mvs/data/sample_transforms.h"
#include "adaptive_mvs/geometry/plane_sweep_stereo.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "adaptive_mvs/pipeline/depth_upsampling.h"
#include "commands.h"
#include "dataset_options.h"
#include "runtime_options.h"

namespace adaptive_mvs::tools {
namespace {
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
};

std::string Id(int id) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%08d", id);
  return buffer;
}

void Run(InferOptions& o) {
  if (o.num_views == 1) throw InputError("--num-views", "needs a reference and >= 1 source (>= 2)");
  if (o.num_views >= 2) o.dataset.config.num_sources = o.num_views - 1;
  const torch::Device device = ApplyRuntimeOptions(o.runtime);
  const bool network = o.method == "network";
  PlaneSweepConfig sweep;
  if (!network) {
    sweep.cost = ParseMatchingCost(o.method, "--method");
    sweep.window = o.window;
    sweep.Validate();
  }
  CheckpointInfo info;
  AdaptiveMvsNet model{nullptr};
  if (network) {
    if (o.checkpoint.empty()) o.checkpoint = DefaultModelPath();
    model = LoadCheckpoint(o.checkpoint, device, &info);
    model->eval();
    if (o.runtime.half) model->to(torch::kHalf);
  }
  std::unique_ptr<FoldedMvsNet> folded;
  if (network && o.path == "fast" && !o.runtime.half) folded = std::make_unique<FoldedMvsNet>(*model);
  const auto dataset = OpenDatasetFromCli(o.dataset);
  const size_t count = o.limit > 0 ? std::min(o.limit, dataset->size()) : dataset->size();
  std::cerr << "infer: " << count << " reference view(s) of " << dataset->format() << " data, "
            << dataset->scenes().size() << " scene(s), " << o.dataset.config.num_sources
            << " source(s), device " << device << ", " << at::get_num_threads() << " thread(s)\n";
  for (const auto& s : dataset->skipped()) std::cerr << "  skipped: " << s << "\n";
  CreateDirectories(o.out);

  NetworkSizeConfig size;
  size.max_width = o.max_width;
  size.max_height = o.max_height;
  std::map<std::string, std::vector<PairEntry>> pairs;  // per scene
  std::vector<double> ms;
  ResetPeakRss();
  for (size_t i = 0; i < count; ++i) {
    const MultiViewSample sample = MakeNetworkCompatible(dataset->Load(i), size);
    const int D = static_cast<int>(sample.depth_hypotheses.size());
    if (D % 8 != 0) {
      throw InputError(sample.name, "D = " + std::to_string(D) +
                                        " depth hypotheses: the network needs a multiple of 8 "
                                        "(set --num-depth)");
    }
    const fs::path scene_dir = fs::path(o.out) / sample.scene;
    for (const char* sub : {"depth_est", "confidence", "depth_vis", "confidence_vis", "cams",
                            "images"}) {
      CreateDirectories((scene_dir / sub).string());
    }
    const auto t0 = std::chrono::steady_clock::now();
    cv::Mat depth, confidence;
    if (network) {
      MvsInput input = SampleToInput(sample, o.dataset.config.num_sources, device);
      if (o.runtime.half) input.images = input.images.to(torch::kHalf);
      MvsOutput out;
      if (folded) {
        out = folded->forward(input);
      } else {
        c10::InferenceMode guard;
        out = model->forward(input);
      }
      depth = MapTensorToMat(out.depth[0]);
      confidence = MapTensorToMat(out.photometric_confidence[0]);
    } else {
      // Matched at full resolution, reported on the network's depth grid (every 4th pixel) so
      // that both methods' outputs are scored and fused the same way.
      const PlaneSweepResult r = PlaneSweepStereo(sample, sweep);
      depth = SampleOnGrid(r.depth, 1);
      confidence = SampleOnGrid(r.confidence, 1);
    }
    const double elapsed =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ms.push_back(elapsed);

    const ViewData& ref = sample.reference();
    const std::string id = Id(ref.id);
    WritePfm((scene_dir / "depth_est" / (id + ".pfm")).string(), depth);
    WritePfm((scene_dir / "confidence" / (id + ".pfm")).string(), confidence);
    if (sample.has_depth_gt()) {
      // The reference's ground truth as the network saw it (resized and cropped with the image;
      // 7-Scenes: re-projected into the colour camera), 0 = invalid, for `amvs evaluate`.
      cv::Mat gt = sample.depth_gt.clone();
      if (!sample.mask_gt.empty()) gt.setTo(0.0f, sample.mask_gt == 0);
      CreateDirectories((scene_dir / "depth_gt").string());
      WritePfm((scene_dir / "depth_gt" / (id + ".pfm")).string(), gt);
    }
    WriteImageAtomically((scene_dir / "depth_vis" / (id + ".png")).string(),
                         ColorizeDepth(depth, sample.depth_min, sample.depth_max));
    WriteImageAtomically((scene_dir / "confidence_vis" / (id + ".png")).string(),
                         ColorizeConfidence(confidence));
    MvsnetCam cam;
    cam.T_cam_world = ref.T_world_cam.inverse().matrix();
    cam.K = ref.camera.K();
    cam.depth_min = sample.depth_min;
    cam.depth_interval = (sample.depth_max - sample.depth_min) / std::max(1, D - 1);
    cam.depth_num = D;
    cam.depth_max = sample.depth_max;
    WriteMvsnetCam((scene_dir / "cams" / (id + "_cam.txt")).string(), cam);
    if (!o.no_images) {
      WriteImageAtomically((scene_dir / "images" / (id + ".jpg")).string(),
                           RgbFloatToBgr8(ref.image));
    }
    PairEntry pair;
    pair.ref = ref.id;
    for (size_t v = 1; v < sample.views.size(); ++v) pair.sources.push_back({sample.views[v].id, 1.0});
    pairs[sample.scene].push_back(pair);
    std::cerr << "\r  [" << i + 1 << "/" << count << "] " << sample.name << " "
              << ref.image.cols << "x" << ref.image.rows << " D=" << D << " " << elapsed
              << " ms   " << std::flush;
  }
  std::cerr << "\n";
  for (const auto& [scene, entries] : pairs) {
    WritePairFile((fs::path(o.out) / scene / "pair.txt").string(), entries);
  }
  std::vector<double> sorted = ms;
  std::sort(sorted.begin(), sorted.end());
  double total = 0;
  for (double m : ms) total += m;
  std::cout << "amvs infer summary\n";
  if (network) {
    std::cout << "  checkpoint: " << o.checkpoint << " (D trained " << info.config.num_depths
              << ", " << info.config.input_width << "x" << info.config.input_height << ")\n";
  } else {
    std::cout << "  method: plane-sweep stereo, " << o.method << " cost, " << o.window << "x"
              << o.window << " window, winner-take-all\n";
  }
  std::cout
            << "  reference views: " << ms.size() << " in " << pairs.size() << " scene(s)\n"
            << "  ms per view: median " << (sorted.empty() ? 0 : sorted[sorted.size() / 2])
            << ", mean " << (ms.empty() ? 0 : total / ms.size()) << " (first includes warm-up)\n"
            << "  peak memory: " << PeakRssMiB() << " MiB resident\n"
            << "  output: " << o.out << "/<scene>/{depth_est,confidence}/<id>.pfm, "
            << "{depth_vis,confidence_vis}/<id>.png, cams/, images/, pair.txt\n";
}

void AddInferCommand(CLI::App& parent) {
  auto opts = std::make_shared<InferOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "infer", "Predict depth and confidence for every reference view of a dataset");
  cmd->footer(std::string("Writes OUT/<scene>/depth_est/<id>.pfm and confidence/<id>.pfm (at 1/4 "
                          "of the network input size), colour-mapped PNGs, the network-size "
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
  cmd->add_option("--max-width", opts->max_width, "Scale inputs down to at most this width");
  cmd->add_option("--max-height", opts->max_height, "Scale inputs down to at most this height");
  cmd->add_option("--limit", opts->limit, "Only the first K reference views");
  cmd->add_flag("--no-images", opts->no_images, "Do not write the images/ folder");
  cmd->add_option("--path", opts->path,
                  "fast (BatchNorm folded into the convolutions) | reference (the plain forward "
                  "pass); the same depth within 1e-4 of the depth range")
      ->check(CLI::IsMember({"fast", "reference"}))
      ->capture_default_str();
  cmd->add_option("--method", opts->method,
                  "network (the checkpoint) | zncc | sad: classical plane-sweep stereo over the "
                  "same depth hypotheses, winner-take-all, no training")
      ->capture_default_str();
  cmd->add_option("--window", opts->window, "zncc / sad: matching window side (odd)")
      ->capture_default_str();
  cmd->callback([opts]() { Run(*opts); });
}

const CommandRegistration kRegistration(30, AddInferCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
