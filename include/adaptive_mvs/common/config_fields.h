// One table of fields per Config struct drives its YAML file, its command-line flags and (in the
// ROS adapter) its parameters: each field has a name, a help line and text accessors, so every
// front end reads and validates values the same way.
#pragma once

#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/text_values.h"

namespace adaptive_mvs {

template <typename Config>
struct ConfigField {
  std::string name;  // as in YAML, --name on the command line, ~name as a ROS parameter
  std::string help;
  std::function<void(Config&, const std::string&)> set;  // throws InputError naming the field
  std::function<std::string(const Config&)> get;
};

// A field bound to a member of type bool, int, int64_t, uint64_t, size_t, double, std::string
// or std::vector<double>.
template <typename Config, typename T>
ConfigField<Config> MakeConfigField(const std::string& name, const std::string& help,
                                    T Config::*member) {
  ConfigField<Config> f;
  f.name = name;
  f.help = help;
  f.set = [member, name](Config& c, const std::string& v) {
    if constexpr (std::is_same_v<T, bool>) {
      c.*member = ParseBoolValue(v, name);
    } else if constexpr (std::is_same_v<T, double>) {
      c.*member = ParseDoubleValue(v, name);
    } else if constexpr (std::is_same_v<T, std::string>) {
      c.*member = TrimSpaces(v);
    } else if constexpr (std::is_same_v<T, std::vector<double>>) {
      c.*member = ParseDoubleListValue(v, name);
    } else if constexpr (std::is_unsigned_v<T>) {
      const int64_t i = ParseIntValue(v, name);
      if (i < 0) throw InputError(name, "must not be negative, got " + v);
      c.*member = static_cast<T>(i);
    } else {
      const int64_t i = ParseIntValue(v, name);
      if (i < std::numeric_limits<T>::min() || i > std::numeric_limits<T>::max()) {
        throw InputError(name, "value " + v + " is out of range");
      }
      c.*member = static_cast<T>(i);
    }
  };
  f.get = [member](const Config& c) -> std::string {
    if constexpr (std::is_same_v<T, bool>) {
      return c.*member ? "true" : "false";
    } else if constexpr (std::is_same_v<T, double>) {
      return FormatDoubleValue(c.*member);
    } else if constexpr (std::is_same_v<T, std::string>) {
      return c.*member;
    } else if constexpr (std::is_same_v<T, std::vector<double>>) {
      std::string s = "[";
      for (size_t i = 0; i < (c.*member).size(); ++i) {
        s += (i ? ", " : "") + FormatDoubleValue((c.*member)[i]);
      }
      return s + "]";
    } else {
      return std::to_string(c.*member);
    }
  };
  return f;
}

// `inner`, a field of Sub, as a field of Config that holds its Sub at `sub`: the same name, help
// and parsing. Nests to any depth (a field of a struct inside a struct inside Config).
template <typename Config, typename Sub>
ConfigField<Config> NestConfigField(ConfigField<Sub> inner, Sub Config::*sub) {
  ConfigField<Config> f;
  f.name = inner.name;
  f.help = inner.help;
  f.set = [set = inner.set, sub](Config& c, const std::string& v) { set(c.*sub, v); };
  f.get = [get = inner.get, sub](const Config& c) { return get(c.*sub); };
  return f;
}

// A field bound to `member` of the Sub that Config holds at `sub`.
template <typename Config, typename Sub, typename T>
ConfigField<Config> MakeNestedConfigField(const std::string& name, const std::string& help,
                                          Sub Config::*sub, T Sub::*member) {
  return NestConfigField(MakeConfigField(name, help, member), sub);
}

// The names of a table's fields, in table order.
template <typename Config>
std::vector<std::string> ConfigFieldNames(const std::vector<ConfigField<Config>>& fields) {
  std::vector<std::string> names;
  names.reserve(fields.size());
  for (const auto& f : fields) names.push_back(f.name);
  return names;
}

// The top-level mapping of a YAML file as (key, value text) pairs in file order; a list value
// becomes "[a,b]". Throws InputError(path, ...) for a missing or malformed file, or a value that
// is itself a mapping. An empty file gives no pairs.
std::vector<std::pair<std::string, std::string>> ReadYamlKeyValues(const std::string& path);

template <typename Config>
const ConfigField<Config>* FindConfigField(const std::vector<ConfigField<Config>>& fields,
                                           const std::string& name) {
  for (const auto& f : fields) {
    if (f.name == name) return &f;
  }
  return nullptr;
}

// Sets each named field; an unknown key is an InputError(source, ...) that lists the valid ones.
template <typename Config>
void ApplyConfigValues(const std::vector<std::pair<std::string, std::string>>& values,
                       const std::vector<ConfigField<Config>>& fields, const std::string& source,
                       Config* config) {
  for (const auto& [key, value] : values) {
    const ConfigField<Config>* field = FindConfigField(fields, key);
    if (!field) {
      std::string names;
      for (const auto& f : fields) names += " " + f.name;
      throw InputError(source, "unknown key '" + key + "'; valid keys:" + names);
    }
    try {
      field->set(*config, value);
    } catch (const InputError& e) {
      throw InputError(source, e.what());
    }
  }
}

// Every field as "name: value  # help" lines.
template <typename Config>
std::string ConfigToYamlText(const std::vector<ConfigField<Config>>& fields, const Config& config) {
  std::ostringstream s;
  for (const auto& f : fields) s << f.name << ": " << f.get(config) << "  # " << f.help << "\n";
  return s.str();
}

}  // namespace adaptive_mvs
