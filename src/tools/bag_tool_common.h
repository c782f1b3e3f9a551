// What `amvs make-bag` and `amvs adapt-bag` share: the camera frame conventions of the bags
// they exchange, Ctrl-C handling and the progress line.
#pragma once

#include <Eigen/Geometry>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>

namespace adaptive_mvs::tools {

// Defaults shared by both commands, so a bag written by make-bag is read by adapt-bag without
// flags.
inline constexpr const char* kDefaultImageTopic = "/camera/image_raw";
inline constexpr const char* kDefaultCameraInfoTopic = "/camera/camera_info";
inline constexpr const char* kDefaultDepthTopic = "/camera/depth/image";
inline constexpr const char* kDefaultWorldFrame = "world";
inline constexpr const char* kDefaultBodyFrame = "camera_link";
inline constexpr const char* kDefaultCameraFrame = "camera_optical";

// REP 103: the optical frame (z forward, x right, y down) in the body frame of the camera
// (x forward, y left, z up): T_body_optical.
Eigen::Isometry3d OpticalInBodyFrame();

// "<dir of topic>/camera_info": where a camera's CameraInfo lives beside its image topic
// ("/camera/depth/image" -> "/camera/depth/camera_info").
std::string CameraInfoTopicFor(const std::string& image_topic);

// SIGINT / SIGTERM are counted: the first sets the flag that Interrupted() reports, so a long
// loop can stop at a clean point; the second (InterruptCount() == 2) asks to stop waiting for
// work in flight and write what is done; the third ends the program at once.
void InstallInterruptHandler();
bool Interrupted();
int InterruptCount();

// Runs `on_interrupt` once, on its own thread, when Ctrl-C arrives while it exists (it polls
// Interrupted() every 50 ms).
class InterruptWatcher {
 public:
  explicit InterruptWatcher(std::function<void()> on_interrupt);
  ~InterruptWatcher();

 private:
  std::atomic<bool> done_{false};
  std::thread thread_;
};

std::string Fixed(double value, int digits);
std::string HumanBytes(uintmax_t bytes);
std::string HumanSeconds(double seconds);  // "42 s", "3 min 05 s", "1 h 02 min"

// A status line on stderr: redrawn in place on a terminal (at most 5 times a second), one line
// every `log_every_s` seconds otherwise (logs and CI stay readable).
class ProgressLine {
 public:
  explicit ProgressLine(double log_every_s = 10.0);
  // `force` draws even when the last update was moments ago (the final state).
  void Update(const std::string& text, bool force = false);
  // Ends the line on a terminal so the next output starts on a fresh one.
  void Finish();

 private:
  bool tty_;
  double log_every_s_;
  bool drawn_ = false;
  size_t last_length_ = 0;
  std::chrono::steady_clock::time_point last_;
};

}  // namespace adaptive_mvs::tools
