#include "bag_tool_common.h"

#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

namespace adaptive_mvs::tools {
namespace {

volatile std::sig_atomic_t g_interrupts = 0;

void OnInterrupt(int signal_number) {
  if (g_interrupts < 2) {
    g_interrupts = g_interrupts + 1;
    return;
  }
  // The third: the default action (the program ends at once).
  std::signal(signal_number, SIG_DFL);
  std::raise(signal_number);
}

}  // namespace

InterruptWatcher::InterruptWatcher(std::function<void()> on_interrupt)
    : thread_([this, f = std::move(on_interrupt)] {
        while (!done_) {
          if (Interrupted()) {
            f();
            return;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
      }) {}

InterruptWatcher::~InterruptWatcher() {
  done_ = true;
  thread_.join();
}

Eigen::Isometry3d OpticalInBodyFrame() {
  Eigen::Matrix3d R;
  // Columns: the optical x (right), y (down), z (forward) axes in body coordinates.
  // clang-format off
  R << 0,  0, 1,
      -1,  0, 0,
       0, -1, 0;
  // clang-format on
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  return T;
}

std::string CameraInfoTopicFor(const std::string& image_topic) {
  const size_t slash = image_topic.rfind('/');
  if (slash == std::string::npos) return "camera_info";
  return image_topic.substr(0, slash + 1) + "camera_info";
}

void InstallInterruptHandler() {
  g_interrupts = 0;
  struct sigaction action {};
  action.sa_handler = OnInterrupt;
  sigemptyset(&action.sa_mask);
  action.sa_flags = 0;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool Interrupted() { return g_interrupts != 0; }
int InterruptCount() { return g_interrupts; }

std::string Fixed(double value, int digits) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << value;
  return s.str();
}

std::string HumanBytes(uintmax_t bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(bytes);
  int u = 0;
  while (v >= 1024 && u < 4) {
    v /= 1024;
    ++u;
  }
  return Fixed(v, u == 0 ? 0 : 1) + " " + units[u];
}

std::string HumanSeconds(double seconds) {
  if (!(seconds >= 0) || seconds > 1e7) return "?";
  const long s = static_cast<long>(seconds + 0.5);
  char buffer[32];
  if (s < 60) {
    std::snprintf(buffer, sizeof(buffer), "%ld s", s);
  } else if (s < 3600) {
    std::snprintf(buffer, sizeof(buffer), "%ld min %02ld s", s / 60, s % 60);
  } else {
    std::snprintf(buffer, sizeof(buffer), "%ld h %02ld min", s / 3600, (s % 3600) / 60);
  }
  return buffer;
}

ProgressLine::ProgressLine(double log_every_s)
    : tty_(::isatty(STDERR_FILENO) != 0), log_every_s_(log_every_s) {}

void ProgressLine::Update(const std::string& text, bool force) {
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_).count();
  if (drawn_ && !force && since < (tty_ ? 0.2 : log_every_s_)) return;
  last_ = now;
  drawn_ = true;
  if (tty_) {
    // Pad over the remains of a longer previous line.
    const std::string pad(last_length_ > text.size() ? last_length_ - text.size() : 0, ' ');
    std::cerr << "\r" << text << pad << std::flush;
    last_length_ = text.size();
  } else {
    std::cerr << text << "\n" << std::flush;
  }
}

void ProgressLine::Finish() {
  if (tty_ && drawn_) std::cerr << "\n" << std::flush;
  drawn_ = false;
  last_length_ = 0;
}

}  // namespace adaptive_mvs::tools
