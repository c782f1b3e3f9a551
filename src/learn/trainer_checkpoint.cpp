// The trainer's files to continue from: the weights (model_last.pt, model_best.pt) and the
// training state (train_state.pt), written and resumed.
#include <torch/optim/optimizer.h>
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>

#include <filesystem>
#include <map>
#include <sstream>
#include <string>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/learn/trainer.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

std::string ArchiveKey(const std::string& name) {
  std::string key;
  for (char c : name) key += (c == '.') ? std::string("__") : std::string(1, c);
  return key;
}

}  // namespace

void Trainer::SaveModel(const std::string& path) {
  if (!is_root()) return;
  CheckpointInfo info;
  info.config = model_->config();
  info.step = step_;
  info.description = description_ + " | amvs train mode " + TrainModeName(config_.mode) +
                     ", step " + std::to_string(step_);
  info.inner_rates = InnerRates();
  SaveCheckpoint(path, *model_, info);
}

void Trainer::SaveState() {
  if (!is_root()) return;
  torch::serialize::OutputArchive archive, weights, optimizer;
  for (const auto& [name, t] : NamedTensors(*model_)) {
    weights.write(ArchiveKey(name), t.detach().to(torch::kCPU).contiguous(), /*is_buffer=*/true);
  }
  optimizer_->save(optimizer);
  archive.write("model", weights);
  archive.write("optimizer", optimizer);
  if (log_rates_.defined()) {
    torch::serialize::OutputArchive rate_optimizer;
    rate_optimizer_->save(rate_optimizer);
    archive.write("log_inner_rates", log_rates_.detach().clone(), /*is_buffer=*/true);
    archive.write("rate_optimizer", rate_optimizer);
  }
  archive.write("step", c10::IValue(step_));
  std::ostringstream rng;
  rng << rng_;
  archive.write("rng", c10::IValue(rng.str()));
  archive.write("best_abs_rel", c10::IValue(best_abs_rel_));
  archive.write("mode", c10::IValue(TrainModeName(config_.mode)));
  // What summary.json needs to describe the whole run after a resume, not only its last part.
  archive.write("elapsed_seconds", c10::IValue(ElapsedSeconds()));
  archive.write("segments", c10::IValue(segments_));
  archive.write("first_validation", c10::IValue(first_validation_json_));
  SaveArchiveAtomically(archive, (fs::path(out_dir_) / "train_state.pt").string());
  SaveModel((fs::path(out_dir_) / "model_last.pt").string());
}

void Trainer::Resume() {
  const std::string path = (fs::path(out_dir_) / "train_state.pt").string();
  if (!fs::exists(path)) {
    throw InputError(path,
                     "no training state to resume from (a run writes it at every "
                     "checkpoint and on Ctrl-C); start without --resume");
  }
  torch::serialize::InputArchive archive, weights, optimizer;
  try {
    archive.load_from(path);
    c10::IValue mode, step, rng, best;
    if (!archive.try_read("mode", mode) || !archive.try_read("step", step) ||
        !archive.try_read("rng", rng) || !archive.try_read("best_abs_rel", best)) {
      throw InputError(path, "incomplete training state (not written by amvs train)");
    }
    if (mode.toStringRef() != TrainModeName(config_.mode)) {
      throw InputError(path, "was written by a '" + mode.toStringRef() + "' run, this run is '" +
                                 TrainModeName(config_.mode) + "'; use the same --mode");
    }
    archive.read("model", weights);
    std::map<std::string, torch::Tensor> tensors;
    for (const auto& [name, t] : NamedTensors(*model_)) {
      torch::Tensor value;
      weights.read(ArchiveKey(name), value, /*is_buffer=*/true);
      tensors[name] = value;
    }
    LoadNamedTensors(tensors, *model_, path);
    archive.read("optimizer", optimizer);
    optimizer_->load(optimizer);
    torch::Tensor saved_rates;
    torch::serialize::InputArchive rate_optimizer;
    const bool has_rates = archive.try_read("log_inner_rates", saved_rates, /*is_buffer=*/true) &&
                           archive.try_read("rate_optimizer", rate_optimizer);
    if (has_rates != log_rates_.defined()) {
      throw InputError(path, has_rates ? "was written by a run that learns inner rates "
                                         "(--meta-learn-rates true); resume it with the same "
                                         "setting, or its learned rates would be lost"
                                       : "was written by a run without learned inner rates; "
                                         "resume with --meta-learn-rates false, or start this "
                                         "run in another --out");
    }
    if (has_rates) {
      if (saved_rates.numel() != log_rates_.numel()) {
        throw InputError(path, "holds " + std::to_string(saved_rates.numel()) +
                                   " inner rates, this model has " +
                                   std::to_string(log_rates_.numel()) + " inner-loop tensors");
      }
      {
        torch::NoGradGuard no_grad;
        log_rates_.copy_(saved_rates.to(torch::kDouble));
      }
      ClampInnerRates();  // the range may have changed since
      rate_optimizer_->load(rate_optimizer);
    }
    step_ = step.toInt();
    TrimLogsAfterResume();
    std::istringstream r(rng.toStringRef());
    r >> rng_;
    best_abs_rel_ = best.toDouble();
    // Older states lack these: the summary then covers the resumed part only.
    c10::IValue elapsed, segments, first_validation;
    if (archive.try_read("elapsed_seconds", elapsed)) elapsed_before_ = elapsed.toDouble();
    if (archive.try_read("segments", segments)) segments_ = segments.toInt() + 1;
    if (archive.try_read("first_validation", first_validation)) {
      first_validation_json_ = first_validation.toStringRef();
    }
  } catch (const c10::Error& e) {
    throw InputError(path, std::string("unreadable or mismatched training state (") +
                               e.what_without_backtrace() + ")");
  }
}

}  // namespace adaptive_mvs
