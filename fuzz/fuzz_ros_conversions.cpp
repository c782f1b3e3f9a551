// The ROS message conversions of the node: sensor_msgs/Image (any encoding, size, step and data
// length) to the core's RGB float image, and sensor_msgs/CameraInfo (K, D, size) to intrinsics
// for an image of a given size. Fields are drawn from the input.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "adaptive_mvs/ros/conversions.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzedDataProvider in(data, size);
  static const char* kEncodings[] = {"rgb8",  "bgr8",  "rgba8",       "bgra8",  "mono8", "mono16",
                                     "16UC1", "32FC1", "bayer_rggb8", "yuv422", ""};
  if (in.ConsumeBool()) {
    sensor_msgs::Image msg;
    msg.encoding = in.ConsumeBool() ? kEncodings[in.ConsumeIntegralInRange<size_t>(0, 10)]
                                    : in.ConsumeRandomLengthString(16);
    msg.width = in.ConsumeIntegralInRange<uint32_t>(0, 64);
    msg.height = in.ConsumeIntegralInRange<uint32_t>(0, 64);
    if (in.ConsumeBool()) {  // any value, as a malformed message can carry
      msg.width = in.ConsumeIntegral<uint32_t>();
      msg.height = in.ConsumeIntegral<uint32_t>();
    }
    msg.step = in.ConsumeBool() ? msg.width * 3 : in.ConsumeIntegral<uint32_t>();
    msg.is_bigendian = in.ConsumeBool();
    const std::vector<uint8_t> bytes = in.ConsumeRemainingBytes<uint8_t>();
    msg.data.assign(bytes.begin(), bytes.end());
    amvs_fuzz::ExpectCleanResult([&] {
      const cv::Mat rgb = adaptive_mvs_ros::ImageToRgbFloat(msg);
      if (rgb.type() != CV_32FC3 || rgb.cols != static_cast<int>(msg.width) ||
          rgb.rows != static_cast<int>(msg.height)) {
        std::fprintf(stderr, "ImageToRgbFloat: wrong type or size without an error\n");
        std::abort();
      }
    });
  } else {
    sensor_msgs::CameraInfo info;
    info.width = in.ConsumeIntegralInRange<uint32_t>(0, 4096);
    info.height = in.ConsumeIntegralInRange<uint32_t>(0, 4096);
    for (double& k : info.K) k = in.ConsumeFloatingPoint<double>();
    info.D.resize(in.ConsumeIntegralInRange<size_t>(0, 8));
    for (double& d : info.D) d = in.ConsumeBool() ? 0.0 : in.ConsumeFloatingPoint<double>();
    info.distortion_model = in.ConsumeBool() ? "plumb_bob" : in.ConsumeRandomLengthString(12);
    const int w = in.ConsumeIntegralInRange<int>(-1, 4096);
    const int h = in.ConsumeIntegralInRange<int>(-1, 4096);
    amvs_fuzz::ExpectCleanResult([&] {
      const adaptive_mvs::PinholeCamera cam = adaptive_mvs_ros::CameraInfoToPinhole(info, w, h);
      if (!std::isfinite(cam.fx()) || !std::isfinite(cam.fy()) || !(cam.fx() > 0) ||
          !(cam.fy() > 0) || !std::isfinite(cam.cx()) || !std::isfinite(cam.cy())) {
        std::fprintf(stderr, "CameraInfoToPinhole accepted fx=%g fy=%g cx=%g cy=%g\n", cam.fx(),
                     cam.fy(), cam.cx(), cam.cy());
        std::abort();
      }
    });
  }
  return 0;
}
