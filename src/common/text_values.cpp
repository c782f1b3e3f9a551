#include "adaptive_mvs/common/text_values.h"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {

std::string TrimSpaces(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t");
  return s.substr(a, b - a + 1);
}

double ParseDoubleValue(const std::string& text, const std::string& name) {
  const std::string t = TrimSpaces(text);
  // strtod, not stod: a denormal (which stod reports as out of range) is a number.
  // Underflow to zero (1e-400) is refused like overflow.
  char* end = nullptr;
  errno = 0;
  const double v = t.empty() ? 0.0 : std::strtod(t.c_str(), &end);
  const bool underflow = errno == ERANGE && v == 0.0;
  const size_t used = t.empty() ? 0 : static_cast<size_t>(end - t.c_str());
  if (used == 0 || used != t.size() || !std::isfinite(v) || underflow) {
    throw InputError(name, "expected a number, found '" + text + "'");
  }
  return v;
}

int64_t ParseIntValue(const std::string& text, const std::string& name) {
  const double v = ParseDoubleValue(text, name);
  if (v != std::floor(v) || std::fabs(v) > 9e15) {
    throw InputError(name, "expected a whole number, found '" + text + "'");
  }
  return static_cast<int64_t>(v);
}

bool ParseBoolValue(const std::string& text, const std::string& name) {
  const std::string t = TrimSpaces(text);
  if (t == "true" || t == "True" || t == "1" || t == "yes" || t == "on") return true;
  if (t == "false" || t == "False" || t == "0" || t == "no" || t == "off") return false;
  throw InputError(name, "expected true or false, found '" + text + "'");
}

std::vector<double> ParseDoubleListValue(const std::string& text, const std::string& name) {
  std::string t = TrimSpaces(text);
  if (!t.empty() && t.front() == '[' && t.back() == ']') t = t.substr(1, t.size() - 2);
  std::vector<double> out;
  std::stringstream s(t);
  std::string token;
  while (std::getline(s, token, ',')) {
    if (TrimSpaces(token).empty()) continue;
    out.push_back(ParseDoubleValue(token, name));
  }
  return out;
}

std::string FormatDoubleValue(double v) {
  for (int p = 1; p <= std::numeric_limits<double>::max_digits10; ++p) {
    std::ostringstream t;
    t << std::setprecision(p) << v;
    if (std::strtod(t.str().c_str(), nullptr) == v) return t.str();  // no throw at the limits
  }
  std::ostringstream s;
  s << std::setprecision(std::numeric_limits<double>::max_digits10) << v;
  return s.str();
}

std::vector<std::pair<std::string, std::string>> ReadYamlKeyValues(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw InputError(path, "cannot open the config file (missing or unreadable)");
  } catch (const YAML::Exception& e) {
    throw InputError(path, std::string("malformed YAML: ") + e.what());
  }
  std::vector<std::pair<std::string, std::string>> out;
  if (root.IsNull()) return out;
  if (!root.IsMap()) throw InputError(path, "expected a mapping of key: value");
  for (const auto& kv : root) {
    const std::string key = kv.first.as<std::string>();
    std::string value;
    if (kv.second.IsSequence()) {
      value = "[";
      for (size_t i = 0; i < kv.second.size(); ++i) {
        if (!kv.second[i].IsScalar()) throw InputError(path, "key '" + key + "': nested lists");
        value += (i ? "," : "") + kv.second[i].as<std::string>();
      }
      value += "]";
    } else if (kv.second.IsScalar()) {
      value = kv.second.as<std::string>();
    } else if (kv.second.IsNull()) {
      value = "";
    } else {
      throw InputError(path, "key '" + key + "' needs a value or a list, not a mapping");
    }
    out.emplace_back(key, value);
  }
  return out;
}

ConfigFieldNamer& ConfigFieldNamer::AddAddress(const void* member, const std::string& name) {
  for (const auto& [address, known] : names_) {
    if (address == member) return *this;  // the first name given wins
  }
  names_.emplace_back(member, name);
  return *this;
}

const std::string& ConfigFieldNamer::Find(const void* member) const {
  for (const auto& [address, name] : names_) {
    if (address == member) return name;
  }
  throw std::logic_error(
      "ConfigFieldNamer: no field of the config's tables is bound to this "
      "member (add it to the table or name it with AddName)");
}

}  // namespace adaptive_mvs
