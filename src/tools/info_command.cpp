// `amvs info`: open a dataset with the readers the training and evaluation tools use and print
// what they see, so a user can check a folder before spending hours on it.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <memory>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "commands.h"
#include "dataset_options.h"

namespace adaptive_mvs::tools {
namespace {

struct InfoOptions {
  DatasetCliOptions dataset;
  size_t sample = 0;
  size_t max_skipped = 20;
};

void PrintSample(const MultiViewDataset& dataset, size_t index) {
  const MultiViewSample s = dataset.Load(index);
  std::cout << "sample " << index << ": " << s.name << "\n";
  std::cout << "  scene: " << s.scene << "\n";
  std::cout << "  views (reference first):";
  for (const auto& v : s.views) std::cout << " " << v.id;
  std::cout << "\n";
  const ViewData& ref = s.reference();
  std::cout << "  reference image: " << ref.image_path << " (" << ref.image.cols << "x"
            << ref.image.rows << ")\n";
  std::cout << "  K: " << ref.camera.ToString() << "\n";
  const Eigen::Vector3d c = ref.T_world_cam.translation();
  std::cout << "  camera centre (world): " << c.transpose() << "\n";
  for (size_t i = 1; i < s.views.size(); ++i) {
    std::cout << "  source " << s.views[i].id << ": baseline "
              << (s.views[i].T_world_cam.translation() - c).norm() << ", " << s.views[i].image.cols
              << "x" << s.views[i].image.rows << "\n";
  }
  std::cout << "  depth range: " << s.depth_min << " .. " << s.depth_max
            << ", D = " << s.depth_hypotheses.size() << "\n";
  if (s.has_depth_gt()) {
    const int valid = cv::countNonZero(s.mask_gt);
    double lo = 0, hi = 0;
    cv::minMaxLoc(s.depth_gt, nullptr, &hi, nullptr, nullptr, s.mask_gt);
    cv::minMaxLoc(s.depth_gt, &lo, nullptr, nullptr, nullptr, s.mask_gt);
    int inside = 0;
    for (int r = 0; r < s.depth_gt.rows; ++r) {
      for (int col = 0; col < s.depth_gt.cols; ++col) {
        const float d = s.depth_gt.at<float>(r, col);
        if (d > 0 && d >= s.depth_min && d <= s.depth_max) ++inside;
      }
    }
    std::cout << std::fixed << std::setprecision(3);
    std::cout << "  GT depth: " << s.depth_gt.cols << "x" << s.depth_gt.rows << ", valid "
              << 100.0 * valid / s.depth_gt.total() << "%, values " << lo << " .. " << hi << ", "
              << (valid > 0 ? 100.0 * inside / valid : 0.0)
              << "% of valid within the depth range\n";
    std::cout.unsetf(std::ios::floatfield);
  } else {
    std::cout << "  GT depth: none\n";
  }
}

void Run(InfoOptions& o) {
  const auto dataset = OpenDatasetFromCli(o.dataset);
  std::cout << "format: " << dataset->format();
  if (!dataset->detection().empty()) std::cout << " (" << dataset->detection() << ")";
  std::cout << "\n" << dataset->Describe() << "\n";
  const auto scenes = dataset->scenes();
  std::cout << "scenes: " << scenes.size();
  for (size_t i = 0; i < std::min<size_t>(scenes.size(), 10); ++i) std::cout << " " << scenes[i];
  if (scenes.size() > 10) std::cout << " ...";
  std::cout << "\nsamples: " << dataset->size() << "\n";
  const auto& skipped = dataset->skipped();
  std::cout << "skipped: " << skipped.size() << "\n";
  for (size_t i = 0; i < std::min(skipped.size(), o.max_skipped); ++i) {
    std::cout << "  " << skipped[i] << "\n";
  }
  if (skipped.size() > o.max_skipped) {
    std::cout << "  ... " << skipped.size() - o.max_skipped << " more (--max-skipped)\n";
  }
  if (o.sample >= dataset->size()) {
    throw InputError("--sample", "sample " + std::to_string(o.sample) + " does not exist (" +
                                     std::to_string(dataset->size()) + " samples)");
  }
  PrintSample(*dataset, o.sample);
}

void AddInfoCommand(CLI::App& parent) {
  auto opts = std::make_shared<InfoOptions>();
  CLI::App* cmd = parent.add_subcommand("info",
                                        "Inspect a dataset (DTU, BlendedMVS, RGB-D "
                                        "sequence, Middlebury, COLMAP, rendered)");
  cmd->footer(std::string("Print what a dataset reader finds in PATH: the detected format, scenes, "
                          "samples, skipped samples and a summary of one sample.\n\n") +
              kDatasetFormatsHelp);
  AddDatasetOptions(cmd, opts->dataset);
  cmd->add_option("--sample", opts->sample, "Which sample to summarise")->capture_default_str();
  cmd->add_option("--max-skipped", opts->max_skipped, "How many skipped samples to list")
      ->capture_default_str();
  cmd->callback([opts]() { Run(*opts); });
}

const CommandRegistration kRegistration(20, AddInfoCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
