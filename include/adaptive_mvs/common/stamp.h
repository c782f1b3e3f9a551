// Time stamps of frames as integer nanoseconds since an epoch (ROS time: sec * 1e9 + nsec), so
// that a stamp survives the round trip from a message to the outputs exactly.
#pragma once

#include <cmath>
#include <cstdint>
#include <iomanip>
#include <sstream>
#include <string>

namespace adaptive_mvs {

using StampNs = int64_t;

constexpr StampNs kNsPerSecond = 1000000000;

// Seconds as a double, computed as ROS's Time::toSec() does (whole seconds plus nanoseconds).
inline double StampSeconds(StampNs t) {
  const StampNs sec = t / kNsPerSecond, nsec = t % kNsPerSecond;
  return static_cast<double>(sec) + 1e-9 * static_cast<double>(nsec);
}

// The nearest stamp to `seconds` (tests and tools that count in seconds).
inline StampNs StampFromSeconds(double seconds) {
  return static_cast<StampNs>(std::llround(seconds * 1e9));
}

// "sec.nnnnnnnnn", as rostopic prints a stamp (non-negative stamps).
inline std::string StampText(StampNs t) {
  std::ostringstream s;
  s << t / kNsPerSecond << "." << std::setw(9) << std::setfill('0') << t % kNsPerSecond;
  return s.str();
}

}  // namespace adaptive_mvs
