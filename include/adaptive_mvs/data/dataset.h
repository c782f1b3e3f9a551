// The common interface of the dataset readers and the factory that opens one by format name.
//
// A reader indexes its samples in the constructor (directory listings, small text files, file
// sizes) and reads images only in Load(), so opening a large dataset is quick and a training
// loop can load samples from several threads.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/data/multi_view_sample.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "adaptive_mvs/geometry/view_selection.h"

namespace adaptive_mvs {

// MVSNet formats (dtu-train, dtu-test, blendedmvs).
struct MvsnetOptions {
  // DTU training set: the lighting conditions to use; every (scan, reference, light) is one
  // sample and all views of a sample share the light, as MVSNet trains.
  std::vector<int> lights = {0, 1, 2, 3, 4, 5, 6};
  // DTU training cams hold K at the 160x128 depth-map resolution while the images are 640x512:
  // K is multiplied by this factor (fx, fy, cx, cy alike, the inverse of
  // PinholeCamera::ScaledForStride) to get it at image resolution.
  double dtu_train_k_scale = 4.0;
};

// RGB-D sequences in the 7-Scenes layout.
struct RgbdOptions {
  int first_frame = 0;        // frame numbers (the NNNNNN of frame-NNNNNN), inclusive
  int last_frame = -1;        // -1 = up to the last frame
  int frame_stride = 1;       // use every k-th frame number
  int reference_stride = 10;  // every k-th used frame is a reference
  // Neighbours are chosen among used frames whose frame numbers differ from the reference's by
  // min_frame_gap..max_frame_gap.
  int min_frame_gap = 1;
  int max_frame_gap = 40;
  // Depth at which PoseScore measures overlap; 0 = median GT depth of the reference.
  double scene_depth = 0;
  double depth_units_per_metre = 1000;  // 16-bit depth PNGs in millimetres
  // Intrinsics of the colour camera when they differ from camera-intrinsics.txt (the depth
  // camera's); all 0 = colour and depth share K. 7-Scenes: 525 525 320 240.
  double color_fx = 0, color_fy = 0, color_cx = 0, color_cy = 0;
  // fy < 0 (a mirrored y axis, as ICL-NUIM gives it) only for the TUM reader, which flips it.
  bool has_color_intrinsics() const { return color_fx > 0 && color_fy != 0; }
  // Parallax window of the neighbours, in degrees (0 = no limit): the angle at the reference's
  // scene point (scene_depth along its optical axis) between the rays to the two camera centres.
  // A hand-held sequence that mostly rotates (TUM fr1/rpy) gives neighbours a fixed frame gap
  // apart almost no baseline; a window of 5..10 degrees picks those that triangulate.
  double min_parallax_deg = 0;
  double max_parallax_deg = 0;
  // Ground truth at depth edges is left out (0 = keep): a pixel whose depth differs from a
  // 4-neighbour's by more than this fraction of the nearer one is invalid, and so are the
  // pixels next to it. Sensor depth there mixes foreground and background (and the colour and
  // depth cameras see the edge from a few centimetres apart).
  double depth_edge_threshold = 0;
};

// TUM RGB-D benchmark sequences. The frame range, strides, neighbour gaps, scene depth and colour
// intrinsics are RgbdOptions' (frame numbers: positions in the time-ordered list of frames
// with depth and pose).
struct TumOptions {
  double max_depth_gap = 0.02;  // s: largest |t_rgb - t_depth| of a colour-depth pair
  // s: largest distance from a colour stamp to the nearest ground-truth sample (100 Hz: 0.005
  // between samples; more means the motion capture lost the camera there).
  double max_pose_gap = 0.05;
  double depth_units_per_metre = 5000;
  double quaternion_tolerance = 0.01;  // | |q| - 1 | above this is refused as a broken line
  bool use_associated = true;          // pair colour and depth as associated.txt does, if present
  // Which camera recorded the sequence, for its intrinsics: "" (from the folder name or the
  // file headers), "fr1", "fr2", "fr3" (TUM's published colour calibration), "ros-default"
  // (525 525 319.5 239.5, what TUM advises for the depth of fr1/fr2, which the driver registered
  // to the distorted colour image) or "icl-nuim" (481.20 -480.00 319.5 239.5: ICL-NUIM's
  // TUM-format files). RgbdOptions' colour intrinsics override all of these.
  std::string camera;
  // Undistort colour (bilinear) and depth (nearest) with the camera's published lens
  // distortion (fr1, fr2); the images then follow the calibrated K. Refused for a camera whose
  // distortion is not known.
  bool undistort = false;
  // Ground-truth file, relative to the sequence folder; "" = groundtruth.txt, else the one
  // *.gt.freiburg file there (ICL-NUIM).
  std::string groundtruth_file;
};

// Middlebury *_par.txt sets.
struct MiddleburyOptions {
  // Optional bounding box of the object (world coordinates): when given, the depth range of
  // each view is the box's depth extent in that camera.
  bool has_bounding_box = false;
  Eigen::Vector3d bbox_min = Eigen::Vector3d::Zero();
  Eigen::Vector3d bbox_max = Eigen::Vector3d::Zero();
  // Without a box: depth of the point nearest to all optical axes, +- this fraction of it.
  double convergence_relative_range = 0.5;
};

// COLMAP text models.
struct ColmapOptions {
  // Folder the image names of images.txt are relative to; empty = `images/` beside the model's
  // folder (COLMAP's undistorted workspace), then inside it.
  std::string images_dir;
  // Minimum number of observed 3D points needed for an automatic depth range.
  int min_points = 10;
};

struct DatasetConfig {
  int num_sources = 2;  // N source views per sample (paper: 2 for training, 4 at test)
  // D depth hypotheses; 0 = the cam file's DEPTH_NUM for MVSNet data, else kDefaultNumDepths.
  int num_depths = 0;
  double interval_scale = 1.0;  // MVSNet: hypotheses DEPTH_MIN + i * DEPTH_INTERVAL * scale
  // Sampling and range for formats without MVSNet depth intervals (RGB-D, Middlebury, COLMAP),
  // and for MVSNet data when both depth_min and depth_max are set.
  DepthSampling depth_sampling = DepthSampling::kUniformDepth;
  double depth_min = 0;  // 0 = automatic (per format)
  double depth_max = 0;
  // Automatic ranges from GT or sparse depths: these percentiles, widened by margin (relative).
  double depth_percentile_low = 0.01;
  double depth_percentile_high = 0.99;
  double depth_margin = 0.1;
  std::vector<std::string> scenes;  // only these scenes / scans / sequences; empty = all
  bool load_depth_gt = true;
  // Training only: how often each of this dataset's samples is drawn, relative to a sample of
  // weight 1 (and how often a meta-learning task of it is). Lets a few real sequences stand
  // beside thousands of rendered samples.
  double sample_weight = 1;
  ViewSelectionConfig view_selection;
  MvsnetOptions mvsnet;
  RgbdOptions rgbd;
  TumOptions tum;
  MiddleburyOptions middlebury;
  ColmapOptions colmap;

