// `amvs check FILE...`: is each saved file complete and readable? Checkpoints are loaded into
// the network they describe, training states read record by record, maps, depth maps, logs and
// configs parsed whole. Used after a crash, a full disk or a copy (scripts/crash_safety.sh
// checks every file at a final path with it).
#include <torch/serialize/input-archive.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/model/sample_tensors.h"
#include "commands.h"

namespace adaptive_mvs::tools {
namespace {
namespace fs = std::filesystem;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Every tensor of an archive and its sub-archives, read (LibTorch checks each record's CRC).
int64_t ReadAllRecords(torch::serialize::InputArchive& archive) {
  int64_t n = 0;
  for (const std::string& key : archive.keys()) {
    torch::Tensor t;
    if (archive.try_read(key, t)) {
      if (t.defined()) (void)t.sum().item<double>();
      ++n;
      continue;
    }
    torch::serialize::InputArchive sub;
    if (archive.try_read(key, sub)) {
      n += ReadAllRecords(sub);
      continue;
    }
    c10::IValue v;
    if (archive.try_read(key, v)) ++n;
  }
  return n;
}

// A forward pass on a small made-up window (three views of noise, a short baseline): weights
// that load but compute NaN or Inf (scaled, diverged) fail here instead of in a run.
void CheckForward(AdaptiveMvsNetImpl& model, const CheckpointInfo& info, const std::string& path) {
  const int w = 96, h = 64;
  MultiViewSample s;
  cv::RNG rng(7);
  for (int v = 0; v < 3; ++v) {
    ViewData view;
    view.id = v;
    view.image = cv::Mat(h, w, CV_32FC3);
    rng.fill(view.image, cv::RNG::UNIFORM, 0.0, 1.0);
    view.camera = PinholeCamera(80, 80, w / 2.0, h / 2.0, w, h);
    view.T_world_cam.translation() = Eigen::Vector3d(0.05 * v, 0, 0);
    s.views.push_back(view);
  }
  const MvsNetConfig& c = info.config;
  const bool ranged = c.depth_max > c.depth_min && c.depth_min > 0;
  s.depth_hypotheses = SampleDepthHypotheses(ranged ? c.depth_min : 0.5, ranged ? c.depth_max : 10,
                                             c.num_depths, c.depth_sampling);
  s.depth_min = s.depth_hypotheses.front();
  s.depth_max = s.depth_hypotheses.back();
  model.eval();
  c10::InferenceMode guard;
  const MvsOutput out = model.forward(SampleToInput(s, -1, torch::kCPU));
  const double bad =
      1.0 - torch::isfinite(out.finest_depth()).to(torch::kFloat).mean().item<double>();
  if (bad > 0.5) {
    throw InputError(path, "the weights load, but compute NaN or Inf depth at " +
                               std::to_string(static_cast<int>(std::lround(100 * bad))) +
                               " % of the pixels of a test window (diverged or scaled weights); "
                               "use other weights");
  }
}

std::string CheckTrainingState(const std::string& path) {
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path);
    c10::IValue step;
    if (!archive.try_read("step", step)) throw InputError(path, "no 'step' record");
    const int64_t records = ReadAllRecords(archive);
    return "training state at step " + std::to_string(step.toInt()) + ", " +
           std::to_string(records) + " records";
  } catch (const c10::Error& e) {
    std::string what = e.what_without_backtrace();
    throw InputError(path, "not a readable training state (" + what.substr(0, 200) + ")");
  }
}

std::string CheckCheckpoint(const std::string& path) {
  CheckpointInfo info;
  AdaptiveMvsNet model = LoadCheckpoint(path, torch::kCPU, &info);
  CheckForward(*model, info, path);
  return "checkpoint: D=" + std::to_string(info.config.num_depths) + ", step " +
         std::to_string(info.step) + ", \"" + info.description.substr(0, 60) + "\", " +
         (info.verified_tensors > 0
              ? std::to_string(info.verified_tensors) + " tensor checksums verified"
              : std::string("no tensor checksums (written without them: damage inside a "
                            "tensor cannot be detected; save it again to add them)"));
}

std::string CheckPfm(const std::string& path) {
  const cv::Mat m = ReadPfm(path);
  int64_t non_finite = 0;
  for (int y = 0; y < m.rows; ++y) {
    const float* row = m.ptr<float>(y);
    for (int x = 0; x < m.cols * m.channels(); ++x) non_finite += !std::isfinite(row[x]);
  }
  const int64_t values = static_cast<int64_t>(m.total()) * m.channels();
  if (values > 0 && 2 * non_finite > values) {
    throw InputError(path, std::to_string(non_finite) + " of " + std::to_string(values) +
                               " values are NaN or Inf: not a usable depth or confidence map "
                               "(weights that computed garbage?)");
  }
  return "PFM " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
         (non_finite > 0 ? " (" + std::to_string(non_finite) + " NaN or Inf values)" : "");
}

std::string CheckJson(const std::string& path) {
  std::ifstream in(path);
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    return "JSON " + std::string(j.type_name());
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path, std::string("malformed JSON (") + e.what() + ")");
  }
}

