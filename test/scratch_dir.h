// A fresh, empty folder for one test's files: <$TMPDIR or /tmp>/<prefix>_XXXXXX (mkdtemp), so
// that tests running side by side never share one. The fixture removes it in TearDown.
#pragma once

#include <stdlib.h>  // mkdtemp

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>

namespace adaptive_mvs {
namespace test {

inline std::string MakeScratchDir(const std::string& prefix) {
  const char* tmp = std::getenv("TMPDIR");
  std::string tmpl = std::string(tmp && *tmp ? tmp : "/tmp") + "/" + prefix + "_XXXXXX";
  if (mkdtemp(tmpl.data()) == nullptr) {
    throw std::runtime_error("cannot make a scratch folder " + tmpl + ": " + std::strerror(errno));
  }
  return tmpl;
}

}  // namespace test
}  // namespace adaptive_mvs
