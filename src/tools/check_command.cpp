// `amvs check FILE...`: is each saved file complete and readable? Checkpoints are loaded into
// the network they describe, training states read record by record, maps, depth maps, logs and
// configs parsed whole. Used after a crash, a full disk or a copy (scripts/crash_safety.sh
// checks every file at a final path with it).
#include <torch/serialize/input-archive.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "adaptive_mvs/model/checkpoint.h"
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

// What the file holds, or InputError saying what is wrong with it.
std::string Check(const std::string& path) {
  if (!fs::exists(path)) throw InputError(path, "no such file");
  if (fs::is_directory(path)) throw InputError(path, "a directory, not a file");
  const std::string ext = Lower(fs::path(path).extension().string());
  const std::string name = fs::path(path).filename().string();
  if (ext == ".pt" && name.rfind("train_state", 0) == 0) {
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
  if (ext == ".pt") {
    CheckpointInfo info;
    AdaptiveMvsNet model = LoadCheckpoint(path, torch::kCPU, &info);
    return "checkpoint: D=" + std::to_string(info.config.num_depths) + ", step " +
           std::to_string(info.step) + ", \"" + info.description.substr(0, 60) + "\"";
  }
  if (ext == ".ply") {
    return "point cloud of " + std::to_string(ReadPly(path).size()) + " points";
  }
  if (ext == ".pfm") {
    const cv::Mat m = ReadPfm(path);
    return "PFM " + std::to_string(m.cols) + "x" + std::to_string(m.rows);
  }
  if (ext == ".json") {
    std::ifstream in(path);
    try {
      const nlohmann::json j = nlohmann::json::parse(in);
      return "JSON " + std::string(j.type_name());
    } catch (const nlohmann::json::exception& e) {
      throw InputError(path, std::string("malformed JSON (") + e.what() + ")");
    }
  }
  if (ext == ".csv") {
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
  if (ext == ".yaml" || ext == ".yml") {
    return "YAML of " + std::to_string(ReadYamlKeyValues(path).size()) + " keys";
  }
  if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") {
    const cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
    if (m.empty()) throw InputError(path, "not a readable image");
    return "image " + std::to_string(m.cols) + "x" + std::to_string(m.rows);
  }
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
  cmd->callback([files, quiet]() {
    int bad = 0;
    for (const std::string& f : *files) {
      try {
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
