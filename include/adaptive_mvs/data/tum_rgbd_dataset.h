// Sequences of the TUM RGB-D benchmark, one sequence per folder:
//   rgb.txt, depth.txt     `timestamp filename` per line (`#` comments)
//   groundtruth.txt        `timestamp tx ty tz qx qy qz qw`: the colour camera's optical centre,
//                          camera-to-world, from motion capture at 100 Hz
//   associated.txt         optional, lines already matched by stamp:
//                          `t_gt tx ty tz qx qy qz qw t_rgb rgb/... t_depth depth/...`
//                          (or `t_rgb rgb/... t_depth depth/...`); associations.txt when there
//                          is no associated.txt, also with ICL-NUIM's depth-first order
//                          `t_depth depth/... t_rgb rgb/...`
//   *.gt.freiburg          the ground truth under ICL-NUIM's name, when there is no
//                          groundtruth.txt (TumOptions::groundtruth_file names another)
//   rgb/<stamp>.png        8-bit colour
//   depth/<stamp>.png      16-bit, depth = value / 5000 m, 0 = invalid, registered to the colour
//                          camera
//
// Colour and depth are paired from associated.txt when it exists, otherwise each colour image
// gets the depth image nearest in time (one to one, within TumOptions::max_depth_gap). The pose
// of a frame is interpolated in groundtruth.txt at the colour stamp (translation linear,
// rotation slerp between the two samples around it); frames outside the ground truth's time
// span or farther than TumOptions::max_pose_gap from its nearest sample have no pose and are
// left out. Without groundtruth.txt the poses of associated.txt are used as they are.
// The time-ordered list of frames with depth and pose is numbered 0, 1, ...: RgbdOptions'
// first_frame/last_frame/frame_stride and the neighbour gaps count in these numbers. Frames whose
// files are missing on disk keep their number (so a partial copy numbers its frames as the full
// sequence does) and are left out, counted in one skipped() line per reason.
//
// The files carry no intrinsics: RgbdOptions' colour intrinsics when given, else
// TumOptions::camera's, else those published for the camera (freiburg1/2/3, fr1/fr2/fr3) named
// in the folder name or in the `# file:` comment of rgb.txt, depth.txt or groundtruth.txt. fr1
// and fr2 have lens distortion: TumOptions::undistort corrects colour and depth with the
// published coefficients (and the calibrated K), otherwise it is ignored. A negative fy
// (ICL-NUIM) is made positive by flipping the y axes of camera and world together.
// References, neighbours and depth ranges follow the policy of FrameSequenceDataset.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "adaptive_mvs/data/frame_sequence_dataset.h"

namespace adaptive_mvs {

class TumRgbdDataset : public FrameSequenceDataset {
 public:
  // Throws InputError for a folder without the TUM files, a malformed line (naming the file and
  // line), unknown intrinsics, or a sequence without a usable frame.
  TumRgbdDataset(const std::string& dir, const DatasetConfig& config = {});

  std::string format() const override { return "tum"; }
  std::string Describe() const override;

  // Counts of the indexing steps (before the reference selection).
  struct IndexCounts {
    size_t listed = 0;         // colour images in rgb.txt, or lines of associated.txt
    size_t no_depth = 0;       // no depth image within max_depth_gap (rgb.txt/depth.txt only)
    size_t no_pose = 0;        // no ground truth at the colour stamp
    size_t numbered = 0;       // frames with depth and pose: numbers 0..numbered-1
    size_t in_range = 0;       // of these, in the configured frame range and stride
    size_t files_missing = 0;  // of these, colour or depth file missing or empty
  };
  const IndexCounts& counts() const { return counts_; }
  // Where the intrinsics came from ("--color-intrinsics", "freiburg3 (folder name ...)").
  const std::string& intrinsics_source() const { return intrinsics_source_; }

 private:
  // One note and one Skip() line per reason frames were skipped (with the first frame skipped
  // for it); throws InputError when no frame is left.
  void NoteSkips(const std::string& first_no_depth, const std::string& first_no_pose,
                 const std::string& first_missing);
  // The colour camera (K = fx, fy, cx, cy) at the size of the first colour image, which must be
  // 640x480 for a TUM camera (camera_number != 0) and for undistortion; the depth camera is
  // the same (registered depth). Makes the undistortion maps when undistort is on.
  void SetCameras(const Eigen::Vector4d& k, int camera_number,
                  const Eigen::Matrix<double, 5, 1>& distortion);

  IndexCounts counts_;
  std::string pairing_, poses_, intrinsics_source_;
  bool flip_y_ = false;             // fy < 0 was given: poses conjugated by diag(1, -1, 1)
  std::vector<std::string> notes_;  // "<n> of <m> frames: <why>", one per skip reason
};

// One `timestamp filename` line of rgb.txt / depth.txt.
struct TumListEntry {
  double stamp = 0;
  std::string file;  // as written, relative to the sequence folder
};
// Reads rgb.txt / depth.txt; skips blank and `#` lines. Throws InputError("<path>:<line>", ...)
// for a malformed line.
std::vector<TumListEntry> ReadTumFileList(const std::string& path);

struct TumPoseSample {
  double stamp = 0;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};
// Reads groundtruth.txt, sorted by stamp. Throws InputError("<path>:<line>", ...) for a malformed
// line, a non-finite value, or a quaternion whose norm differs from 1 by more than
// `quaternion_tolerance` (the others are normalised).
std::vector<TumPoseSample> ReadTumTrajectory(const std::string& path,
                                             double quaternion_tolerance = 0.01);
// Pose at `stamp` between the two samples of `trajectory` (sorted by stamp) around it. Returns
// false, with the reason in *why, when the stamp lies outside the trajectory's span or more than
// max_gap seconds from the nearest sample.
bool InterpolateTumPose(const std::vector<TumPoseSample>& trajectory, double stamp, double max_gap,
                        Eigen::Isometry3d* T_world_cam, std::string* why);

// Published colour intrinsics of the TUM cameras (fx, fy, cx, cy at 640x480) for the camera
// named in `text` ("rgbd_dataset_freiburg3_teddy", "tum-fr3-teddy", "fr1", ...): 1, 2 or 3, or 0
// when no single camera is named.
int TumCameraNumber(const std::string& text);
Eigen::Vector4d TumColorIntrinsics(int camera_number);
// Published lens distortion of the colour cameras (k1 k2 p1 p2 k3; freiburg3: none).
Eigen::Matrix<double, 5, 1> TumColorDistortion(int camera_number);
// Remap tables (cv::remap) that undistort an image of `camera` with distortion `d`: for every
// pixel of the undistorted image, its position in the recorded one.
void MakeUndistortMaps(const PinholeCamera& camera, const Eigen::Matrix<double, 5, 1>& d,
                       cv::Mat* map_x, cv::Mat* map_y);

}  // namespace adaptive_mvs