  static constexpr int kDefaultNumDepths = 192;
  bool has_depth_range() const { return depth_min > 0 && depth_max > depth_min; }
  // Throws InputError for values no reader can use (N < 1, D < 2, inverted range, ...).
  void Validate() const;
};

class MultiViewDataset {
 public:
  virtual ~MultiViewDataset() = default;

  // Format name as accepted by OpenDataset ("dtu-test", "rgbd", "tum", ...).
  virtual std::string format() const = 0;
  virtual size_t size() const = 0;
  // Reads the images (and GT depth) of sample i. Thread-safe. Throws std::out_of_range for a bad
  // index and InputError naming the file for an unreadable image.
  virtual MultiViewSample Load(size_t i) const = 0;
  // "<scene>/ref <id>" of sample i without loading it.
  virtual std::string SampleName(size_t i) const = 0;
  // Scenes (scans, sequences) that contribute samples, in index order.
  virtual std::vector<std::string> scenes() const = 0;
  // One paragraph: format, root, scenes, samples, the options that matter.
  virtual std::string Describe() const = 0;

  // One line per reference (or frame) left out while indexing and why.
  const std::vector<std::string>& skipped() const { return skipped_; }
  // How the format was chosen when OpenDataset ran with "auto"; empty otherwise.
  const std::string& detection() const { return detection_; }
  void set_detection(const std::string& d) { detection_ = d; }

