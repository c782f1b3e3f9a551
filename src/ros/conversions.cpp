#include "adaptive_mvs/ros/conversions.h"

#include <cv_bridge/cv_bridge.h>
#include <sensor_msgs/image_encodings.h>
#include <sensor_msgs/point_cloud2_iterator.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/common/text_values.h"

namespace adaptive_mvs_ros {
namespace enc = sensor_msgs::image_encodings;
using adaptive_mvs::InputError;
using adaptive_mvs::PinholeCamera;

namespace {

// Wraps the message bytes without copying after checking that they are consistent.
cv::Mat WrapImage(const sensor_msgs::Image& msg, int cv_type, const std::string& what) {
  const size_t elem = CV_ELEM_SIZE(cv_type);
  if (msg.width == 0 || msg.height == 0) throw InputError(what, "image has zero size");
  if (msg.step < msg.width * elem || msg.data.size() < static_cast<size_t>(msg.step) * msg.height) {
    throw InputError(what, "image data does not match its size: " + std::to_string(msg.width) +
                               "x" + std::to_string(msg.height) + " " + msg.encoding +
                               " with step " + std::to_string(msg.step) + " needs " +
                               std::to_string(static_cast<size_t>(msg.step) * msg.height) +
                               " bytes, message has " + std::to_string(msg.data.size()));
  }
  const size_t channel_bytes = CV_ELEM_SIZE1(cv_type);
  if (msg.step % channel_bytes != 0) {
    throw InputError(what, "image row step " + std::to_string(msg.step) +
                               " is not a multiple "
                               "of the " +
                               std::to_string(channel_bytes) + "-byte channels of " + msg.encoding);
  }
  const bool host_big_endian = [] {
    const uint16_t one = 1;
    uint8_t first;
    std::memcpy(&first, &one, 1);
    return first == 0;
  }();
  if (elem / CV_MAT_CN(cv_type) > 1 && static_cast<bool>(msg.is_bigendian) != host_big_endian) {
    throw InputError(what,
                     "image byte order differs from this machine's; republish it in "
                     "native byte order");
  }
  return cv::Mat(static_cast<int>(msg.height), static_cast<int>(msg.width), cv_type,
                 const_cast<uint8_t*>(msg.data.data()), msg.step);
}

}  // namespace

bool IsSupportedEncoding(const std::string& e) {
  // What cv_bridge converts to RGB: colour (8/16 bit, with or without alpha), mono, Bayer
  // (debayered here), YUV 4:2:2 (UYVY).
  return enc::isColor(e) || enc::isMono(e) || enc::isBayer(e) || e == enc::YUV422;
}

std::string SupportedEncodingsText() {
  return "rgb8/16, bgr8/16, rgba/bgra8/16, mono8/16, bayer_*8/16 or yuv422";
}

cv::Mat ImageToRgbFloat(const sensor_msgs::Image& msg) {
  const std::string what = "image (frame '" + msg.header.frame_id + "')";
  if (!IsSupportedEncoding(msg.encoding)) {
    throw InputError(what, "unsupported encoding '" + msg.encoding +
                               "'; publish a camera "
                               "image: " +
                               SupportedEncodingsText());
  }
  // The size, the step and the byte order checked before cv_bridge reads the buffer.
  const int bits = enc::bitDepth(msg.encoding);
  const int channels = enc::numChannels(msg.encoding);
  WrapImage(msg, CV_MAKETYPE(bits == 16 ? CV_16U : CV_8U, channels), what);
  // 16-bit images keep their 16 bits to the float conversion.
  const bool sixteen = bits == 16;
  cv_bridge::CvImagePtr rgb;
  try {
    rgb = cv_bridge::toCvCopy(msg, sixteen ? enc::RGB16 : enc::RGB8);
  } catch (const std::exception& e) {  // cv_bridge::Exception, cv::Exception
    throw InputError(what, "cannot convert " + msg.encoding + " to RGB: " + e.what());
  }
  cv::Mat out;
  rgb->image.convertTo(out, CV_32FC3, sixteen ? 1.0 / 65535.0 : 1.0 / 255.0);
  return out;
}

sensor_msgs::Image RgbFloatToImageMsg(const cv::Mat& rgb, const std_msgs::Header& header) {
  if (rgb.type() != CV_32FC3) throw InputError("image", "expected a CV_32FC3 RGB image");
  cv::Mat rgb8;
  rgb.convertTo(rgb8, CV_8UC3, 255.0);
  sensor_msgs::Image msg;
  cv_bridge::CvImage(header, enc::RGB8, rgb8).toImageMsg(msg);
  return msg;
}

PinholeCamera CameraInfoToPinhole(const sensor_msgs::CameraInfo& info, int image_width,
                                  int image_height) {
  const std::string what = "camera_info (frame '" + info.header.frame_id + "')";
  if (info.K[0] <= 0 || info.K[4] <= 0) {
    throw InputError(what,
                     "K is empty or has non-positive focal lengths (is the camera "
                     "calibrated?)");
  }
  for (double d : info.D) {
    if (std::abs(d) > 1e-9) {
      throw InputError(what,
                       "non-zero distortion coefficients: feed rectified images "
                       "(image_proc's image_rect_color) with their camera_info");
    }
  }
  Eigen::Matrix3d K;
  K << info.K[0], info.K[1], info.K[2], info.K[3], info.K[4], info.K[5], info.K[6], info.K[7],
      info.K[8];
  const int w = static_cast<int>(info.width), h = static_cast<int>(info.height);
  if (w <= 0 || h <= 0) throw InputError(what, "width or height is zero");
  PinholeCamera camera = PinholeCamera::FromK(K, w, h, what);
  if (w == image_width && h == image_height) return camera;
  const double aspect_info = static_cast<double>(w) / h;
  const double aspect_image = static_cast<double>(image_width) / image_height;
  if (std::abs(aspect_info - aspect_image) > 0.01 * aspect_image) {
    throw InputError(what, "is for a " + std::to_string(w) + "x" + std::to_string(h) +
                               " image but the image is " + std::to_string(image_width) + "x" +
                               std::to_string(image_height) +
                               " with another aspect ratio; publish a matching camera_info");
  }
  return camera.Resized(image_width, image_height);
}

sensor_msgs::CameraInfo PinholeToCameraInfo(const PinholeCamera& camera,
                                            const std_msgs::Header& header) {
  sensor_msgs::CameraInfo info;
  info.header = header;
  info.width = camera.width();
  info.height = camera.height();
  info.distortion_model = "plumb_bob";
  info.D.assign(5, 0.0);
  info.K = {camera.fx(), 0, camera.cx(), 0, camera.fy(), camera.cy(), 0, 0, 1};
  info.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  info.P = {camera.fx(), 0, camera.cx(), 0, 0, camera.fy(), camera.cy(), 0, 0, 0, 1, 0};
  return info;
}

Eigen::Isometry3d TransformToIsometry(const geometry_msgs::Transform& t) {
  Eigen::Quaterniond q(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
  if (!(q.norm() > 1e-6) || !std::isfinite(q.norm())) {
    throw InputError("transform", "rotation quaternion has zero or non-finite norm");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(t.translation.x, t.translation.y, t.translation.z);
  if (!T.translation().allFinite()) throw InputError("transform", "translation is not finite");
  return T;
}

Eigen::Isometry3d PoseToIsometry(const geometry_msgs::Pose& p) {
  geometry_msgs::Transform t;
  t.translation.x = p.position.x;
  t.translation.y = p.position.y;
  t.translation.z = p.position.z;
  t.rotation = p.orientation;
  return TransformToIsometry(t);
}

geometry_msgs::Transform IsometryToTransform(const Eigen::Isometry3d& T) {
  geometry_msgs::Transform t;
  const Eigen::Quaterniond q(T.linear());
  t.rotation.w = q.w();
  t.rotation.x = q.x();
  t.rotation.y = q.y();
  t.rotation.z = q.z();
  t.translation.x = T.translation().x();
  t.translation.y = T.translation().y();
  t.translation.z = T.translation().z();
  return t;
}

sensor_msgs::Image DepthToImageMsg(const cv::Mat& depth, const std_msgs::Header& header) {
  if (depth.type() != CV_32FC1) throw InputError("depth", "expected a CV_32FC1 depth map");
  cv::Mat out(depth.size(), CV_32FC1);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int r = 0; r < depth.rows; ++r) {
    const float* in = depth.ptr<float>(r);
    float* o = out.ptr<float>(r);
    for (int c = 0; c < depth.cols; ++c) o[c] = (std::isfinite(in[c]) && in[c] > 0) ? in[c] : nan;
  }
  sensor_msgs::Image msg;
  cv_bridge::CvImage(header, enc::TYPE_32FC1, out).toImageMsg(msg);
  return msg;
}

sensor_msgs::Image FloatImageToMsg(const cv::Mat& image, const std_msgs::Header& header) {
  if (image.type() != CV_32FC1) throw InputError("float image", "expected a CV_32FC1 image");
  sensor_msgs::Image msg;
  cv_bridge::CvImage(header, enc::TYPE_32FC1, image).toImageMsg(msg);
  return msg;
}

cv::Mat ImageMsgToDepth(const sensor_msgs::Image& msg) {
  const std::string what = "depth image (frame '" + msg.header.frame_id + "')";
  cv::Mat depth(static_cast<int>(msg.height), static_cast<int>(msg.width), CV_32FC1);
  if (msg.encoding == enc::TYPE_32FC1) {
    const cv::Mat in = WrapImage(msg, CV_32FC1, what);
    for (int r = 0; r < depth.rows; ++r) {
      for (int c = 0; c < depth.cols; ++c) {
        const float d = in.at<float>(r, c);
        depth.at<float>(r, c) = (std::isfinite(d) && d > 0) ? d : 0.f;
      }
    }
  } else if (msg.encoding == enc::TYPE_16UC1 || msg.encoding == enc::MONO16) {
    const cv::Mat in = WrapImage(msg, CV_16UC1, what);
    in.convertTo(depth, CV_32FC1, 1e-3);
  } else {
    throw InputError(what, "unsupported depth encoding '" + msg.encoding +
                               "'; expected 32FC1 (metres) or 16UC1 (millimetres)");
  }
  return depth;
}

sensor_msgs::PointCloud2 PointCloudToMsg(const adaptive_mvs::PointCloud& cloud,
                                         const std_msgs::Header& header) {
  cloud.CheckConsistent("point cloud to publish");
  sensor_msgs::PointCloud2 msg;
  msg.header = header;
  sensor_msgs::PointCloud2Modifier modifier(msg);
  modifier.setPointCloud2Fields(
      5, "x", 1, sensor_msgs::PointField::FLOAT32, "y", 1, sensor_msgs::PointField::FLOAT32, "z", 1,
      sensor_msgs::PointField::FLOAT32, "rgb", 1, sensor_msgs::PointField::FLOAT32, "confidence", 1,
      sensor_msgs::PointField::FLOAT32);
  modifier.resize(cloud.size());  // height 1, width n
  msg.is_dense = true;
  for (const auto& p : cloud.points) {
    if (!p.allFinite()) {
      msg.is_dense = false;
      break;
    }
  }
  if (cloud.empty()) return msg;
  sensor_msgs::PointCloud2Iterator<float> x(msg, "x"), y(msg, "y"), z(msg, "z");
  sensor_msgs::PointCloud2Iterator<float> rgb(msg, "rgb"), confidence(msg, "confidence");
  for (size_t i = 0; i < cloud.size(); ++i, ++x, ++y, ++z, ++rgb, ++confidence) {
    const Eigen::Vector3f& p = cloud.points[i];
    *x = p.x();
    *y = p.y();
    *z = p.z();
    const adaptive_mvs::Rgb8 c =
        cloud.has_colors() ? cloud.colors[i] : adaptive_mvs::Rgb8{128, 128, 128};
    // rviz and PCL read rgb as the bits of a float: 0x00RRGGBB.
    const uint32_t packed = (static_cast<uint32_t>(c[0]) << 16) |
                            (static_cast<uint32_t>(c[1]) << 8) | static_cast<uint32_t>(c[2]);
    std::memcpy(&*rgb, &packed, sizeof(packed));
    *confidence = cloud.has_confidence() ? cloud.confidence[i] : 1.f;
  }
  return msg;
}

adaptive_mvs::PointCloud MsgToPointCloud(const sensor_msgs::PointCloud2& msg) {
  auto find = [&](const std::string& name) -> const sensor_msgs::PointField* {
    for (const auto& f : msg.fields) {
      if (f.name == name) {
        if (f.datatype != sensor_msgs::PointField::FLOAT32) {
          throw InputError("PointCloud2", "field '" + name + "' is not float32");
        }
        return &f;
      }
    }
    return nullptr;
  };
  for (const char* name : {"x", "y", "z"}) {
    if (!find(name)) throw InputError("PointCloud2", std::string("has no field '") + name + "'");
  }
  const size_t n = static_cast<size_t>(msg.width) * msg.height;
  if (msg.data.size() < n * msg.point_step) {
    throw InputError("PointCloud2", "data is shorter than width x height x point_step");
  }
  adaptive_mvs::PointCloud cloud;
  cloud.points.reserve(n);
  const bool has_rgb = find("rgb") != nullptr, has_confidence = find("confidence") != nullptr;
  if (n == 0) return cloud;
  sensor_msgs::PointCloud2ConstIterator<float> x(msg, "x"), y(msg, "y"), z(msg, "z");
  for (size_t i = 0; i < n; ++i, ++x, ++y, ++z) cloud.points.emplace_back(*x, *y, *z);
  if (has_rgb) {
    sensor_msgs::PointCloud2ConstIterator<float> rgb(msg, "rgb");
    for (size_t i = 0; i < n; ++i, ++rgb) {
      uint32_t packed;
      std::memcpy(&packed, &*rgb, sizeof(packed));
      cloud.colors.push_back({static_cast<uint8_t>(packed >> 16), static_cast<uint8_t>(packed >> 8),
                              static_cast<uint8_t>(packed)});
    }
  }
  if (has_confidence) {
    sensor_msgs::PointCloud2ConstIterator<float> confidence(msg, "confidence");
    for (size_t i = 0; i < n; ++i, ++confidence) cloud.confidence.push_back(*confidence);
  }
  return cloud;
}

std::string XmlRpcValueToText(const XmlRpc::XmlRpcValue& value) {
  using V = XmlRpc::XmlRpcValue;
  switch (value.getType()) {
    case V::TypeBoolean:
      return static_cast<const bool&>(value) ? "true" : "false";
    case V::TypeInt:
      return std::to_string(static_cast<const int&>(value));
    case V::TypeDouble:
      return adaptive_mvs::FormatDoubleValue(static_cast<const double&>(value));
    case V::TypeString:
      return static_cast<const std::string&>(value);
    case V::TypeArray: {
      std::string text = "[";
      for (int i = 0; i < value.size(); ++i) {
        const V& item = value[i];
        if (item.getType() != V::TypeInt && item.getType() != V::TypeDouble) {
          throw InputError("", "list items must be numbers");
        }
        text += (i ? ", " : "") + XmlRpcValueToText(item);
      }
      return text + "]";
    }
    case V::TypeStruct:
      throw InputError("",
                       "value is a mapping; expected a single value (bool, number, string "
                       "or list of numbers)");
    default:
      throw InputError("",
                       "value has an unsupported type (binary, date or invalid); expected "
                       "bool, number, string or list of numbers");
  }
}

}  // namespace adaptive_mvs_ros
