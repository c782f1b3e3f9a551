// `amvs import-weights`: turn a state dict saved by PyTorch (names as MVSNet's reference
// implementation) into an adaptive_mvs checkpoint. scripts/import_mvsnet_pytorch.py wraps it
// for the .ckpt files that project's train.py writes.
#include <torch/utils.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "commands.h"

namespace adaptive_mvs::tools {
namespace {

// The options of a checkpoint to be written, checked before any work: a value no loader
// accepts is named as the option it came from.
void CheckCheckpointOptions(const MvsNetConfig& config, const std::string& output) {
  if (output.empty()) throw InputError("output", "give the checkpoint file to write (FILE.pt)");
  if (const auto problem = CheckpointConfigProblem(config)) {
    const std::string option = problem->field == "num_depths"    ? "--num-depths"
                               : problem->field == "depth_range" ? "--depth-min/--depth-max"
                               : problem->field == "input_size"  ? "--width/--height"
                                                                 : problem->field;
    throw InputError(option, problem->message + "; nothing was written");
  }
}

struct ImportOptions {
  std::string input, output;
  MvsNetConfig config;
  std::string depth_sampling = "depth";
};

void Run(ImportOptions& o) {
  o.config.depth_sampling = ParseDepthSampling(o.depth_sampling);
  CheckCheckpointOptions(o.config, o.output);
  std::error_code ec;
  if (std::filesystem::equivalent(o.input, o.output, ec)) {
    throw InputError(o.output,
                     "is the input state dict itself; write the checkpoint to another "
                     "file");
  }
  const auto tensors = ReadPythonStateDict(o.input);
  int ignored = 0;
  for (const auto& [name, t] : tensors) {
    if (name.rfind("refine_network.", 0) == 0) ++ignored;
  }
  AdaptiveMvsNet model(o.config);
  // The confidence net is not part of MVSNet: it keeps its initialisation. The refinement
  // branch is not part of this network.
  LoadNamedTensors(tensors, *model, o.input, {"confidence."}, {"refine_network."});
  CheckpointInfo info;
  info.config = o.config;
  info.description = "imported from " + o.input;
  SaveCheckpoint(o.output, *model, info);
  std::cout << "imported " << tensors.size() - ignored << " tensors from " << o.input;
  if (ignored > 0) std::cout << " (ignored " << ignored << " of the refinement branch)";
  std::cout << "\nconfidence net: freshly initialised\nwrote " << o.output << "\n";
}

void AddImportCommand(CLI::App& parent) {
  auto opts = std::make_shared<ImportOptions>();
  CLI::App* cmd =
      parent.add_subcommand("import-weights",
                            "Convert a PyTorch MVSNet state dict (zip-format torch.save) into a "
                            "checkpoint");
  cmd->footer(
      "For .ckpt files written by MVSNet_pytorch's train.py use\n"
      "  /usr/bin/python3 scripts/import_mvsnet_pytorch.py model.ckpt model.pt\n"
      "which extracts the state dict (also from old-format files) and calls this command.");
  cmd->add_option("input", opts->input, "State dict saved with torch.save (zip format)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("output", opts->output, "Checkpoint to write")->required();
  cmd->add_option("--num-depths", opts->config.num_depths, "D the weights are used with")
      ->capture_default_str();
  cmd->add_option("--depth-sampling", opts->depth_sampling, "depth | inverse_depth")
      ->capture_default_str();
  cmd->add_option("--depth-min", opts->config.depth_min, "Default depth range minimum")
      ->capture_default_str();
  cmd->add_option("--depth-max", opts->config.depth_max, "Default depth range maximum")
      ->capture_default_str();
  cmd->add_option("--width", opts->config.input_width, "Input width the weights expect")
      ->capture_default_str();
  cmd->add_option("--height", opts->config.input_height, "Input height the weights expect")
      ->capture_default_str();
  cmd->callback([opts]() { Run(*opts); });
}

struct InitOptions {
  std::string output;
  MvsNetConfig config;
  std::string depth_sampling = "depth";
  uint64_t seed = 0;
};

void AddInitCommand(CLI::App& parent) {
  auto opts = std::make_shared<InitOptions>();
  CLI::App* cmd = parent.add_subcommand(
      "init-weights",
      "Write a freshly initialised checkpoint (training from scratch, pipeline "
      "checks)");
  cmd->add_option("output", opts->output, "Checkpoint to write")->required();
  cmd->add_option("--num-depths", opts->config.num_depths, "D")->capture_default_str();
  cmd->add_option("--depth-sampling", opts->depth_sampling, "depth | inverse_depth")
      ->capture_default_str();
  cmd->add_option("--seed", opts->seed, "Initialisation seed")->capture_default_str();
  cmd->callback([opts]() {
    opts->config.depth_sampling = ParseDepthSampling(opts->depth_sampling);
    CheckCheckpointOptions(opts->config, opts->output);
    torch::manual_seed(opts->seed);
    AdaptiveMvsNet model(opts->config);
    CheckpointInfo info;
    info.config = opts->config;
    info.description = "random initialisation, seed " + std::to_string(opts->seed);
    SaveCheckpoint(opts->output, *model, info);
    std::cout << "wrote " << opts->output << " (" << info.description << ")\n";
  });
}

const CommandRegistration kRegistration(80, AddImportCommand);
const CommandRegistration kInitRegistration(81, AddInitCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
