#include "adaptive_mvs/ros/conversions.h"

#include <gtest/gtest.h>
#include <sensor_msgs/image_encodings.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/pipeline/mapping_pipeline.h"
#include "adaptive_mvs/ros/frame_input.h"
#include "adaptive_mvs/ros/mapping_node_params.h"
#include "adaptive_mvs/ros/posed_view_messages.h"
#include "adaptive_mvs/ros/status_messages.h"
#include "config_names.h"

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

TEST(ConversionsTest, SixteenBitBayerAndYuvImagesAreConvertedToo) {
  // 16-bit colour and mono keep their 16 bits: 1000 of 65535, not 1000 / 256 of 255.
  sensor_msgs::Image rgb16 = MakeImage("rgb16", 6);
  for (size_t i = 0; i + 1 < rgb16.data.size(); i += 2) {
    rgb16.data[i] = 1000 & 0xff;  // little-endian 1000 in every channel
    rgb16.data[i + 1] = 1000 >> 8;
  }
  rgb16.is_bigendian = false;
  const cv::Mat a = ImageToRgbFloat(rgb16);
  ASSERT_EQ(a.type(), CV_32FC3);
  EXPECT_NEAR(a.at<cv::Vec3f>(2, 3)[1], 1000 / 65535.0, 1e-6);
  sensor_msgs::Image mono16 = rgb16;
  mono16.encoding = "mono16";
  mono16.step = mono16.width * 2;
  mono16.data.resize(mono16.step * mono16.height);
  EXPECT_NEAR(ImageToRgbFloat(mono16).at<cv::Vec3f>(0, 0)[2], 1000 / 65535.0, 1e-6);
  // A Bayer pattern is debayered: a uniform grey raw image stays uniform grey.
  sensor_msgs::Image bayer = MakeImage("bayer_rggb8", 1, 8, 6);
  std::fill(bayer.data.begin(), bayer.data.end(), 128);
  const cv::Mat debayered = ImageToRgbFloat(bayer);
  ASSERT_EQ(debayered.size(), cv::Size(8, 6));
  EXPECT_NEAR(debayered.at<cv::Vec3f>(3, 4)[0], 128 / 255.0, 1e-6);
  EXPECT_NEAR(debayered.at<cv::Vec3f>(3, 4)[2], 128 / 255.0, 1e-6);
  // YUV 4:2:2 (UYVY): U = V = 128 is grey at the luma.
  sensor_msgs::Image yuv = MakeImage("yuv422", 2, 4, 2);
  for (size_t i = 0; i < yuv.data.size(); ++i) yuv.data[i] = (i % 2 == 0) ? 128 : 100;
  const cv::Mat grey = ImageToRgbFloat(yuv);
  EXPECT_NEAR(grey.at<cv::Vec3f>(1, 2)[0], grey.at<cv::Vec3f>(1, 2)[2], 2 / 255.0);
  EXPECT_GT(grey.at<cv::Vec3f>(1, 2)[1], 0.2);
}

TEST(ConversionsTest, RefusesOtherEncodingsNamingThem) {
  for (const char* encoding : {"32FC1", "16UC1", "jpeg"}) {
    try {
      ImageToRgbFloat(MakeImage(encoding, 4));
      FAIL() << encoding << " accepted";
    } catch (const adaptive_mvs::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(std::string("'") + encoding + "'"), std::string::npos)
          << e.what();
      EXPECT_NE(std::string(e.what()).find("bayer"), std::string::npos) << e.what();
    }
  }
  sensor_msgs::Image truncated = MakeImage("rgb8", 3);
  truncated.data.resize(5);
  EXPECT_THROW(ImageToRgbFloat(truncated), adaptive_mvs::InputError);
  sensor_msgs::Image odd_step = MakeImage("mono16", 2);
  odd_step.step += 1;  // rows of 16-bit values cannot start at an odd byte
  odd_step.data.resize(odd_step.step * odd_step.height);
  EXPECT_THROW(ImageToRgbFloat(odd_step), adaptive_mvs::InputError);
  sensor_msgs::Image odd_depth = odd_step;
  odd_depth.encoding = "16UC1";
  EXPECT_THROW(ImageMsgToDepth(odd_depth), adaptive_mvs::InputError);
  sensor_msgs::Image swapped = MakeImage("mono16", 2);
  swapped.is_bigendian = true;  // this machine is little-endian
  EXPECT_THROW(ImageToRgbFloat(swapped), adaptive_mvs::InputError);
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