// Every row as wide as the header (a cut-off last row is the usual damage).
std::string CheckCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  if (!std::getline(in, line) || line.empty()) throw InputError(path, "no header line");
  const auto columns = [](const std::string& l) {
    return static_cast<int64_t>(std::count(l.begin(), l.end(), ',')) + 1;
  };
  const int64_t want = columns(line);
  int64_t rows = 0, number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    if (columns(line) != want) {
      throw InputError(path, "line " + std::to_string(number) + " has " +
                                 std::to_string(columns(line)) + " columns, the header " +
                                 std::to_string(want) + " (a cut-off row?)");
    }
    ++rows;
  }
  return "CSV of " + std::to_string(rows) + " rows x " + std::to_string(want) + " columns";
}

std::string CheckImage(const std::string& path) {
  cv::Mat m;
  try {
    m = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    // OpenCV refuses images over its pixel limit (and some damaged ones) with an assertion.
    throw InputError(
        path, "not a readable image (OpenCV: " + e.err + "; images over 2^30 pixels are refused)");
  }
  if (m.empty()) throw InputError(path, "not a readable image");
  return "image " + std::to_string(m.cols) + "x" + std::to_string(m.rows);
}

// What the file holds, or InputError saying what is wrong with it.
std::string Check(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path, "no such file");
  if (fs::is_directory(path)) throw InputError(path, "a directory, not a file");
  const std::string ext = Lower(fs::path(path).extension().string());
  const std::string name = fs::path(path).filename().string();
  if (ext == ".pt" && name.rfind("train_state", 0) == 0) return CheckTrainingState(path);
  if (ext == ".pt") return CheckCheckpoint(path);
  if (ext == ".ply") return "point cloud of " + std::to_string(ReadPly(path).size()) + " points";
  if (ext == ".pfm") return CheckPfm(path);
  if (ext == ".json") return CheckJson(path);
  if (ext == ".csv") return CheckCsv(path);
  if (ext == ".yaml" || ext == ".yml") {
    return "YAML of " + std::to_string(ReadYamlKeyValues(path).size()) + " keys";
  }
  if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") return CheckImage(path);
  throw InputError(path, "no check for '" + ext +
                             "' files (checks: .pt, .ply, .pfm, .json, "
                             ".csv, .yaml, .png, .jpg)");
}

void AddCheckCommand(CLI::App& parent) {
  auto files = std::make_shared<std::vector<std::string>>();
  auto quiet = std::make_shared<bool>(false);
  CLI::App* cmd = parent.add_subcommand(
      "check",
      "Check that saved files are complete and readable (checkpoints, training "
      "states, maps, depth maps, logs, configs)");
  cmd->footer(
      "Each file is read whole as its extension says: .pt (a checkpoint loaded into its "
      "network;\ntrain_state*.pt read record by record), .ply, .pfm, .json, .csv (every row as "
      "wide as the\nheader), .yaml, .png/.jpg. Exit code 2 when any file fails.");
  cmd->add_option("files", *files, "Files to check")->required();
  cmd->add_flag("-q,--quiet", *quiet, "Print only the files that fail");
  auto add_checksums = std::make_shared<bool>(false);
  cmd->add_flag("--add-checksums", *add_checksums,
                "Checkpoints written without tensor checksums that load cleanly are saved again "
                "(atomically, the same weights and metadata) with them");
  cmd->callback([files, quiet, add_checksums]() {
    int bad = 0;
    for (const std::string& f : *files) {
      try {
        if (*add_checksums && fs::path(f).extension() == ".pt" &&
            fs::path(f).filename().string().rfind("train_state", 0) != 0) {
          CheckpointInfo info;
          AdaptiveMvsNet model = LoadCheckpoint(f, torch::kCPU, &info);
          if (info.verified_tensors == 0) {
            SaveCheckpoint(f, *model, info);
            std::cout << "     " << f << ": saved again with tensor checksums\n";
          }
        }
        const std::string what = Check(f);
        if (!*quiet) std::cout << "ok   " << f << ": " << what << "\n";
      } catch (const std::exception& e) {
        ++bad;
        std::cout << "BAD  " << e.what() << "\n";
      }
    }
    if (bad > 0) {
      throw InputError("check", std::to_string(bad) + " of " + std::to_string(files->size()) +
                                    " file(s) failed");
    }
  });
}

const CommandRegistration kRegistration(82, AddCheckCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
