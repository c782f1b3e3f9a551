#include "adaptive_mvs/model/checkpoint.h"

#include <ATen/ATen.h>
#include <torch/serialize.h>
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

// Archive keys cannot hold dots (they name nested archives), so names are stored with "__".
constexpr const char* kTensorPrefix = "t__";
constexpr const char* kMetaPrefix = "meta_";

std::string ToKey(const std::string& name) {
  std::string key = kTensorPrefix;
  for (char c : name) {
    if (c == '.') {
      key += "__";
    } else {
      key += c;
    }
  }
  return key;
}

std::string FromKey(const std::string& key) {
  std::string name;
  for (size_t i = std::string(kTensorPrefix).size(); i < key.size(); ++i) {
    if (key[i] == '_' && i + 1 < key.size() && key[i + 1] == '_') {
      name += '.';
      ++i;
    } else {
      name += key[i];
    }
  }
  return name;
}

// FNV-1a (64 bit) of a tensor's bytes (contiguous, on the CPU), as 16 hex digits.
std::string TensorChecksum(const torch::Tensor& tensor) {
  const torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
  const auto* bytes = static_cast<const unsigned char*>(t.data_ptr());
  const size_t n = t.numel() * t.element_size();
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= bytes[i];
    h *= 1099511628211ull;
  }
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

bool StartsWithAny(const std::string& s, const std::vector<std::string>& prefixes) {
  for (const auto& p : prefixes) {
    if (s.rfind(p, 0) == 0) return true;
  }
  return false;
}

void OpenArchive(const std::string& path, torch::serialize::InputArchive& archive) {
  std::ifstream probe(path, std::ios::binary);
  if (!probe) throw InputError(path, "cannot open checkpoint (missing or unreadable)");
  try {
    archive.load_from(path);
  } catch (const c10::Error& e) {
    throw InputError(path,
                     "not a readable adaptive_mvs checkpoint (corrupt, truncated or of "
                     "another format; convert MVSNet_pytorch .ckpt files with "
                     "scripts/import_mvsnet_pytorch.py)");
  }
}

int64_t ReadInt(torch::serialize::InputArchive& a, const std::string& key,
                const std::string& path) {
  c10::IValue v;
  if (!a.try_read(std::string(kMetaPrefix) + key, v) || !v.isInt()) {
    throw InputError(path, "checkpoint lacks its '" + key + "' entry: not written by adaptive_mvs");
  }
  return v.toInt();
}

double ReadDouble(torch::serialize::InputArchive& a, const std::string& key,
                  const std::string& path) {
  c10::IValue v;
  if (!a.try_read(std::string(kMetaPrefix) + key, v) || !v.isDouble()) {
    throw InputError(path, "checkpoint lacks its '" + key + "' entry: not written by adaptive_mvs");
  }
  return v.toDouble();
}

CheckpointInfo ReadInfo(torch::serialize::InputArchive& a, const std::string& path) {
  CheckpointInfo info;
  info.format_version = ReadInt(a, "format_version", path);
  if (info.format_version > kCheckpointFormatVersion) {
    throw InputError(path, "checkpoint format " + std::to_string(info.format_version) +
                               " is newer than this build understands (" +
                               std::to_string(kCheckpointFormatVersion) + "); update adaptive_mvs");
  }
  info.config.num_depths = static_cast<int>(ReadInt(a, "num_depths", path));
  info.config.depth_sampling = static_cast<DepthSampling>(ReadInt(a, "depth_sampling", path));
  info.config.depth_min = ReadDouble(a, "depth_min", path);
  info.config.depth_max = ReadDouble(a, "depth_max", path);
  info.config.input_width = static_cast<int>(ReadInt(a, "input_width", path));
  info.config.input_height = static_cast<int>(ReadInt(a, "input_height", path));
  info.config.confidence_hidden_channels =
      static_cast<int>(ReadInt(a, "confidence_hidden_channels", path));
  info.step = ReadInt(a, "step", path);
  // The metadata rebuilds the network: values it cannot be built from are named here, not
  // left to fail deep in LibTorch.
  auto bad = [&](const std::string& what) {
    throw InputError(path, "checkpoint metadata: " + what +
                               " (a corrupt or hand-edited file; use another checkpoint)");
  };
  if (const auto problem = CheckpointConfigProblem(info.config)) bad(problem->message);
  c10::IValue refine;  // absent in checkpoints written before the refinement existed
  info.config.refine = a.try_read(std::string(kMetaPrefix) + "refine", refine) && refine.isInt() &&
                       refine.toInt() != 0;
  c10::IValue per_sample;  // absent in checkpoints trained at one fixed range
  info.config.per_sample_range =
      a.try_read(std::string(kMetaPrefix) + "per_sample_range", per_sample) && per_sample.isInt() &&
      per_sample.toInt() != 0;
  c10::IValue d;
  if (a.try_read(std::string(kMetaPrefix) + "description", d) && d.isString()) {
    info.description = d.toStringRef();
  }
  c10::IValue rate_names;  // absent unless the inner rates were learned
  if (a.try_read(std::string(kMetaPrefix) + "inner_rate_names", rate_names)) {
    torch::Tensor rates;
    if (!rate_names.isString() ||
        !a.try_read(std::string(kMetaPrefix) + "inner_rates", rates, /*is_buffer=*/true)) {
      bad("learned inner rates without their values");
    }
    std::vector<std::string> names;
    std::istringstream lines(rate_names.toStringRef());
    for (std::string line; std::getline(lines, line);) {
      if (!line.empty()) names.push_back(line);
    }
    rates = rates.to(at::kDouble).contiguous().view({-1});
    if (static_cast<int64_t>(names.size()) != rates.numel()) {
      bad(std::to_string(names.size()) + " inner rate names for " + std::to_string(rates.numel()) +
          " rates");
    }
    const double* r = rates.data_ptr<double>();
    for (size_t i = 0; i < names.size(); ++i) {
      if (!(std::isfinite(r[i]) && r[i] > 0 && r[i] < 1)) {
        std::ostringstream s;
        s << "inner rate of '" << names[i] << "' is " << r[i] << ", not in (0, 1)";
        bad(s.str());
      }
      info.inner_rates[names[i]] = r[i];
    }
  }
  return info;
}

