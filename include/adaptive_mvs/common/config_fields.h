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
  // The member the field reads and writes, inside a given config: lets Validate name a member
  // after its field (ConfigFieldNames below).
  std::function<const void*(const Config&)> address;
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
  f.address = [member](const Config& c) -> const void* { return &(c.*member); };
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
  f.address = [address = inner.address, sub](const Config& c) { return address(c.*sub); };
  return f;
}

// Every field of `inner` as a field of Config, in order (NestConfigField each).
template <typename Config, typename Sub>
void AppendNestedConfigFields(const std::vector<ConfigField<Sub>>& inner, Sub Config::*sub,
                              std::vector<ConfigField<Config>>* fields) {
  for (const auto& f : inner) fields->push_back(NestConfigField(f, sub));
}

// A field bound to `member` of the Sub that Config holds at `sub`.
template <typename Config, typename Sub, typename T>
ConfigField<Config> MakeNestedConfigField(const std::string& name, const std::string& help,
                                          Sub Config::*sub, T Sub::*member) {
  return NestConfigField(MakeConfigField(name, help, member), sub);
}

// The names that one config object's members have in the tables it was read through, so that
// Validate says "adaptation_lr: must be in (0, 1)" with the name the user wrote, whichever
// front end (YAML and flags through a table, a tool's own flags) the value came through:
//   const ConfigFieldNamer name(MyConfigFields(), *this);
//   if (!(lr > 0)) throw InputError(name(lr), "must be > 0");
// Names added first win, so a caller's names (a tool's flags, an outer config's prefixed
// fields) override a struct's own. Members are leaves (a number, a string, a list): a nested
// struct shares its first member's address.
class ConfigFieldNamer {
 public:
  ConfigFieldNamer() = default;
  template <typename Config>
  ConfigFieldNamer(const std::vector<ConfigField<Config>>& fields, const Config& config) {
    Add(fields, config);
  }
  template <typename Config>
  ConfigFieldNamer& Add(const std::vector<ConfigField<Config>>& fields, const Config& config) {
    for (const auto& f : fields) AddAddress(f.address(config), f.name);
    return *this;
  }
  // One name given by hand, e.g. the command-line flag bound to `member`.
  template <typename T>
  ConfigFieldNamer& AddName(const T& member, const std::string& name) {
    return AddAddress(static_cast<const void*>(&member), name);
  }

  // The name of the field bound to `member`. A member that nothing names is a defect of the
  // tables, not of the input: std::logic_error.
  template <typename T>
  const std::string& operator()(const T& member) const {
    return Find(static_cast<const void*>(&member));
  }

 private:
  ConfigFieldNamer& AddAddress(const void* member, const std::string& name);
  const std::string& Find(const void* member) const;
  std::vector<std::pair<const void*, std::string>> names_;
};

// The check of one field in a Validate: InputError(name, what) unless ok.
inline void RequireField(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw InputError(name, what);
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
