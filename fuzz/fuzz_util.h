// Shared by the libFuzzer harnesses: every parser of adaptive_mvs reads files, so each input is
// written to a per-process file and the reader is called on its path. A bad input must end in
// adaptive_mvs::InputError (a clear message naming the file); anything else that escapes (a
// std:: exception, a foreign library's exception) or any sanitizer report is a finding.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include "adaptive_mvs/common/error.h"

namespace amvs_fuzz {

// The input as the file `<tmp>/amvs_fuzz_<pid>_<name>` (overwritten per input).
inline std::string WriteInput(const uint8_t* data, size_t size, const std::string& name) {
  const char* tmp = std::getenv("TMPDIR");
  const std::string path = std::string(tmp && *tmp ? tmp : "/tmp") + "/amvs_fuzz_" +
                           std::to_string(::getpid()) + "_" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz harness: cannot write %s\n", path.c_str());
    std::abort();
  }
  return path;
}

// Runs `parse`; InputError is the expected way to refuse an input. Other exceptions abort, so
// that libFuzzer keeps the input as a crash.
template <typename Parse>
void ExpectCleanResult(Parse&& parse) {
  try {
    parse();
  } catch (const adaptive_mvs::InputError& e) {
    if (std::string(e.what()).empty()) {
      std::fprintf(stderr, "fuzz harness: InputError without a message\n");
      std::abort();
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz harness: not an InputError: %s\n", e.what());
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "fuzz harness: unknown exception type\n");
    std::abort();
  }
}

}  // namespace amvs_fuzz
