// TUM RGB-D text files: the first byte picks rgb.txt/depth.txt (file lists) or groundtruth.txt
// (trajectory; the poses are then interpolated at a few stamps), the rest is the file.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "adaptive_mvs/data/tum_rgbd_dataset.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const bool trajectory = data[0] & 1;
  const std::string path =
      amvs_fuzz::WriteInput(data + 1, size - 1, trajectory ? "groundtruth.txt" : "rgb.txt");
  amvs_fuzz::ExpectCleanResult([&] {
    if (!trajectory) {
      (void)adaptive_mvs::ReadTumFileList(path);
      return;
    }
    const auto poses = adaptive_mvs::ReadTumTrajectory(path);
    if (poses.empty()) return;
    const double t0 = poses.front().stamp, t1 = poses.back().stamp;
    for (double f : {0.0, 0.25, 0.5, 1.0}) {
      Eigen::Isometry3d T;
      std::string why;
      if (adaptive_mvs::InterpolateTumPose(poses, t0 + f * (t1 - t0), 1.0, &T, &why) &&
          !T.matrix().allFinite()) {
        std::fprintf(stderr, "InterpolateTumPose gave a non-finite pose\n");
        std::abort();
      }
    }
  });
  return 0;
}
