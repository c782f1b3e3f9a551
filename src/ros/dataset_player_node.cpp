// dataset_player: publishes the views of any dataset the core reads (RGB-D sequences such as
// 7-Scenes, MVSNet scans, what `amvs render` writes) as a posed camera stream: image +
// camera_info on ~image, ground-truth depth (REP 118) + camera_info on ~depth, and the camera
// pose on tf (world_frame -> camera_frame) at the image stamp. It feeds the mapping node and
// rosbag record without a camera.
#include <image_transport/image_transport.h>
#include <ros/ros.h>
#include <tf2_ros/transform_broadcaster.h>

#include <string>
#include <vector>

#include "adaptive_mvs/common/config_fields.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/mapping_node_params.h"
#include "adaptive_mvs/ros/posed_view_messages.h"

namespace adaptive_mvs_ros {
namespace {

struct PlayerParams {
  std::string dataset, format = "auto", world_frame = "world", camera_frame = "camera_optical";
  double rate = 5.0;
  bool loop = false, publish_depth = true;
  int frame_stride = 1, max_frames = 0;
  std::vector<double> color_intrinsics;

  // Throws InputError naming the parameter.
  void Validate() const;
};

// The player's parameters, read through the same field table mechanism as the mapping node's.
const std::vector<adaptive_mvs::ConfigField<PlayerParams>>& PlayerParamsFields() {
  static const std::vector<adaptive_mvs::ConfigField<PlayerParams>> fields = [] {
    using adaptive_mvs::MakeConfigField;
    using P = PlayerParams;
    return std::vector<adaptive_mvs::ConfigField<P>>{
        MakeConfigField("dataset", "dataset folder to play", &P::dataset),
        MakeConfigField("format", "auto | a reader's format name", &P::format),
        MakeConfigField("rate", "frames per second", &P::rate),
        MakeConfigField("loop", "start over at the end", &P::loop),
        MakeConfigField("publish_depth", "publish the ground-truth depth on ~depth",
                        &P::publish_depth),
        MakeConfigField("world_frame", "fixed frame of the poses", &P::world_frame),
        MakeConfigField("camera_frame", "frame of the images", &P::camera_frame),
        MakeConfigField("frame_stride", "every n-th frame", &P::frame_stride),
        MakeConfigField("max_frames", "frames at most (0 = all)", &P::max_frames),
        MakeConfigField("color_intrinsics", "fx fy cx cy of the colour camera (RGB-D)",
                        &P::color_intrinsics),
    };
  }();
  return fields;
}

void PlayerParams::Validate() const {
  const adaptive_mvs::ConfigFieldNamer name(PlayerParamsFields(), *this);
  auto require = [&name](bool ok, const auto& member, const std::string& what) {
    adaptive_mvs::RequireField(ok, "~" + name(member), what);
  };
  require(!dataset.empty(), dataset, "parameter is required: the dataset folder to play");
  require(rate > 0, rate, "must be > 0 (frames per second)");
  require(frame_stride >= 1, frame_stride, "must be >= 1");
  require(max_frames >= 0, max_frames, "must be >= 0 (0 = all)");
  require(color_intrinsics.empty() || color_intrinsics.size() == 4, color_intrinsics,
          "needs 4 values: fx fy cx cy");
  adaptive_mvs::RequireField(
      !world_frame.empty() && !camera_frame.empty() && world_frame != camera_frame,
      "~" + name(world_frame) + "/~" + name(camera_frame), "must be two different frames");
}

PlayerParams ReadPlayerParams(const ros::NodeHandle& pnh) {
  PlayerParams p;
  ReadParams(pnh, PlayerParamsFields(), &p);
  p.Validate();
  return p;
}

int Run() {
  ros::NodeHandle nh, pnh("~");
  const PlayerParams p = ReadPlayerParams(pnh);
  adaptive_mvs::DatasetConfig config;
  config.num_sources = 1;  // every view is played as a "reference"; its neighbour is unused
  config.rgbd.frame_stride = p.frame_stride;
  config.rgbd.reference_stride = 1;
  if (p.color_intrinsics.size() == 4) {
    config.rgbd.color_fx = p.color_intrinsics[0];
    config.rgbd.color_fy = p.color_intrinsics[1];
    config.rgbd.color_cx = p.color_intrinsics[2];
    config.rgbd.color_cy = p.color_intrinsics[3];
  }
  const auto dataset = adaptive_mvs::OpenDataset(p.format, p.dataset, config);
  const size_t count =
      p.max_frames > 0 ? std::min<size_t>(p.max_frames, dataset->size()) : dataset->size();
  ROS_INFO_STREAM("dataset_player: " << dataset->Describe() << "; playing " << count
                                     << " frame(s) at " << p.rate << " Hz");
  image_transport::ImageTransport it(pnh);
  image_transport::CameraPublisher image_pub = it.advertiseCamera("image", 2);
  image_transport::CameraPublisher depth_pub = it.advertiseCamera("depth", 2);
  tf2_ros::TransformBroadcaster tf;
  ros::Rate rate(p.rate);
  uint32_t seq = 0;
  do {
    for (size_t i = 0; i < count && ros::ok(); ++i) {
      const adaptive_mvs::MultiViewSample sample = dataset->Load(i);
      const adaptive_mvs::ViewData& view = sample.reference();
      std_msgs::Header header;
      header.stamp = ros::Time::now();
      header.frame_id = p.camera_frame;
      header.seq = seq++;
      const bool depth = p.publish_depth && sample.has_depth_gt();
      const PosedViewMessages m =
          MakePosedViewMessages(view, depth ? sample.depth_gt : cv::Mat(), header, p.world_frame,
                                p.camera_frame, view.T_world_cam);
      tf.sendTransform(m.pose);  // before the image, so a subscriber's lookup at its stamp works
      image_pub.publish(m.image, m.info);
      if (m.has_depth) depth_pub.publish(m.depth, m.depth_info);
      ros::spinOnce();
      rate.sleep();
    }
  } while (p.loop && ros::ok());
  return 0;
}

}  // namespace
}  // namespace adaptive_mvs_ros

int main(int argc, char** argv) {
  ros::init(argc, argv, "dataset_player");
  try {
    return adaptive_mvs_ros::Run();
  } catch (const std::exception& e) {
    ROS_FATAL_STREAM("dataset_player: " << e.what());
    return 1;
  }
}