// Compares every tensor with the checksum written beside it (checkpoints written without
// checksums are read as they are: *info's verified_tensors stays 0).
void VerifyChecksums(torch::serialize::InputArchive& archive,
                     const std::map<std::string, torch::Tensor>& tensors, const std::string& path,
                     CheckpointInfo* info) {
  c10::IValue text;
  if (!archive.try_read(std::string(kMetaPrefix) + "tensor_checksums", text)) return;
  if (!text.isString()) {
    throw InputError(path,
                     "checkpoint metadata: tensor_checksums is not text (a corrupt or "
                     "hand-edited file; use another checkpoint)");
  }
  std::istringstream lines(text.toStringRef());
  int64_t verified = 0;
  for (std::string line; std::getline(lines, line);) {
    const size_t space = line.rfind(' ');
    if (line.empty() || space == std::string::npos) continue;
    const std::string name = line.substr(0, space), expected = line.substr(space + 1);
    const auto it = tensors.find(name);
    if (it == tensors.end()) {
      throw InputError(path, "tensor '" + name +
                                 "' has a checksum but is not in the file: the checkpoint is "
                                 "damaged (a bad copy or disk?); use another copy of the weights");
    }
    if (TensorChecksum(it->second) != expected) {
      throw InputError(path, "tensor '" + name +
                                 "' does not match the checksum written with it: the checkpoint "
                                 "is damaged (a bad copy or disk?); use another copy of the "
                                 "weights");
    }
    ++verified;
  }
  if (info) info->verified_tensors = verified;
}

}  // namespace

std::optional<CheckpointConfigIssue> CheckpointConfigProblem(const MvsNetConfig& c) {
  if (c.num_depths < 8 || c.num_depths % 8 != 0 || c.num_depths > 4096) {
    return CheckpointConfigIssue{"num_depths", "num_depths " + std::to_string(c.num_depths) +
                                                   " is not a multiple of 8 in 8..4096"};
  }
  if (c.depth_sampling != DepthSampling::kUniformDepth &&
      c.depth_sampling != DepthSampling::kUniformInverseDepth) {
    return CheckpointConfigIssue{
        "depth_sampling",
        "depth_sampling " + std::to_string(static_cast<int>(c.depth_sampling)) + " is unknown"};
  }
  if (!(std::isfinite(c.depth_min) && std::isfinite(c.depth_max) && c.depth_min >= 0 &&
        (c.depth_max == 0 ? c.depth_min == 0 : c.depth_max > c.depth_min))) {
    std::ostringstream s;
    s << "depth range " << c.depth_min << ".." << c.depth_max
      << " is not 0..0 or finite with 0 <= min < max";
    return CheckpointConfigIssue{"depth_range", s.str()};
  }
  if (c.input_width <= 0 || c.input_height <= 0 || c.input_width % 32 != 0 ||
      c.input_height % 32 != 0 || c.input_width > 16384 || c.input_height > 16384) {
    return CheckpointConfigIssue{"input_size", "input size " + std::to_string(c.input_width) + "x" +
                                                   std::to_string(c.input_height) +
                                                   " is not a positive multiple of 32 (at most "
                                                   "16384)"};
  }
  if (c.confidence_hidden_channels < 1 || c.confidence_hidden_channels > 1024) {
    return CheckpointConfigIssue{"confidence_hidden_channels",
                                 "confidence_hidden_channels " +
                                     std::to_string(c.confidence_hidden_channels) +
                                     " is not in 1..1024"};
  }
  return std::nullopt;
}

