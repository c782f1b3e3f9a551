// A check shared by the config tests: every error a config's Validate gives names fields of the
// table the config is read through, so that a user is told the key they wrote.
#pragma once

#include <gtest/gtest.h>

#include <set>
#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace test {

// Sets each field of `base` in turn to values that are often out of range, validates, and
// expects every InputError's source to be one field name of `fields` or several joined by "/"
// (after `prefix`, e.g. "~" for ROS parameters). Returns how many values were refused by
// Validate, so that a caller can check the values did reach it.
template <typename Config>
int ExpectValidateNamesTableFields(const std::vector<ConfigField<Config>>& fields,
                                   const Config& base, const std::string& prefix = "") {
  std::set<std::string> names;
  for (const auto& f : fields) names.insert(prefix + f.name);
  int refused = 0;
  for (const auto& f : fields) {
    for (const std::string value : {"-1", "0", "1", "100000", "-1e9", "0.5", "bogus", ""}) {
      Config c = base;
      try {
        f.set(c, value);
      } catch (const InputError&) {
        continue;  // refused while parsing, before Validate
      }
      try {
        c.Validate();
      } catch (const InputError& e) {
        ++refused;
        const std::string& source = e.source();
        size_t start = 0;
        while (true) {
          const size_t slash = source.find('/', start);
          const std::string part = source.substr(start, slash - start);
          EXPECT_TRUE(names.count(part))
              << f.name << " = '" << value << "': the error names '" << part
              << "', which is not a field of the table: " << e.what();
          if (slash == std::string::npos) break;
          start = slash + 1;
        }
      }
    }
  }
  return refused;
}

}  // namespace test
}  // namespace adaptive_mvs
