// Checkpoints: one file holds every parameter and BatchNorm buffer of an AdaptiveMvsNet plus
// what is needed to rebuild it (MvsNetConfig, format version). Saving is atomic.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "adaptive_mvs/model/mvs_net.h"

namespace torch::serialize {
class OutputArchive;
}

namespace adaptive_mvs {

// Writes a LibTorch archive atomically: serialised in memory first, so that a full disk or a
// failing write is an InputError naming `path` (the previous file unchanged, no temporary
// left), not an exception out of LibTorch's zip writer.
void SaveArchiveAtomically(torch::serialize::OutputArchive& archive, const std::string& path);

// 1: MVSNet + confidence net; 2: with the refinement (MvsNetConfig::refine, "refine." tensors).
constexpr int64_t kCheckpointFormatVersion = 2;

struct CheckpointInfo {
  int64_t format_version = kCheckpointFormatVersion;
  MvsNetConfig config;
  std::string description;  // free text: how the weights were made (shown by tools)
  int64_t step = 0;         // training step they come from
  // Learned inner-loop rates (meta-learning with learned rates, TrainConfig::meta_learn_rates):
  // one SGD step size per parameter tensor, by its dotted name. Empty: none were learned. The
  // online adapter's "meta_sgd" optimiser steps each tensor at its rate.
  std::map<std::string, double> inner_rates;
  // Set by LoadCheckpoint: tensors whose checksum (written by SaveCheckpoint) was verified; 0
  // for a file written without checksums.
  int64_t verified_tensors = 0;
};

// Why a checkpoint with this configuration could not be read back (the rules every loader
// applies), or nothing: `field` is num_depths, depth_sampling, depth_range, input_size or
// confidence_hidden_channels, `message` says what is wrong.
struct CheckpointConfigIssue {
  std::string field;
  std::string message;
};
std::optional<CheckpointConfigIssue> CheckpointConfigProblem(const MvsNetConfig& config);

// Writes model weights and info atomically (temporary file, then rename). Throws InputError,
// writing nothing, when info.config could not be read back (CheckpointConfigProblem).
void SaveCheckpoint(const std::string& path, AdaptiveMvsNetImpl& model, const CheckpointInfo& info);

// Reads only the info (cheap: no model is built).
CheckpointInfo ReadCheckpointInfo(const std::string& path);

// Builds the model a checkpoint describes and loads its weights, on `device`.
AdaptiveMvsNet LoadCheckpoint(const std::string& path, const torch::Device& device,
                              CheckpointInfo* info = nullptr);

// Copies named tensors into the model. Every model tensor must be present with its shape,
// except those whose name starts with one of `optional_prefixes` (they keep their values);
// names not in the model must be listed in `ignored_prefixes`. Otherwise InputError naming
// `source` and every missing, unexpected and mis-shaped tensor.
void LoadNamedTensors(const std::map<std::string, torch::Tensor>& tensors,
                      AdaptiveMvsNetImpl& model, const std::string& source,
                      const std::vector<std::string>& optional_prefixes = {},
                      const std::vector<std::string>& ignored_prefixes = {});

// All parameters and buffers by their dotted names.
std::map<std::string, torch::Tensor> NamedTensors(AdaptiveMvsNetImpl& model);

// Reads a state dict saved from Python with torch.save (zip format) as {name: tensor},
// stripping a "module." prefix (DataParallel). Throws InputError naming the file.
std::map<std::string, torch::Tensor> ReadPythonStateDict(const std::string& path);

}  // namespace adaptive_mvs