TEST(ConversionsTest, ConfidenceKeepsItsValues) {
  cv::Mat confidence(2, 2, CV_32FC1, cv::Scalar(0.25f));
  confidence.at<float>(1, 1) = 0.f;  // a valid confidence, not "invalid" as in depth
  const sensor_msgs::Image msg = FloatImageToMsg(confidence, std_msgs::Header());
  EXPECT_EQ(msg.encoding, "32FC1");
  const float* data = reinterpret_cast<const float*>(msg.data.data());
  EXPECT_FLOAT_EQ(data[0], 0.25f);
  EXPECT_FLOAT_EQ(data[3], 0.f);
  EXPECT_THROW(FloatImageToMsg(cv::Mat(2, 2, CV_8UC1), std_msgs::Header()),
               adaptive_mvs::InputError);
}

TEST(ConversionsTest, PointCloudHasXyzRgbConfidence) {
  adaptive_mvs::PointCloud cloud;
  cloud.points = {{1, 2, 3}, {-1, 0.5f, 4}};
  cloud.colors = {{255, 0, 16}, {1, 2, 3}};
  cloud.confidence = {0.9f, 0.6f};
  std_msgs::Header header;
  header.frame_id = "world";
  const sensor_msgs::PointCloud2 msg = PointCloudToMsg(cloud, header);
  EXPECT_EQ(msg.header.frame_id, "world");
  EXPECT_EQ(msg.width, 2u);
  EXPECT_EQ(msg.height, 1u);
  EXPECT_TRUE(msg.is_dense);
  ASSERT_EQ(msg.fields.size(), 5u);
  const char* names[] = {"x", "y", "z", "rgb", "confidence"};
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(msg.fields[i].name, names[i]);
    EXPECT_EQ(msg.fields[i].datatype, sensor_msgs::PointField::FLOAT32);
  }
  // rviz / PCL packing: the float's bits are 0x00RRGGBB.
  uint32_t packed;
  std::memcpy(&packed, msg.data.data() + msg.fields[3].offset, 4);
  EXPECT_EQ(packed, 0xFF0010u);
  const adaptive_mvs::PointCloud back = MsgToPointCloud(msg);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_FLOAT_EQ(back.points[1].z(), 4.f);
  EXPECT_EQ(back.colors[1], (adaptive_mvs::Rgb8{1, 2, 3}));
  EXPECT_FLOAT_EQ(back.confidence[0], 0.9f);

  // Without colours and confidence: grey, confidence 1; an empty cloud is a valid message.
  adaptive_mvs::PointCloud bare;
  bare.points = {{0, 0, 1}};
  const adaptive_mvs::PointCloud grey = MsgToPointCloud(PointCloudToMsg(bare, header));
  EXPECT_EQ(grey.colors[0], (adaptive_mvs::Rgb8{128, 128, 128}));
  EXPECT_FLOAT_EQ(grey.confidence[0], 1.f);
  const sensor_msgs::PointCloud2 empty = PointCloudToMsg(adaptive_mvs::PointCloud(), header);
  EXPECT_EQ(empty.width, 0u);
  EXPECT_EQ(empty.fields.size(), 5u);
  EXPECT_TRUE(MsgToPointCloud(empty).empty());

  adaptive_mvs::PointCloud broken = cloud;
  broken.confidence.pop_back();
  EXPECT_THROW(PointCloudToMsg(broken, header), adaptive_mvs::InputError);
}

