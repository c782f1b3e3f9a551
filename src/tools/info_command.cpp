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

namespace adaptive_mvs::tools {
namespace {

struct InfoOptions {
  std::string path;
  std::string format = "auto";
  std::string depth_sampling = "depth";
  std::vector<double> color_intrinsics;
  std::vector<double> bbox;
  size_t sample = 0;
  size_t max_skipped = 20;
  DatasetConfig config;
};

const char* kFormatsHelp =
    R"(Print what a dataset reader finds in PATH: the detected format, scenes, samples,
skipped samples and a summary of one sample.

Where to point PATH, per --format:
  dtu-train   the MVSNet DTU training folder holding Cameras/ (train/*_cam.txt, pair.txt),
              Rectified/scanN_train/ and Depths/scanN_train/ (K is scaled x4 to 640x512).
  dtu-test    a folder of scans scanN/{images/,cams/,pair.txt} (MVSNet DTU test layout), or one
              such scan folder; also what `amvs render` writes (GT in depths/*.pfm).
  blendedmvs  the BlendedMVS folder of PIDs PID/{blended_images/,cams/,rendered_depth_maps/},
              or one PID folder.
  rgbd        one sequence folder with frame-NNNNNN.{color.jpg|color.png,depth.png,pose.txt}
              and camera-intrinsics.txt (7-Scenes layout). For 7-Scenes add
              --color-intrinsics 525 525 320 240 (the file holds the depth camera's K).
  middlebury  the folder holding <name>_par.txt and the images (or the par file itself);
              --bbox gives the object's bounding box for the depth range.
  colmap      an undistorted COLMAP workspace (images/ + sparse/ with cameras.txt, images.txt,
              points3D.txt) or the model folder; binary models: run
              `colmap model_converter --output_type TXT` first.
  auto        detect the format from the folder contents (the default).

Examples:
  amvs info /data/dtu_training --format dtu-train -n 2
  amvs info /data/7scenes/redkitchen --color-intrinsics 525 525 320 240
  amvs info /data/templeSR --bbox -0.074 0.022 -0.013 0.029 0.182 0.063)";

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
  DatasetConfig& c = o.config;
  c.depth_sampling = ParseDepthSampling(o.depth_sampling);
  if (!o.color_intrinsics.empty()) {
    c.rgbd.color_fx = o.color_intrinsics[0];
    c.rgbd.color_fy = o.color_intrinsics[1];
    c.rgbd.color_cx = o.color_intrinsics[2];
    c.rgbd.color_cy = o.color_intrinsics[3];
  }
  if (!o.bbox.empty()) {
    c.middlebury.has_bounding_box = true;
    c.middlebury.bbox_min = Eigen::Vector3d(o.bbox[0], o.bbox[1], o.bbox[2]);
    c.middlebury.bbox_max = Eigen::Vector3d(o.bbox[3], o.bbox[4], o.bbox[5]);
  }
  const auto dataset = OpenDataset(o.format, o.path, c);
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
  cmd->footer(kFormatsHelp);
  DatasetConfig& c = opts->config;
  cmd->add_option("path", opts->path, "Dataset folder (or Middlebury *_par.txt)")->required();
  std::vector<std::string> formats = DatasetFormats();
  formats.push_back("auto");
  cmd->add_option("-f,--format", opts->format, "Dataset format")
      ->check(CLI::IsMember(formats))
      ->capture_default_str();
  cmd->add_option("-n,--num-sources", c.num_sources, "Source views per sample (N)")
      ->capture_default_str();
  cmd->add_option("-d,--num-depths", c.num_depths,
                  "Depth hypotheses D (0: cam file's DEPTH_NUM, else 192)")
      ->capture_default_str();
  cmd->add_option("--interval-scale", c.interval_scale, "MVSNet DEPTH_INTERVAL multiplier")
      ->capture_default_str();
  cmd->add_option("--depth-sampling", opts->depth_sampling,
                  "depth | inverse_depth (formats without MVSNet intervals)")
      ->capture_default_str();
  cmd->add_option("--depth-min", c.depth_min, "Depth range minimum (0: automatic)");
  cmd->add_option("--depth-max", c.depth_max, "Depth range maximum (0: automatic)");
  cmd->add_option("--scenes", c.scenes, "Only these scenes / scans (e.g. scan1 scan4)");
  cmd->add_flag_callback(
      "--no-depth-gt", [&c]() { c.load_depth_gt = false; }, "Do not load GT depth");
  cmd->add_option("--lights", c.mvsnet.lights, "dtu-train: lighting conditions (0..6)");
  cmd->add_option("--first-frame", c.rgbd.first_frame, "rgbd: first frame number");
  cmd->add_option("--last-frame", c.rgbd.last_frame, "rgbd: last frame number (-1: end)");
  cmd->add_option("--frame-stride", c.rgbd.frame_stride, "rgbd: use every k-th frame")
      ->capture_default_str();
  cmd->add_option("--ref-stride", c.rgbd.reference_stride,
                  "rgbd: every k-th used frame is a "
                  "reference")
      ->capture_default_str();
  cmd->add_option("--min-frame-gap", c.rgbd.min_frame_gap, "rgbd: nearest allowed neighbour")
      ->capture_default_str();
  cmd->add_option("--max-frame-gap", c.rgbd.max_frame_gap, "rgbd: farthest allowed neighbour")
      ->capture_default_str();
  cmd->add_option("--scene-depth", c.rgbd.scene_depth,
                  "rgbd: depth for view selection (0: reference's median GT depth)");
  cmd->add_option("--color-intrinsics", opts->color_intrinsics,
                  "rgbd: colour camera fx fy cx cy when it differs from camera-intrinsics.txt "
                  "(7-Scenes: 525 525 320 240)")
      ->expected(4);
  cmd->add_option("--bbox", opts->bbox, "middlebury: bounding box xmin ymin zmin xmax ymax zmax")
      ->expected(6);
  cmd->add_option("--images", c.colmap.images_dir,
                  "colmap: images folder (default: images/ "
                  "beside the model folder)");
  cmd->add_option("--sample", opts->sample, "Which sample to summarise")->capture_default_str();
  cmd->add_option("--max-skipped", opts->max_skipped, "How many skipped samples to list")
      ->capture_default_str();
  cmd->callback([opts]() { Run(*opts); });
}

const CommandRegistration kRegistration(20, AddInfoCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
