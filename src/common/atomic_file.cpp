#include "adaptive_mvs/common/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace fs = std::filesystem;

std::string TemporaryPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  const fs::path p(path);
  const std::string tag = ".tmp" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
  fs::path tmp = p.parent_path() / (p.stem().string() + tag + p.extension().string());
  return tmp.string();
}

namespace {

void CheckParentExists(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty() && !fs::is_directory(parent)) {
    throw InputError(path, "cannot write: directory '" + parent.string() +
                               "' does not exist (create it or choose another output path)");
  }
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    throw InputError(path, "cannot write: this is a directory; give a file name");
  }
}

void RenameOver(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw InputError(path, "cannot replace file: " + ec.message());
  }
}

}  // namespace

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& writer,
                         bool binary) {
  CheckParentExists(path);
  const std::string tmp = TemporaryPathFor(path);
  {
    std::ofstream out(tmp, binary ? std::ios::binary | std::ios::trunc : std::ios::trunc);
    if (!out) throw InputError(path, "cannot open a temporary file for writing (permissions?)");
    try {
      writer(out);
    } catch (...) {
      out.close();
      std::error_code ec;
      fs::remove(tmp, ec);
      throw;
    }
    out.flush();
    if (out) out.close();  // close() flushes what is left: a full disk may show only here
    if (out.fail()) {
      const int err = errno;
      if (out.is_open()) out.close();
      std::error_code ec;
      fs::remove(tmp, ec);
      throw InputError(path, std::string("write failed (") +
                                 (err ? std::strerror(err) : "disk full?") +
                                 "); the previous file is unchanged: free space or choose "
                                 "another output path");
    }
  }
  RenameOver(tmp, path);
}

void WriteWithTemporaryPath(const std::string& path,
                            const std::function<bool(const std::string& tmp_path)>& writer) {
  CheckParentExists(path);
  const std::string tmp = TemporaryPathFor(path);
  bool ok = false;
  try {
    ok = writer(tmp);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  if (!ok || !fs::exists(tmp)) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw InputError(path, "write failed; the previous file is unchanged");
  }
  RenameOver(tmp, path);
}

void CreateDirectories(const std::string& path) {
  std::error_code ec;
  fs::create_directories(path, ec);
  if (ec || !fs::is_directory(path)) {
    throw InputError(path, "cannot create directory (" +
                               (ec ? ec.message() : "a file is in the way") +
                               "); choose a writable output folder");
  }
}

}  // namespace adaptive_mvs