 protected:
  void Skip(const std::string& line) { skipped_.push_back(line); }
  void CheckIndex(size_t i) const;
  // The views of one sample while indexing: `reference` followed by its `num_sources` best views
  // by `scores` (SelectTopViews: the highest positive scores, the reference's own excluded).
  // When fewer score above 0, the reference is skipped with "<label>: only N <found>, need
  // <num_sources><hint>" and the result is empty.
  std::vector<int> PickViewsOrSkip(const std::vector<double>& scores, int reference,
                                   int num_sources, const std::string& label,
                                   const std::string& found, const std::string& hint = "");
  // After indexing: throws InputError(path, "no usable <what> (N skipped). First problem: ...")
  // when there is no sample.
  void RequireSamples(size_t samples, const std::string& path, const std::string& what) const;

 private:
  std::vector<std::string> skipped_;
  std::string detection_;
};

// "dtu-train", "dtu-test", "blendedmvs", "rgbd", "tum", "middlebury", "colmap".
std::vector<std::string> DatasetFormats();

struct FormatDetection {
  std::string format;  // empty when nothing matched
  std::string reason;  // what was found, or (no match) what each format needs
};
// Looks at the folder (or file) `path` and names the format it holds.
FormatDetection DetectDatasetFormat(const std::string& path);

// Opens `path` as `format` (one of DatasetFormats() or "auto"). Throws InputError for an unknown
// format, a folder that does not match it, or a dataset without a single usable sample.
std::unique_ptr<MultiViewDataset> OpenDataset(const std::string& format, const std::string& path,
                                              const DatasetConfig& config = {});

// Helpers shared by the readers.
// The sub-folders of `dir`, sorted by name; empty when it cannot be listed.
std::vector<std::string> SortedSubdirectories(const std::string& dir);
// 8- or 16-bit colour or grey image -> CV_32FC3 RGB in [0, 1]. Throws InputError naming the file.
cv::Mat ReadRgbImage(const std::string& path);
// One view of a sample: the image at `image_path` read as RGB (ReadRgbImage), the camera that
// `camera_for(width, height)` gives for its size (it throws InputError naming the file when the
// image does not fit the camera), and its pose.
ViewData LoadView(int id, const std::string& image_path, const Eigen::Isometry3d& T_world_cam,
                  const std::function<PinholeCamera(int width, int height)>& camera_for);
// The sample's hypotheses (ConfiguredDepthHypotheses over depth_min..depth_max) and the range
// they span.
void SetSampleDepths(const DatasetConfig& config, double depth_min, double depth_max,
                     MultiViewSample* sample);
// 255 where depth is finite and > 0; sets every other depth to 0 (the "invalid" value).
cv::Mat MakeDepthMask(cv::Mat& depth);
// Robust range of the valid (> 0, finite) values of a CV_32FC1 depth map: the given percentiles
// widened by `margin` (relative). Returns false when there are fewer than `min_count` values.
bool RobustDepthRange(const cv::Mat& depth, double p_low, double p_high, double margin,
                      double* depth_min, double* depth_max, int min_count = 100);
// Same on a list of depths.
bool RobustDepthRange(std::vector<double> depths, double p_low, double p_high, double margin,
                      double* depth_min, double* depth_max, int min_count = 1);
// Hypotheses in [depth_min, depth_max] with the config's D and sampling (D = 0 ->
// kDefaultNumDepths).
std::vector<double> ConfiguredDepthHypotheses(const DatasetConfig& config, double depth_min,
                                              double depth_max);
// Parses one number token (finite; nothing left over). Throws InputError(source, "expected a
// number for <what>, found '<token>'").
double ParseNumberToken(const std::string& source, const std::string& token,
                        const std::string& what);
// Whether `scene` passes the config's scene filter.
bool SceneSelected(const DatasetConfig& config, const std::string& scene);

}  // namespace adaptive_mvs
