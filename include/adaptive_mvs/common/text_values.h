// Parsing and printing of config values given as text (YAML scalars, command-line flags, ROS
// parameters converted to text). Every parser throws InputError(name, ...) quoting the text.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace adaptive_mvs {

std::string TrimSpaces(const std::string& s);
double ParseDoubleValue(const std::string& text, const std::string& name);  // finite only
int64_t ParseIntValue(const std::string& text, const std::string& name);
bool ParseBoolValue(const std::string& text,
                    const std::string& name);  // true/false/1/0/yes/no/on/off
// "[1, 2.5]" or "1,2.5".
std::vector<double> ParseDoubleListValue(const std::string& text, const std::string& name);
// Shortest text that reads back to the same double.
std::string FormatDoubleValue(double v);

}  // namespace adaptive_mvs
