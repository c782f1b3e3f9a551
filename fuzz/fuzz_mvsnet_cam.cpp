// MVSNet cam.txt (ReadMvsnetCam): extrinsic, intrinsic, depth min / interval / number / max.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "adaptive_mvs/data/mvsnet_io.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = amvs_fuzz::WriteInput(data, size, "00000000_cam.txt");
  amvs_fuzz::ExpectCleanResult([&] {
    const adaptive_mvs::MvsnetCam cam = adaptive_mvs::ReadMvsnetCam(path);
    if (!cam.K.allFinite() || !cam.T_cam_world.allFinite()) {
      std::fprintf(stderr, "ReadMvsnetCam accepted non-finite matrices\n");
      std::abort();
    }
  });
  return 0;
}
