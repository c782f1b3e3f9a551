// PFM depth maps (ReadPfm): header, size, scale/endianness and the float rows.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "adaptive_mvs/data/pfm.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = amvs_fuzz::WriteInput(data, size, "depth.pfm");
  amvs_fuzz::ExpectCleanResult([&] {
    const cv::Mat m = adaptive_mvs::ReadPfm(path);
    if (m.empty() || (m.type() != CV_32FC1 && m.type() != CV_32FC3)) {
      std::fprintf(stderr, "ReadPfm returned an empty or non-float image without an error\n");
      std::abort();
    }
  });
  return 0;
}