TEST(ConversionsTest, ParameterValuesBecomeConfigText) {
  EXPECT_EQ(XmlRpcValueToText(XmlRpc::XmlRpcValue(true)), "true");
  EXPECT_EQ(XmlRpcValueToText(XmlRpc::XmlRpcValue(42)), "42");
  EXPECT_EQ(XmlRpcValueToText(XmlRpc::XmlRpcValue(0.25)), "0.25");
  EXPECT_EQ(XmlRpcValueToText(XmlRpc::XmlRpcValue(1e-5)), "1e-05");
  EXPECT_EQ(XmlRpcValueToText(XmlRpc::XmlRpcValue(std::string("inverse_depth"))), "inverse_depth");
  XmlRpc::XmlRpcValue list;
  list[0] = 1;
  list[1] = 2.5;
  EXPECT_EQ(XmlRpcValueToText(list), "[1, 2.5]");
  XmlRpc::XmlRpcValue nested;
  nested[0] = list;
  EXPECT_THROW(XmlRpcValueToText(nested), adaptive_mvs::InputError);
  XmlRpc::XmlRpcValue mapping;
  mapping["a"] = 1;
  EXPECT_THROW(XmlRpcValueToText(mapping), adaptive_mvs::InputError);
  // The text goes through the same parsers as YAML: a ROS int is a valid double, and the
  // reverse is an error that names the field.
  adaptive_mvs::MappingPipelineConfig config;
  const auto& fields = adaptive_mvs::MappingPipelineConfigFields();
  adaptive_mvs::FindConfigField(fields, "adaptation_lr")
      ->set(config, XmlRpcValueToText(XmlRpc::XmlRpcValue(1)));
  EXPECT_DOUBLE_EQ(config.adaptation.lr, 1.0);
  try {
    adaptive_mvs::FindConfigField(fields, "max_input_width")
        ->set(config, XmlRpcValueToText(XmlRpc::XmlRpcValue(0.5)));
    FAIL() << "0.5 accepted as a width";
  } catch (const adaptive_mvs::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("max_input_width"), std::string::npos);
  }
}

