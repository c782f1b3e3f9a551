// Atomic file writing: a saved file is either the old one or the complete new one, never a
// truncated mix (a crash or Ctrl-C mid-write must not lose a user's map or weights).
#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace adaptive_mvs {

// A temporary path in the same directory as `path` (so rename() stays on one file system),
// keeping the extension so that extension-driven writers (cv::imwrite) still work.
std::string TemporaryPathFor(const std::string& path);

// Writes through `writer` into a temporary file, flushes it, then renames it over `path`.
// Throws InputError naming `path` if the directory is missing or the write fails; the old
// file is left untouched in that case. Thread-safe for distinct paths.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& writer,
                         bool binary = true);

// For writers that insist on a file name (OpenCV, LibTorch): `writer` must create the file at
// the temporary path it is given and return true on success. Thread-safe for distinct paths.
void WriteWithTemporaryPath(const std::string& path,
                            const std::function<bool(const std::string& tmp_path)>& writer);

// Creates a directory and its parents; throws InputError naming it if that fails.
void CreateDirectories(const std::string& path);

}  // namespace adaptive_mvs
