#include "adaptive_mvs/ros/conversions.h"

#include <gtest/gtest.h>
#include <sensor_msgs/image_encodings.h>

#include <cmath>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs_ros {
namespace {

sensor_msgs::Image MakeImage(const std::string& encoding, int channels, int w = 4, int h = 3) {
  sensor_msgs::Image msg;
  msg.header.frame_id = "camera";
  msg.encoding = encoding;
  msg.width = w;
  msg.height = h;
  msg.step = w * channels + 2;  // padded rows must be honoured
  msg.data.assign(msg.step * h, 0);
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      for (int k = 0; k < channels; ++k) msg.data[r * msg.step + c * channels + k] = 10 * (k + 1);
    }
  }
  return msg;
}

TEST(ConversionsTest, ColourEncodingsGiveRgbFloat) {
  const cv::Mat rgb = ImageToRgbFloat(MakeImage("rgb8", 3));
  ASSERT_EQ(rgb.type(), CV_32FC3);
  EXPECT_NEAR(rgb.at<cv::Vec3f>(2, 3)[0], 10 / 255.0, 1e-6);
  EXPECT_NEAR(rgb.at<cv::Vec3f>(2, 3)[2], 30 / 255.0, 1e-6);
  const cv::Mat bgr = ImageToRgbFloat(MakeImage("bgr8", 3));
  EXPECT_NEAR(bgr.at<cv::Vec3f>(1, 1)[0], 30 / 255.0, 1e-6);  // channels swapped to RGB
  const cv::Mat bgra = ImageToRgbFloat(MakeImage("bgra8", 4));
  EXPECT_NEAR(bgra.at<cv::Vec3f>(0, 0)[0], 30 / 255.0, 1e-6);
  const cv::Mat rgba = ImageToRgbFloat(MakeImage("rgba8", 4));
  EXPECT_NEAR(rgba.at<cv::Vec3f>(0, 0)[1], 20 / 255.0, 1e-6);
  const cv::Mat mono = ImageToRgbFloat(MakeImage("mono8", 1));
  EXPECT_NEAR(mono.at<cv::Vec3f>(0, 0)[2], 10 / 255.0, 1e-6);  // replicated
}

TEST(ConversionsTest, RgbFloatRoundTripsThroughRgb8) {
  cv::Mat rgb(3, 5, CV_32FC3, cv::Scalar(0.2f, 0.4f, 0.6f));
  std_msgs::Header header;
  header.frame_id = "camera";
  const sensor_msgs::Image msg = RgbFloatToImageMsg(rgb, header);
  EXPECT_EQ(msg.encoding, "rgb8");
  EXPECT_EQ(msg.data[2], 153);  // 0.6 * 255
  const cv::Mat back = ImageToRgbFloat(msg);
  EXPECT_NEAR(back.at<cv::Vec3f>(2, 4)[1], 0.4f, 1.0f / 255);
}

TEST(ConversionsTest, RefusesOtherEncodingsNamingThem) {
  try {
    ImageToRgbFloat(MakeImage("bayer_rggb8", 1));
    FAIL() << "bayer accepted";
  } catch (const adaptive_mvs::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bayer_rggb8"), std::string::npos);
  }
  sensor_msgs::Image truncated = MakeImage("rgb8", 3);
  truncated.data.resize(5);
  EXPECT_THROW(ImageToRgbFloat(truncated), adaptive_mvs::InputError);
}

TEST(ConversionsTest, CameraInfoIsRescaledOrRefused) {
  sensor_msgs::CameraInfo info;
  info.width = 640;
  info.height = 480;
  info.K = {525, 0, 319.5, 0, 525, 239.5, 0, 0, 1};
  const auto same = CameraInfoToPinhole(info, 640, 480);
  EXPECT_DOUBLE_EQ(same.fx(), 525);
  const auto half = CameraInfoToPinhole(info, 320, 240);
  EXPECT_DOUBLE_EQ(half.fx(), 262.5);
  EXPECT_DOUBLE_EQ(half.cx(), 159.5);
  EXPECT_THROW(CameraInfoToPinhole(info, 640, 640), adaptive_mvs::InputError);
  info.D = {0.1, 0, 0, 0, 0};
  EXPECT_THROW(CameraInfoToPinhole(info, 640, 480), adaptive_mvs::InputError);
  info.D.clear();
  info.K[0] = 0;
  EXPECT_THROW(CameraInfoToPinhole(info, 640, 480), adaptive_mvs::InputError);
}

TEST(ConversionsTest, TransformsRoundTrip) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1, -2, 0.5);
  EXPECT_TRUE(TransformToIsometry(IsometryToTransform(T)).isApprox(T, 1e-12));
  geometry_msgs::Transform zero;
  zero.rotation.w = 0;
  EXPECT_THROW(TransformToIsometry(zero), adaptive_mvs::InputError);
}

TEST(ConversionsTest, DepthFollowsRep118) {
  cv::Mat depth(2, 3, CV_32FC1, cv::Scalar(1.5f));
  depth.at<float>(0, 1) = 0.f;
  depth.at<float>(1, 2) = std::nanf("");
  std_msgs::Header header;
  header.frame_id = "camera_optical";
  const sensor_msgs::Image msg = DepthToImageMsg(depth, header);
  EXPECT_EQ(msg.encoding, "32FC1");
  EXPECT_EQ(msg.header.frame_id, "camera_optical");
  const float* data = reinterpret_cast<const float*>(msg.data.data());
  EXPECT_FLOAT_EQ(data[0], 1.5f);
  EXPECT_TRUE(std::isnan(data[1]));
  const cv::Mat back = ImageMsgToDepth(msg);
  EXPECT_FLOAT_EQ(back.at<float>(0, 0), 1.5f);
  EXPECT_FLOAT_EQ(back.at<float>(0, 1), 0.f);
  EXPECT_FLOAT_EQ(back.at<float>(1, 2), 0.f);
  sensor_msgs::Image mm = MakeImage("16UC1", 2, 2, 2);
  mm.data[0] = 0xE8;  // 1000 mm, little endian
  mm.data[1] = 0x03;
  EXPECT_FLOAT_EQ(ImageMsgToDepth(mm).at<float>(0, 0), 1.0f);
}

}  // namespace
}  // namespace adaptive_mvs_ros
