// Error types of the core. The core never logs through ROS: it throws, and the message says
// what was wrong and, where it helps, what to do about it.
#pragma once

#include <stdexcept>
#include <string>

namespace adaptive_mvs {

// Bad user input: a malformed, truncated or missing file, an invalid parameter. The message
// starts with the offending source (usually a file path) so a user can find it.
class InputError : public std::runtime_error {
 public:
  InputError(const std::string& source, const std::string& what)
      : std::runtime_error(source.empty() ? what : source + ": " + what), source_(source) {}
  const std::string& source() const { return source_; }

 private:
  std::string source_;
};

}  // namespace adaptive_mvs
