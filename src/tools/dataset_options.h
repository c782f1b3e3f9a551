// Command-line options shared by every tool that reads a dataset (info, infer, train, ...).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"

namespace CLI {
class App;
}

namespace adaptive_mvs::tools {

struct DatasetCliOptions {
  std::string path;
  std::string format = "auto";
  std::string depth_sampling = "depth";
  std::vector<double> color_intrinsics;
  std::vector<double> bbox;
  DatasetConfig config;
};

// Where to point PATH for each format, for --help footers.
extern const char* const kDatasetFormatsHelp;

// Adds the positional dataset path and the reader options to `cmd`.
void AddDatasetOptions(CLI::App* cmd, DatasetCliOptions& options);

// Fills the DatasetConfig from the parsed options and opens the dataset.
std::unique_ptr<MultiViewDataset> OpenDatasetFromCli(DatasetCliOptions& options);

}  // namespace adaptive_mvs::tools
