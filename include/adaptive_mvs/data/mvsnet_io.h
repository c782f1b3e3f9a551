// The MVSNet text formats: per-view cam.txt and per-scan pair.txt.
//
// cam.txt:   extrinsic            <- 4x4 world-to-camera, row-major, on the next 4 lines
//            <16 numbers>
//            intrinsic            <- 3x3 K
//            <9 numbers>
//            DEPTH_MIN DEPTH_INTERVAL [DEPTH_NUM [DEPTH_MAX]]
// pair.txt:  <number of views>, then per view: <ref id> and "<n> <id> <score> <id> <score> ..."
#pragma once

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

namespace adaptive_mvs {

// DEPTH_NUM above this is refused: no cost volume of that depth fits in memory.
constexpr int kMaxDepthNum = 4096;

struct MvsnetCam {
  Eigen::Matrix4d T_cam_world = Eigen::Matrix4d::Identity();  // the "extrinsic" block
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  double depth_min = 0;
  double depth_interval = 0;
  int depth_num = 0;     // 0 when the file does not give it
  double depth_max = 0;  // 0 when the file does not give it
};

// Throws InputError naming the file and the problem (missing keyword, too few numbers, non-
// numeric token, 29 to 31 numbers expected).
MvsnetCam ReadMvsnetCam(const std::string& path);
// Writes atomically, with DEPTH_NUM and DEPTH_MAX when they are positive.
void WriteMvsnetCam(const std::string& path, const MvsnetCam& cam);

struct PairEntry {
  int ref = -1;
  std::vector<std::pair<int, double>> sources;  // (view id, score), best first as in the file
};

// Throws InputError naming the file and line for a wrong count, a truncated list or bad tokens.
std::vector<PairEntry> ReadPairFile(const std::string& path);
void WritePairFile(const std::string& path, const std::vector<PairEntry>& pairs);

}  // namespace adaptive_mvs
