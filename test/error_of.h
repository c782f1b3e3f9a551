// The message of the InputError that a call throws, for tests of error messages.
#pragma once

#include <string>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace test {

// "" when `f` returns without throwing an InputError.
template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace test
}  // namespace adaptive_mvs
