// PLY point clouds (ReadPly): ascii and binary (both endiannesses), any property layout.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "adaptive_mvs/fusion/ply_io.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = amvs_fuzz::WriteInput(data, size, "cloud.ply");
  amvs_fuzz::ExpectCleanResult([&] { (void)adaptive_mvs::ReadPly(path); });
  return 0;
}
