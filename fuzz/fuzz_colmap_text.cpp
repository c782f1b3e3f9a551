// COLMAP's text model: the first byte picks cameras.txt, images.txt or points3D.txt, the rest is
// the file.
#include "adaptive_mvs/data/colmap_dataset.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int which = data[0] % 3;
  static const char* kNames[] = {"cameras.txt", "images.txt", "points3D.txt"};
  const std::string path = amvs_fuzz::WriteInput(data + 1, size - 1, kNames[which]);
  amvs_fuzz::ExpectCleanResult([&] {
    if (which == 0) (void)adaptive_mvs::ReadColmapCameras(path);
    if (which == 1) (void)adaptive_mvs::ReadColmapImages(path);
    if (which == 2) (void)adaptive_mvs::ReadColmapPoints3D(path);
  });
  return 0;
}
