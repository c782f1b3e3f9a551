// `amvs train`: supervised, self-supervised, meta (first-order MAML) and fine-tuning runs.
#include <torch/utils.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/distributed.h"
#include "adaptive_mvs/learn/trainer.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "commands.h"
#include "runtime_options.h"

namespace adaptive_mvs::tools {
namespace {

std::atomic<bool> g_stop{false};

extern "C" void OnInterrupt(int) {
  g_stop.store(true);
  std::signal(SIGINT, SIG_DFL);  // a second Ctrl-C ends the program at once
}

struct TrainArgs {
  std::vector<std::string> train, val;
  std::string out, config_file, init, description;
  bool resume = false;
  bool print_config = false;
  std::map<std::string, std::string> overrides;  // field name -> text from the command line
  // Several processes: flags given here win over the environment (RANK, WORLD_SIZE, ...).
  int dist_rank = -1, dist_world_size = -1, dist_port = -1;
  std::string dist_addr;
  double dist_timeout = 300;
};

std::string FlagName(const std::string& field) {
  std::string s = field;
  for (char& c : s) c = (c == '_') ? '-' : c;
  return "--" + s;
}

const char* kFooter =
    R"(Data: --train / --val take dataset folders, optionally prefixed with their format
(dtu-train:/data/dtu, blendedmvs:/data/bmvs, rgbd:/data/7scenes/redkitchen, colmap:..., or a
folder of rendered scans from `amvs render`); give --train several times to mix domains. In
meta mode each scene is a task: every --meta-outer-every-th reference of a scene is the outer
(L_sup) example, the others the inner (L_self) examples.

Configuration: defaults (the paper's values where it gives one) < --config FILE.yaml < flags.
`amvs train --print-config` prints every field; the run writes the effective config.yaml.

Outputs in --out: config.yaml, train.csv (per step), val.csv (per validation), model_last.pt,
model_best.pt (lowest validation AbsRel), train_state.pt (weights + optimiser + step + RNG, for
--resume), summary.json. Ctrl-C writes train_state.pt and model_last.pt, then stops; a second
Ctrl-C stops at once. Plot with: /usr/bin/python3 scripts/plot_training.py RUN_DIR

Several processes (data-parallel; docs/TRAINING.md): each process is started with the same
command line and RANK, WORLD_SIZE, MASTER_ADDR, MASTER_PORT in its environment (as torchrun sets
them; under srun SLURM_PROCID and SLURM_NTASKS stand for RANK and WORLD_SIZE) or the --dist-*
flags. Each takes its share of every step (sup/self/finetune: --accumulate passes, meta:
--meta-batch tasks) and the gradients are averaged: N processes train as one with N times the
accumulate (meta_batch). Rank 0 writes the files; --out must be one folder that all can read
(for --resume). scripts/train_distributed.sh starts N local processes.

Examples:
  amvs render --domain all --scenes 4 --views 16 --width 320 --height 256 --out data/syn
  amvs train --mode sup  --train data/syn/object-turntable --val data/syn/indoor-room --out runs/sup
  amvs train --mode meta --train data/syn/object-turntable --train data/syn/indoor-room \
             --iterations 2000 --out runs/meta
  amvs train --mode finetune --init runs/meta/model_best.pt --train rgbd:/data/redkitchen \
             --lr 1e-5 --iterations 200 --out runs/ft
  amvs train --mode meta ... --out runs/meta --resume        (continue where it stopped))";

// Defaults < the resumed run's config.yaml < --config FILE < flags; validated.
TrainConfig EffectiveConfig(const TrainArgs& a) {
  TrainConfig config;
  namespace fs = std::filesystem;
  // A resumed run continues with the settings it was started with, unless overridden again.
  const std::string run_config = (fs::path(a.out) / "config.yaml").string();
  if (a.resume && !a.out.empty() && fs::exists(run_config))
    LoadTrainConfigYaml(run_config, &config);
  if (!a.config_file.empty()) LoadTrainConfigYaml(a.config_file, &config);
  for (const auto& field : TrainConfigFields()) {
    auto it = a.overrides.find(field.name);
    if (it == a.overrides.end()) continue;
    try {
      field.set(config, it->second);
    } catch (const InputError& e) {
      throw InputError(FlagName(field.name), e.what());
    }
  }
  config.Validate();
  return config;
}

// The data, the run folder and the starting weights a run needs.
void ValidateRunArgs(const TrainArgs& a, const TrainConfig& config) {
  namespace fs = std::filesystem;
  if (a.train.empty()) throw InputError("--train", "no training data given (see --help)");
  if (a.out.empty()) throw InputError("--out", "no output folder given (see --help)");
  if (!a.resume && fs::exists(fs::path(a.out) / "train_state.pt")) {
    throw InputError(a.out,
                     "holds a training run already (train_state.pt); continue it with "
                     "--resume, or choose another --out (its logs would be mixed)");
  }
  if (config.mode == TrainMode::kFinetune && a.init.empty() && !a.resume) {
    throw InputError("--init",
                     "fine-tuning starts from trained weights: give --init "
                     "CHECKPOINT (e.g. models/adaptive_mvs_meta.pt)");
  }
}

// The environment's process group (RANK, WORLD_SIZE, ...), the --dist-* flags winning.
DistributedOptions DistributedOptionsFromArgs(const TrainArgs& a) {
  DistributedOptions dist_options;
  try {
    dist_options = DistributedOptionsFromEnvironment();
    if (a.dist_world_size >= 0) dist_options.world_size = a.dist_world_size;
    if (a.dist_rank >= 0) dist_options.rank = a.dist_rank;
    if (!a.dist_addr.empty()) dist_options.master_addr = a.dist_addr;
    if (a.dist_port >= 0) dist_options.master_port = a.dist_port;
    dist_options.timeout_seconds = a.dist_timeout;
    dist_options.Validate();
  } catch (const std::invalid_argument& e) {
    throw InputError("distributed training", std::string(e.what()) +
                                                 " (set by RANK, WORLD_SIZE, MASTER_ADDR, "
                                                 "MASTER_PORT or the --dist-* flags)");
  }
  return dist_options;
}

// Fine-tuning or continuing from weights keeps their depth hypotheses and input size unless
// these are set (in --config or as flags): the network was trained with them. Returns the
// weights' checkpoint info.
CheckpointInfo AdoptInitSettings(const std::string& init, TrainConfig* config) {
  const CheckpointInfo init_info = ReadCheckpointInfo(init);
  const TrainConfig defaults;
  const MvsNetConfig& c = init_info.config;
  auto untouched = [&](const std::string& name) {
    for (const auto& f : TrainConfigFields()) {
      if (f.name == name) return f.get(*config) == f.get(defaults);
    }
    return false;
  };
  if (untouched("num_depths")) config->num_depths = c.num_depths;
  if (untouched("depth_sampling")) config->depth_sampling = ToString(c.depth_sampling);
  const bool range_untouched = untouched("depth_min") && untouched("depth_max");
  if (range_untouched) {
    config->depth_min = c.depth_min;
    config->depth_max = c.depth_max;
  }
  if (untouched("width") && untouched("height")) {
    config->width = c.input_width;
    config->height = c.input_height;
  }
  // Weights trained on each sample's own range keep training so (their range is the outer one).
  if (untouched("per_sample_range") && range_untouched) {
    config->per_sample_range = c.per_sample_range;
  }
  config->refine = config->refine || c.refine;  // refined weights stay refined
  config->Validate();
  return init_info;
}

MvsNetConfig NetworkConfig(const TrainConfig& config) {
  MvsNetConfig net;
  net.num_depths = config.num_depths;
  net.depth_sampling = config.depth_sampling_enum();
  // 0..0 records "the range of each sample", so that fine-tuning from these weights keeps it.
  net.depth_min = config.depth_min;
  net.depth_max = config.depth_max;
  net.input_width = config.width > 0 ? config.width : net.input_width;
  net.input_height = config.height > 0 ? config.height : net.input_height;
  net.refine = config.refine;
  net.per_sample_range = config.per_sample_range;
  return net;
}

// The network, seeded by config.seed, with the --init weights loaded when given; sets
// *description to what the checkpoints will say of it.
AdaptiveMvsNet MakeModel(const TrainArgs& a, const TrainConfig& config, std::string* description) {
  const MvsNetConfig net = NetworkConfig(config);
  torch::manual_seed(config.seed);
  AdaptiveMvsNet model(net);
  *description = a.description;
  if (a.init.empty()) return model;
  CheckpointInfo info;
  AdaptiveMvsNet start = LoadCheckpoint(a.init, torch::kCPU, &info);
  // Weights without the refinement get the fresh (zero-initialised) one of `model`.
  LoadNamedTensors(
      NamedTensors(*start), *model, a.init,
      info.config.refine ? std::vector<std::string>{} : std::vector<std::string>{"refine."});
  if (description->empty()) *description = "from " + a.init + " (" + info.description + ")";
  if (net.refine && !info.config.refine) {
    *description += " + a new half-resolution refinement";
    std::cerr << "train: adding a zero-initialised refinement to the weights of " << a.init << "\n";
  }
  return model;
}

void PrintRunLine(const TrainConfig& config, const torch::Device& device, const Distributed* dist) {
  std::cerr << "train: mode " << TrainModeName(config.mode) << ", device " << device << ", "
            << at::get_num_threads() << " thread(s), lr " << config.effective_lr();
  if (dist) {
    std::cerr << ", process " << dist->rank() << " of " << dist->world_size()
              << " (step = " << dist->world_size() << " x "
              << (config.mode == TrainMode::kMeta
                      ? "meta_batch " + std::to_string(config.meta_batch)
                      : "accumulate " + std::to_string(config.accumulate))
              << ")";
  }
  std::cerr << "\n";
}

// A step that cannot fit in memory is refused with the figures, not by LibTorch (CPU): at the
// crop or image size, else at each training dataset's own size.
void RequireStepMemory(const TrainConfig& config, TrainingData& train) {
  auto require = [&](int w, int h, const std::string& where) {
    RequireMemory(
        TrainStepBytesEstimate(w, h, config.num_depths, config.num_sources, config.batch_size),
        "a training step on " + where + " (" + std::to_string(config.batch_size) + " x " +
            std::to_string(w) + "x" + std::to_string(h) + ", D = " +
            std::to_string(config.num_depths) + ", N = " + std::to_string(config.num_sources) + ")",
        "--batch-size",
        "lower --batch-size, --num-depths or the size (--crop-width/--crop-height, "
        "--width/--height)");
  };
  if (config.crop_width > 0) {
    require(config.crop_width, config.crop_height, "crops");
  } else if (config.width > 0) {
    require(config.width, config.height, "images");
  } else {
    std::vector<bool> seen(train.num_datasets(), false);
    for (size_t i = 0; i < train.size(); ++i) {
      const size_t d = train.dataset_of(i);
      if (seen[d]) continue;
      seen[d] = true;
      const torch::Tensor images = train.Get(i).input.images;
      require(static_cast<int>(images.size(-1)), static_cast<int>(images.size(-2)),
              train.dataset_name(d) + "'s images");
    }
  }
}

// --resume on every process, or on none: one that cannot must not leave the others waiting.
void ResumeEveryProcess(Trainer& trainer, Distributed* dist) {
  bool failed = false;
  std::string why;
  try {
    trainer.Resume();
  } catch (const std::exception& e) {
    if (!dist) throw;
    failed = true;
    why = e.what();
  }
  if (dist && dist->Any(failed)) {
    if (failed) throw InputError("--resume", why);
    throw InputError("--resume",
                     "another process could not resume (see its output); every "
                     "process reads train_state.pt from the same --out");
  }
  std::cerr << "resumed at step " << trainer.step() << "\n";
}

// Trains until the last step or Ctrl-C / SIGTERM (the run saves its state, then stops).
ValidationResult RunInterruptibly(Trainer& trainer) {
  g_stop.store(false);
  std::signal(SIGINT, OnInterrupt);
  std::signal(SIGTERM, OnInterrupt);
  const ValidationResult last = trainer.Run(&g_stop);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  return last;
}

void PrintSummary(const TrainArgs& a, const TrainConfig& config, const Trainer& trainer,
                  const ValidationResult& last) {
  std::cout << "amvs train summary\n"
            << "  mode: " << TrainModeName(config.mode) << ", steps done: " << trainer.step()
            << " of " << config.iterations << "\n";
  if (last.samples > 0) std::cout << "  last validation: " << FormatValidation(last) << "\n";
  // Only what this run wrote: no validation (--val-every 0) writes no val.csv or model_best.pt.
  std::string outputs = "model_last.pt";
  for (const char* file : {"model_best.pt", "train.csv", "val.csv", "val_sources.csv"}) {
    if (std::filesystem::exists(std::filesystem::path(a.out) / file))
      outputs += std::string(", ") + file;
  }
  std::cout << "  outputs: " << a.out << "/{" << outputs << ", summary.json}\n";
}

void Run(TrainArgs& a) {
  TrainConfig config = EffectiveConfig(a);
  if (a.print_config) {
    std::cout << TrainConfigToYaml(config);
    return;
  }
  ValidateRunArgs(a, config);
  const DistributedOptions dist_options = DistributedOptionsFromArgs(a);
  RuntimeOptions runtime;
  runtime.device = config.device;
  runtime.threads = config.threads;
  const torch::Device device = ApplyRuntimeOptions(runtime);
  std::unique_ptr<Distributed> dist;
  if (dist_options.enabled()) {
    std::cerr << "train: process " << dist_options.rank << " of " << dist_options.world_size
              << ", joining the rendezvous at " << dist_options.master_addr << ":"
              << dist_options.master_port << "\n";
    dist = Distributed::Connect(dist_options);
  }
  const bool root = !dist || dist->is_root();
  const CheckpointInfo init_info =
      a.init.empty() ? CheckpointInfo{} : AdoptInitSettings(a.init, &config);
  std::string description;
  AdaptiveMvsNet model = MakeModel(a, config, &description);
  model->to(device);
  PrintRunLine(config, device, dist.get());
  TrainingData train(a.train, config, device);
  if (root) std::cerr << "training data:\n" << train.Describe() << "\n";
  if (device.is_cpu()) RequireStepMemory(config, train);
  std::unique_ptr<TrainingData> val;
  if (!a.val.empty()) {
    val = std::make_unique<TrainingData>(a.val, config, device);
    if (root) std::cerr << "validation data:\n" << val->Describe() << "\n";
  }
  Trainer trainer(config, model, &train, val.get(), a.out, description, dist.get());
  if (!init_info.inner_rates.empty()) {  // a resume below replaces learned ones with its own
    const size_t applied = trainer.SetInnerRates(init_info.inner_rates, a.init);
    if (root) {
      std::cerr << "train: " << init_info.inner_rates.size() << " learned inner rates in " << a.init
                << ": "
                << (config.meta_learn_rates ? std::to_string(applied) + " start this run's"
                                            : std::string("carried into this run's checkpoints"))
                << "\n";
    }
  }
  if (a.resume) ResumeEveryProcess(trainer, dist.get());
  const ValidationResult last = RunInterruptibly(trainer);
  // Stopped before the end: by Ctrl-C or SIGTERM here or, with several processes, on another.
  const bool stopped = trainer.step() < config.iterations;
  if (!root) {
    if (stopped) std::exit(130);
    return;
  }
  PrintSummary(a, config, trainer, last);
  if (stopped) {
    std::cout.flush();
    std::exit(130);  // the shell's code for "stopped by Ctrl-C"; everything is saved
  }
}

CommandRegistration registration(40, [](CLI::App& parent) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* cmd = parent.add_subcommand(
      "train",
      "Train the network: supervised, self-supervised, meta-learning (FOMAML) or "
      "fine-tuning");
  cmd->footer(kFooter);
  cmd->add_option("--train", args->train, "Training dataset folder(s), [FORMAT:]PATH");
  cmd->add_option("--val", args->val, "Validation dataset folder(s) with ground truth");
  cmd->add_option("-o,--out", args->out, "Run folder (created)");
  cmd->add_option("-c,--config", args->config_file, "YAML file of config fields")
      ->check(CLI::ExistingFile);
  cmd->add_option("--init", args->init, "Start from these weights (finetune: required)");
  cmd->add_option("--description", args->description, "Free text stored in the checkpoints");
  cmd->add_flag("--resume", args->resume, "Continue the run in --out from its train_state.pt");
  cmd->add_flag("--print-config", args->print_config, "Print the effective config and exit");
  cmd->add_option("--dist-rank", args->dist_rank,
                  "Several processes: this one's rank, 0..N-1 (default: $RANK or $SLURM_PROCID)");
  cmd->add_option("--dist-world-size", args->dist_world_size,
                  "Several processes: how many (default: $WORLD_SIZE or $SLURM_NTASKS, else 1)");
  cmd->add_option("--dist-addr", args->dist_addr,
                  "Several processes: rank 0's host (default: $MASTER_ADDR or 127.0.0.1)");
  cmd->add_option("--dist-port", args->dist_port,
                  "Several processes: rank 0's rendezvous port (default: $MASTER_PORT or 29500)");
  cmd->add_option("--dist-timeout", args->dist_timeout,
                  "Several processes: seconds to wait for the others before failing")
      ->capture_default_str();
  for (const auto& field : TrainConfigFields()) {
    cmd->add_option_function<std::string>(
           FlagName(field.name),
           [args, name = field.name](const std::string& v) { args->overrides[name] = v; },
           field.help)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);  // the last one given wins
  }
  cmd->callback([args] { Run(*args); });
});

}  // namespace
}  // namespace adaptive_mvs::tools