std::map<std::string, torch::Tensor> NamedTensors(AdaptiveMvsNetImpl& model) {
  std::map<std::string, torch::Tensor> named;
  for (const auto& p : model.named_parameters(true)) named[p.key()] = p.value();
  for (const auto& b : model.named_buffers(true)) named[b.key()] = b.value();
  return named;
}

void SaveCheckpoint(const std::string& path, AdaptiveMvsNetImpl& model,
                    const CheckpointInfo& info) {
  // A file every loader would refuse is not written.
  if (const auto problem = CheckpointConfigProblem(info.config)) {
    throw InputError(path, "not written: " + problem->message + ", which no loader accepts");
  }
  torch::serialize::OutputArchive archive;
  // From the model, not info.config: what the file holds is what the tensors are.
  const bool refine = static_cast<bool>(model.refine);
  auto meta = [&](const std::string& key, const c10::IValue& v) {
    archive.write(std::string(kMetaPrefix) + key, v);
  };
  // Format 2 adds the refinement; checkpoints without it stay format 1, which older builds
  // read, while a refined one tells an older build to update rather than list its tensors.
  meta("format_version", refine ? kCheckpointFormatVersion : int64_t{1});
  meta("num_depths", static_cast<int64_t>(info.config.num_depths));
  meta("depth_sampling", static_cast<int64_t>(info.config.depth_sampling));
  meta("depth_min", info.config.depth_min);
  meta("depth_max", info.config.depth_max);
  meta("input_width", static_cast<int64_t>(info.config.input_width));
  meta("input_height", static_cast<int64_t>(info.config.input_height));
  meta("confidence_hidden_channels", static_cast<int64_t>(info.config.confidence_hidden_channels));
  meta("refine", static_cast<int64_t>(refine ? 1 : 0));
  if (info.config.per_sample_range) meta("per_sample_range", int64_t{1});
  meta("step", info.step);
  meta("description", info.description);
  if (!info.inner_rates.empty()) {
    std::string names;
    std::vector<double> rates;
    for (const auto& [name, rate] : info.inner_rates) {
      if (!(std::isfinite(rate) && rate > 0 && rate < 1)) {  // what reading would refuse
        std::ostringstream s;
        s << "inner rate of '" << name << "' is " << rate << ", not in (0, 1): not saved";
        throw InputError(path, s.str());
      }
      names += name + "\n";
      rates.push_back(rate);
    }
    meta("inner_rate_names", names);
    archive.write(std::string(kMetaPrefix) + "inner_rates",
                  at::tensor(c10::ArrayRef<double>(rates)), /*is_buffer=*/true);
  }
  // A checksum of every tensor ("name hex" lines): a file damaged after it was written (a bad
  // copy, a failing disk) is refused at load instead of giving wrong depth.
  std::string checksums;
  for (const auto& [name, tensor] : NamedTensors(model)) {
    const torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
    archive.write(ToKey(name), t, /*is_buffer=*/true);
    checksums += name + " " + TensorChecksum(t) + "\n";
  }
  meta("tensor_checksums", checksums);
  SaveArchiveAtomically(archive, path);
}

void SaveArchiveAtomically(torch::serialize::OutputArchive& archive, const std::string& path) {
  std::ostringstream bytes(std::ios::binary);
  archive.save_to(bytes);
  const std::string data = bytes.str();
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.write(data.data(), static_cast<std::streamsize>(data.size()));
  });
}

CheckpointInfo ReadCheckpointInfo(const std::string& path) {
  torch::serialize::InputArchive archive;
  OpenArchive(path, archive);
  return ReadInfo(archive, path);
}

