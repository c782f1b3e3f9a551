// Middlebury *_par.txt (ReadMiddleburyParFile): count, then name K R t per view.
#include "adaptive_mvs/data/middlebury_dataset.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = amvs_fuzz::WriteInput(data, size, "scene_par.txt");
  amvs_fuzz::ExpectCleanResult([&] { (void)adaptive_mvs::ReadMiddleburyParFile(path); });
  return 0;
}
