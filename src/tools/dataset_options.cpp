#include "dataset_options.h"

#include <CLI/CLI.hpp>

namespace adaptive_mvs::tools {

const char* const kDatasetFormatsHelp =
    R"(Where to point PATH, per --format:
  dtu-train   the MVSNet DTU training folder holding Cameras/ (train/*_cam.txt, pair.txt),
              Rectified/scanN_train/ and Depths/scanN_train/ (K is scaled x4 to 640x512).
  dtu-test    a folder of scans scanN/{images/,cams/,pair.txt} (MVSNet DTU test layout), or one
              such scan folder; also what `amvs render` writes (GT in depths/*.pfm).
  blendedmvs  the BlendedMVS folder of PIDs PID/{blended_images/,cams/,rendered_depth_maps/},
              or one PID folder.
  rgbd        one sequence folder with frame-NNNNNN.{color.jpg|color.png,depth.png,pose.txt}
              and camera-intrinsics.txt (7-Scenes layout). For 7-Scenes add
              --color-intrinsics 525 525 320 240 (the file holds the depth camera's K).
  tum         one TUM RGB-D sequence folder with rgb.txt, depth.txt, groundtruth.txt (and
              optionally associated.txt), rgb/ and depth/. K: --color-intrinsics, else the
              published one of freiburg1/2/3 named in the folder name (e.g. ..._freiburg3_teddy).
  middlebury  the folder holding <name>_par.txt and the images (or the par file itself);
              --bbox gives the object's bounding box for the depth range.
  colmap      an undistorted COLMAP workspace (images/ + sparse/ with cameras.txt, images.txt,
              points3D.txt) or the model folder; binary models: run
              `colmap model_converter --output_type TXT` first.
  auto        detect the format from the folder contents (the default).

Examples:
  amvs info /data/dtu_training --format dtu-train -n 2
  amvs info /data/7scenes/redkitchen --color-intrinsics 525 525 320 240
  amvs info /data/tum/rgbd_dataset_freiburg3_teddy --ref-stride 30
  amvs info /data/templeSR --bbox -0.074 0.022 -0.013 0.029 0.182 0.063)";

void AddDatasetOptions(CLI::App* cmd, DatasetCliOptions& o) {
  DatasetConfig& c = o.config;
  cmd->add_option("path", o.path, "Dataset folder (or Middlebury *_par.txt)")->required();
  std::vector<std::string> formats = DatasetFormats();
  formats.push_back("auto");
  cmd->add_option("-f,--format", o.format, "Dataset format")
      ->check(CLI::IsMember(formats))
      ->capture_default_str();
  cmd->add_option("-n,--num-sources", c.num_sources, "Source views per sample (N)")
      ->capture_default_str();
  cmd->add_option("-d,--num-depths,--num-depth", c.num_depths,
                  "Depth hypotheses D (0: cam file's DEPTH_NUM, else 192)")
      ->capture_default_str();
  cmd->add_option("--interval-scale", c.interval_scale, "MVSNet DEPTH_INTERVAL multiplier")
      ->capture_default_str();
  cmd->add_option("--depth-sampling", o.depth_sampling,
                  "depth | inverse_depth (formats without MVSNet intervals)")
      ->capture_default_str();
  cmd->add_option("--depth-min", c.depth_min, "Depth range minimum (0: automatic)");
  cmd->add_option("--depth-max", c.depth_max, "Depth range maximum (0: automatic)");
  cmd->add_option("--scenes", c.scenes, "Only these scenes / scans (e.g. scan1 scan4)");
  cmd->add_flag_callback(
      "--no-depth-gt", [&c]() { c.load_depth_gt = false; }, "Do not load GT depth");
  cmd->add_option("--lights", c.mvsnet.lights, "dtu-train: lighting conditions (0..6)");
  cmd->add_option("--first-frame", c.rgbd.first_frame, "rgbd, tum: first frame number");
  cmd->add_option("--last-frame", c.rgbd.last_frame, "rgbd, tum: last frame number (-1: end)");
  cmd->add_option("--frame-stride", c.rgbd.frame_stride, "rgbd, tum: use every k-th frame")
      ->capture_default_str();
  cmd->add_option("--ref-stride", c.rgbd.reference_stride,
                  "rgbd, tum: every k-th used frame is a reference")
      ->capture_default_str();
  cmd->add_option("--min-frame-gap", c.rgbd.min_frame_gap, "rgbd, tum: nearest allowed neighbour")
      ->capture_default_str();
  cmd->add_option("--max-frame-gap", c.rgbd.max_frame_gap, "rgbd, tum: farthest allowed neighbour")
      ->capture_default_str();
  cmd->add_option("--scene-depth", c.rgbd.scene_depth,
                  "rgbd, tum: depth for view selection (0: reference's median GT depth)");
  cmd->add_option("--color-intrinsics", o.color_intrinsics,
                  "rgbd: colour camera fx fy cx cy when it differs from camera-intrinsics.txt "
                  "(7-Scenes: 525 525 320 240); tum: the colour camera's (default: the published "
                  "K of the freiburg1/2/3 camera the folder name names)")
      ->expected(4);
  cmd->add_option("--depth-max-dt", c.tum.max_depth_gap,
                  "tum: largest colour-depth stamp difference of a pair, s (without "
                  "associated.txt)")
      ->capture_default_str();
  cmd->add_option("--pose-max-dt", c.tum.max_pose_gap,
                  "tum: largest distance of a colour stamp to the nearest ground-truth sample, s")
      ->capture_default_str();
  cmd->add_option("--tum-camera", c.tum.camera,
                  "tum: the camera whose intrinsics to use: fr1, fr2, fr3, ros-default (525 525 "
                  "319.5 239.5), icl-nuim (481.2 -480 319.5 239.5; default: from the folder name)");
  cmd->add_flag("--undistort", c.tum.undistort,
                "tum: undistort colour and depth with the published fr1/fr2 lens distortion");
  cmd->add_option("--min-parallax", c.rgbd.min_parallax_deg,
                  "rgbd, tum: smallest triangulation angle of a neighbour, degrees (0: none)");
  cmd->add_option("--max-parallax", c.rgbd.max_parallax_deg,
                  "rgbd, tum: largest triangulation angle of a neighbour, degrees (0: none)");
  cmd->add_option("--depth-edges", c.rgbd.depth_edge_threshold,
                  "rgbd, tum: leave ground truth out at depth jumps over this fraction (0: keep)");
  cmd->add_option("--bbox", o.bbox, "middlebury: bounding box xmin ymin zmin xmax ymax zmax")
      ->expected(6);
  cmd->add_option("--images", c.colmap.images_dir,
                  "colmap: images folder (default: images/ beside the model folder)");
}

std::unique_ptr<MultiViewDataset> OpenDatasetFromCli(DatasetCliOptions& o) {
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
  return OpenDataset(o.format, o.path, c);
}

}  // namespace adaptive_mvs::tools
