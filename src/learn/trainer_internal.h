// What the trainer's sources (src/learn/trainer*.cpp, src/learn/training_log.cpp) share.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace adaptive_mvs {

struct ValidationResult;

namespace trainer_internal {

// A number of the logs and messages: 6 significant digits, "" when it is not finite.
std::string Num(double v);
// A validation as summary.json records it (non-finite values as null).
nlohmann::json ValidationJson(const ValidationResult& v);

}  // namespace trainer_internal
}  // namespace adaptive_mvs