void LoadNamedTensors(const std::map<std::string, torch::Tensor>& tensors,
                      AdaptiveMvsNetImpl& model, const std::string& source,
                      const std::vector<std::string>& optional_prefixes,
                      const std::vector<std::string>& ignored_prefixes) {
  const auto target = NamedTensors(model);
  std::vector<std::string> missing, unexpected, misshaped;
  for (const auto& [name, t] : target) {
    auto it = tensors.find(name);
    if (it == tensors.end()) {
      if (!StartsWithAny(name, optional_prefixes)) missing.push_back(name);
    } else if (it->second.sizes() != t.sizes()) {
      std::ostringstream s;
      s << name << " (file " << it->second.sizes() << ", model " << t.sizes() << ")";
      misshaped.push_back(s.str());
    } else if (it->second.is_floating_point() && !at::isfinite(it->second).all().item<bool>()) {
      throw InputError(source, "tensor '" + name +
                                   "' holds NaN or Inf values (weights that "
                                   "diverged, or a corrupt file): the network would give NaN "
                                   "depth; use other weights");
    }
  }
  for (const auto& [name, t] : tensors) {
    if (!target.count(name) && !StartsWithAny(name, ignored_prefixes)) unexpected.push_back(name);
  }
  if (!missing.empty() || !unexpected.empty() || !misshaped.empty()) {
    std::ostringstream s;
    s << "weights do not match the network architecture:";
    auto list = [&](const char* what, const std::vector<std::string>& names) {
      if (names.empty()) return;
      s << "\n  " << what << " (" << names.size() << "):";
      for (const auto& n : names) s << " " << n;
    };
    list("missing", missing);
    list("unexpected", unexpected);
    list("mis-shaped", misshaped);
    throw InputError(source, s.str());
  }
  torch::NoGradGuard no_grad;
  for (const auto& [name, t] : target) {
    auto it = tensors.find(name);
    if (it == tensors.end()) continue;
    t.copy_(it->second.to(t.device(), t.scalar_type()));
  }
}

AdaptiveMvsNet LoadCheckpoint(const std::string& path, const torch::Device& device,
                              CheckpointInfo* info_out) {
  torch::serialize::InputArchive archive;
  OpenArchive(path, archive);
  CheckpointInfo info = ReadInfo(archive, path);
  AdaptiveMvsNet model(info.config);
  std::map<std::string, torch::Tensor> tensors;
  for (const std::string& key : archive.keys()) {
    if (key.rfind(kTensorPrefix, 0) != 0) continue;
    torch::Tensor t;
    archive.read(key, t, /*is_buffer=*/true);
    tensors[FromKey(key)] = t;
  }
  VerifyChecksums(archive, tensors, path, &info);
  LoadNamedTensors(tensors, *model, path);
  model->to(device);
  if (info_out) *info_out = info;
  return model;
}

std::map<std::string, torch::Tensor> ReadPythonStateDict(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open state dict (missing or unreadable)");
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  c10::IValue value;
  try {
    value = torch::pickle_load(bytes);
  } catch (const c10::Error& e) {
    const bool zip =
        bytes.size() >= 4 && bytes[0] == 'P' && bytes[1] == 'K' && bytes[2] == 3 && bytes[3] == 4;
    const std::string what = e.what_without_backtrace();
    if (zip && what.find("Unknown opcode for unpickling at 0x73") != std::string::npos) {
      // Python pickles a dict of one entry with SETITEM, which LibTorch's unpickler lacks.
      throw InputError(path,
                       "a dict with a single entry (one tensor, or a wrapper such as "
                       "{'state_dict': ...}), which LibTorch cannot read: a network's state dict "
                       "holds all its tensors (this one has " +
                           std::to_string(NamedTensors(*AdaptiveMvsNet(MvsNetConfig{})).size()) +
                           "); save torch.save(model.state_dict(), path) of the whole network "
                           "and import that");
    }
    if (zip) {  // torch.save's zip format, holding something LibTorch cannot unpickle
      throw InputError(path,
                       "a zip-format torch.save file, but its content cannot be read as a "
                       "state dict (a saved model object or custom classes?): save "
                       "torch.save(model.state_dict(), path) and import that (" +
                           what.substr(0, 200) + ")");
    }
    throw InputError(path,
                     "not a state dict saved by torch.save in zip format (old-format "
                     "files: run scripts/import_mvsnet_pytorch.py, which converts them)");
  }
  if (!value.isGenericDict()) throw InputError(path, "file does not hold a dict of tensors");
  std::map<std::string, torch::Tensor> tensors;
  for (const auto& entry : value.toGenericDict()) {
    if (!entry.key().isString() || !entry.value().isTensor()) {
      throw InputError(path, "state dict entries must map names to tensors");
    }
    std::string name = entry.key().toStringRef();
    if (name.rfind("module.", 0) == 0) name = name.substr(7);
    tensors[name] = entry.value().toTensor();
  }
  return tensors;
}

}  // namespace adaptive_mvs