// The input rules shared by the node and adapt-bag.
TEST(FrameInputTest, FrameIdStampAndCameraInfoFollowOneRule) {
  sensor_msgs::Image image = MakeImage("rgb8", 3);
  image.header.frame_id = "//camera";
  image.header.stamp = ros::Time(100, 5);
  sensor_msgs::CameraInfo info;
  info.header.stamp = image.header.stamp;
  const ros::Time arrival(200, 0);
  FrameInput in = DecideFrameInput(image, &info, arrival, {});
  EXPECT_EQ(in.frame_id, "camera");
  EXPECT_EQ(in.stamp, image.header.stamp);
  EXPECT_FALSE(in.stamp_from_arrival);
  EXPECT_EQ(DecideFrameInput(image, &info, arrival, {"/optical", "~camera_frame"}).frame_id,
            "optical");

  // No stamp: the arrival (receipt, or record time in a bag) stands in.
  image.header.stamp = ros::Time();
  info.header.stamp = ros::Time();
  in = DecideFrameInput(image, &info, arrival, {});
  EXPECT_EQ(in.stamp, arrival);
  EXPECT_TRUE(in.stamp_from_arrival);

  const auto error = [&](const sensor_msgs::CameraInfo* i, const FrameInputRules& rules) {
    try {
      DecideFrameInput(image, i, arrival, rules);
    } catch (const adaptive_mvs::InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  image.header.stamp = ros::Time(100, 5);
  EXPECT_NE(error(nullptr, {}).find("has no camera_info with its stamp 100.000000005"),
            std::string::npos)
      << error(nullptr, {});
  info.header.stamp = ros::Time(101, 0);
  EXPECT_NE(error(&info, {}).find("is paired with a camera_info stamped 101.000000000"),
            std::string::npos)
      << error(&info, {});
  info.header.stamp = image.header.stamp;
  image.header.frame_id = "/";
  EXPECT_NE(error(&info, {"", "--camera-frame"}).find("set --camera-frame"), std::string::npos)
      << error(&info, {"", "--camera-frame"});
}

TEST(FrameInputTest, FramesKeepTheExactNanosecondStamp) {
  sensor_msgs::Image image = MakeImage("rgb8", 3, 8, 6);
  image.header.stamp = ros::Time(1700000000, 123456789);
  sensor_msgs::CameraInfo info =
      PinholeToCameraInfo(adaptive_mvs::PinholeCamera(5, 5, 4, 3, 8, 6), image.header);
  const FrameInput in = DecideFrameInput(image, &info, ros::Time(1, 0), {});
  const adaptive_mvs::Frame frame = MessagesToFrame(image, info, in, Eigen::Isometry3d::Identity());
  EXPECT_EQ(frame.stamp_ns, 1700000000123456789LL);
  EXPECT_EQ(ToRosTime(frame.stamp_ns), image.header.stamp);
  EXPECT_EQ(frame.frame_id, "camera");
  EXPECT_DOUBLE_EQ(adaptive_mvs::StampSeconds(frame.stamp_ns), image.header.stamp.toSec());
}

TEST(StatusMessagesTest, StatusCopiesTheCountsAndClampsThem) {
  adaptive_mvs::PipelineStats stats;
  stats.keyframes = 7;
  stats.frames_rejected = 2;
  stats.adaptation.steps = int64_t{1} << 40;  // beyond uint32
  stats.adaptation.accepted_updates = 3;
  stats.adaptation.state = "adapting";
  stats.map.voxels = 123;
  adaptive_mvs::NodeInputCounters counters;
  counters.frames_received = 10;
  counters.frames_rejected = 1;
  counters.frames_out_of_order = 4;
  const adaptive_mvs::AdaptationStatus msg =
      ToStatusMsg(stats, counters, true, ros::Time(5, 0), "world");
  EXPECT_EQ(msg.header.frame_id, "world");
  EXPECT_EQ(msg.header.stamp, ros::Time(5, 0));
  EXPECT_TRUE(msg.enabled);
  EXPECT_EQ(msg.state, "adapting");
  EXPECT_EQ(msg.steps, UINT32_MAX);
  EXPECT_EQ(msg.accepted_updates, 3u);
  EXPECT_EQ(msg.frames_received, 10u);
  EXPECT_EQ(msg.frames_rejected, 7u);  // node's rejected + out of order + pipeline's
  EXPECT_EQ(msg.keyframes, 7u);
  EXPECT_EQ(msg.map_voxels, 123u);
}

TEST(StatusMessagesTest, DiagnosticsNameEachPartWithItsLevelAndValues) {
  adaptive_mvs::HealthEntry input;
  input.part = "input";
  input.hardware_id = "/camera/image";
  input.level = adaptive_mvs::HealthLevel::kWarn;
  input.message = "some frames refused";
  input.values = {{"frames_rejected", "2"}};
  adaptive_mvs::HealthEntry map;
  map.part = "map";
  map.level = adaptive_mvs::HealthLevel::kError;
  const diagnostic_msgs::DiagnosticArray a =
      ToDiagnostics({input, map}, "/mapping", ros::Time(3, 0));
  ASSERT_EQ(a.status.size(), 2u);
  EXPECT_EQ(a.header.stamp, ros::Time(3, 0));
  EXPECT_EQ(a.status[0].name, "/mapping: input");
  EXPECT_EQ(a.status[0].hardware_id, "/camera/image");
  EXPECT_EQ(a.status[0].level, diagnostic_msgs::DiagnosticStatus::WARN);
  EXPECT_EQ(a.status[0].message, "some frames refused");
  ASSERT_EQ(a.status[0].values.size(), 1u);
  EXPECT_EQ(a.status[0].values[0].key, "frames_rejected");
  EXPECT_EQ(a.status[0].values[0].value, "2");
  EXPECT_EQ(a.status[1].level, diagnostic_msgs::DiagnosticStatus::ERROR);
}

// The one writer of a posed view (dataset_player, make-bag): pose with w >= 0, and a depth map
// smaller than its image gets the intrinsics of its own size.
TEST(PosedViewMessagesTest, PoseImageDepthAndTheirCameraInfo) {
  adaptive_mvs::ViewData view;
  view.image = cv::Mat(8, 16, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  view.camera = adaptive_mvs::PinholeCamera(20, 20, 8, 4, 16, 8);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(3.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1, 2, 3);
  const Eigen::Quaterniond q(T.linear());
  std_msgs::Header header;
  header.stamp = ros::Time(10, 0);
  header.frame_id = "camera_optical";
  const cv::Mat depth(4, 8, CV_32FC1, cv::Scalar(2.0f));
  const PosedViewMessages m = MakePosedViewMessages(view, depth, header, "world", "body", T);
  EXPECT_EQ(m.pose.header.frame_id, "world");
  EXPECT_EQ(m.pose.child_frame_id, "body");
  EXPECT_EQ(m.pose.header.stamp, header.stamp);
  EXPECT_GE(m.pose.transform.rotation.w, 0.0);
  EXPECT_NEAR(std::abs(m.pose.transform.rotation.z), std::abs(q.z()), 1e-12);
  EXPECT_DOUBLE_EQ(m.pose.transform.translation.y, 2.0);
  EXPECT_EQ(m.image.encoding, "rgb8");
  EXPECT_EQ(m.image.header.frame_id, "camera_optical");
  EXPECT_EQ(m.info.width, 16u);
  ASSERT_TRUE(m.has_depth);
  EXPECT_EQ(m.depth.encoding, "32FC1");
  EXPECT_EQ(m.depth_info.width, 8u);
  EXPECT_DOUBLE_EQ(m.depth_info.K[0], 10.0);  // half the focal length at half the size
  EXPECT_FALSE(MakePosedViewMessages(view, cv::Mat(), header, "world", "c", T).has_depth);
}

// config/default.yaml lists every pipeline field and, besides them, only the node's own
// parameters; and its values are the defaults of the structs.
TEST(NodeParamsTest, DefaultYamlHasEveryParameterWithItsDefault) {
  const std::string path = std::string(AMVS_SOURCE_DIR) + "/config/default.yaml";
  const auto values = adaptive_mvs::ReadYamlKeyValues(path);
  std::set<std::string> keys;
  for (const auto& kv : values) keys.insert(kv.first);
  const std::set<std::string> node(NodeParameterNames().begin(), NodeParameterNames().end());
  const auto& fields = adaptive_mvs::MappingPipelineConfigFields();
  const adaptive_mvs::MappingPipelineConfig defaults;
  for (const auto& f : fields) {
    EXPECT_TRUE(keys.count(f.name)) << f.name << " missing from " << path;
    EXPECT_FALSE(node.count(f.name)) << f.name << " is both a node and a pipeline parameter";
  }
  for (const auto& name : node) EXPECT_TRUE(keys.count(name)) << name << " missing from " << path;
  for (const auto& [key, value] : values) {
    const auto* field = adaptive_mvs::FindConfigField(fields, key);
    if (!field) {
      // A node parameter: its value in the file is the node's default too.
      const auto* node_field = adaptive_mvs::FindConfigField(MappingNodeParamsFields(), key);
      ASSERT_NE(node_field, nullptr) << key << " in " << path << " is no parameter";
      MappingNodeParams p;
      node_field->set(p, value);
      EXPECT_EQ(node_field->get(p), node_field->get(MappingNodeParams())) << key << " in " << path;
      continue;
    }
    adaptive_mvs::MappingPipelineConfig c;
    field->set(c, value);
    EXPECT_EQ(field->get(c), field->get(defaults)) << key << " in " << path;
  }
  // Exactly what `amvs adapt-bag` does with the file.
  adaptive_mvs::MappingPipelineConfig loaded;
  EXPECT_NO_THROW(adaptive_mvs::LoadMappingPipelineConfigYaml(path, &loaded, NodeParameterNames()));
  MappingNodeParams params;
  EXPECT_NO_THROW(params.Validate());
}

TEST(NodeParamsTest, EveryValidateErrorNamesAParameter) {
  EXPECT_GT(adaptive_mvs::test::ExpectValidateNamesTableFields(MappingNodeParamsFields(),
                                                               MappingNodeParams(), "~"),
            15);
}

TEST(NodeParamsTest, NodeParametersAreValidated) {
  MappingNodeParams p;
  p.pose_source = "gps";
  EXPECT_THROW(p.Validate(), adaptive_mvs::InputError);
  p = MappingNodeParams();
  p.camera_frame = p.world_frame;
  EXPECT_THROW(p.Validate(), adaptive_mvs::InputError);
  p = MappingNodeParams();
  p.map_publish_rate = -1;
  EXPECT_THROW(p.Validate(), adaptive_mvs::InputError);
  p = MappingNodeParams();
  p.max_frames_waiting_for_tf = 0;
  EXPECT_THROW(p.Validate(), adaptive_mvs::InputError);
  EXPECT_EQ(ExpandUserPath("/abs/x.ply"), "/abs/x.ply");
  if (const char* home = std::getenv("HOME")) {
    EXPECT_EQ(ExpandUserPath("~/.ros/x.ply"), std::string(home) + "/.ros/x.ply");
  }
}

}  // namespace
}  // namespace adaptive_mvs_ros
