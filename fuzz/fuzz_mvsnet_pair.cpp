// MVSNet pair.txt (ReadPairFile): view count, then per reference its scored source views.
#include <cstdio>
#include <cstdlib>
#include <set>

#include "adaptive_mvs/data/mvsnet_io.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = amvs_fuzz::WriteInput(data, size, "pair.txt");
  amvs_fuzz::ExpectCleanResult([&] {
    const auto pairs = adaptive_mvs::ReadPairFile(path);
    std::set<int> refs;
    for (const auto& p : pairs) {
      if (!refs.insert(p.ref).second) {
        std::fprintf(stderr, "ReadPairFile accepted reference %d twice\n", p.ref);
        std::abort();
      }
    }
  });
  return 0;
}
