// `amvs make-bag`: turns any dataset the core reads into a ROS bag that replays into the mapping
// node as a posed camera would: image + camera_info, the pose on /tf, the optical frame on
// /tf_static and, optionally, the ground-truth depth (REP 118).
#include <geometry_msgs/TransformStamped.h>
#include <ros/message_traits.h>
#include <rosbag/bag.h>
#include <rosbag/exceptions.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <boost/make_shared.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/posed_view_messages.h"
#include "bag_tool_common.h"
#include "commands.h"
#include "dataset_options.h"

namespace adaptive_mvs::tools {
namespace {
namespace fs = std::filesystem;

// Seconds since the epoch of the first frame: 2001-09-09 01:46:40 UTC. Far from 0 (tf2 reads a
// zero stamp as "the latest"), round (stamps are easy to read) and fixed (the same input gives
// the same bag).
constexpr double kDefaultStartTime = 1e9;
// /tf and /tf_static are recorded this much ahead of the image they belong to: messages with
// equal bag times come out of a rosbag::View (and `rosbag play`) in no defined order, and a
// subscriber that looks up the pose at the image stamp should find it already there.
constexpr double kTfLeadSeconds = 1e-6;
constexpr const char* kCallerId = "/amvs_make_bag";
constexpr size_t kMaxSkippedLines = 10;

struct MakeBagOptions {
  DatasetCliOptions dataset;
  std::string out;
  std::string image_topic = kDefaultImageTopic;
  std::string camera_info_topic = kDefaultCameraInfoTopic;
  std::string depth_topic = kDefaultDepthTopic;
  std::string world_frame = kDefaultWorldFrame;
  std::string body_frame = kDefaultBodyFrame;
  std::string camera_frame = kDefaultCameraFrame;
  bool with_depth = false;
  double start_time = kDefaultStartTime;
  double rate = 10.0;
  size_t limit = 0;
  std::string compression = "none";
  bool force = false;
};

const char* kMakeBagFooter = R"(What the bag holds (defaults in brackets; all stamps in seconds):
  --image-topic [/camera/image_raw]           sensor_msgs/Image, rgb8
  --camera-info-topic [/camera/camera_info]   sensor_msgs/CameraInfo, same stamp (no distortion)
  /tf                                          per frame: --world-frame [world] ->
                                               --body-frame [camera_link]
  /tf_static (latched)                         --body-frame -> --camera-frame [camera_optical]:
                                               the REP 103 optical rotation (z forward, x right,
                                               y down vs x forward, y left, z up), so
                                               T_world_optical = T_world_cam of the data
  --depth-topic [/camera/depth/image]          with --with-depth: ground-truth depth, REP 118
                                               (32FC1, metres, NaN = invalid), its CameraInfo
                                               on <depth-topic folder>/camera_info
  Images and depth carry header.frame_id = --camera-frame. With --body-frame '' the pose goes
  straight to the camera frame (world -> camera_optical) and /tf_static is left out.
Frame i (in dataset order) is stamped --start-time + i / --rate; the default start is 1e9 s
(2001-09-09 UTC): replay with `rosbag play --clock BAG` and use_sim_time so that tf lookups at
image stamps work. Every used frame of an RGB-D sequence (rgbd, tum) is written (--ref-stride
defaults to 1 here); a TUM sequence's own epoch stamps are not kept (use --rate 30 to replay it at
its recording rate); an MVSNet scan is written in the order of its pair.txt. One scene per bag
(pick one with --scenes when the folder holds several). The bag is written to a temporary file
beside -o and renamed when complete, so an interrupted run (Ctrl-C) leaves no half-written bag.

Examples:
  amvs make-bag ../shared/data/7scenes-redkitchen -o redkitchen.bag \
      --color-intrinsics 525 525 320 240 --with-depth
  amvs render --domain indoor-room --format rgbd --views 100 --out /tmp/room
  amvs make-bag /tmp/room/indoor-room_0 -o room.bag --with-depth --rate 30
  amvs make-bag ../shared/data/tum-fr3-teddy -o teddy.bag --with-depth --rate 30
  amvs make-bag /data/dtu_test/scan9 -o scan9.bag --format dtu-test)";

bool HasOption(const CLI::App* cmd, const std::string& name) {
  return cmd->get_option(name)->count() > 0;
}

void ValidateTopic(const std::string& topic, const std::string& flag) {
  if (topic.empty() || topic.find(' ') != std::string::npos) {
    throw InputError(flag, "'" + topic + "' is not a topic name (e.g. /camera/image_raw)");
  }
}

void ValidateFrame(const std::string& frame, const std::string& flag, bool may_be_empty) {
  if (frame.empty() && !may_be_empty) throw InputError(flag, "must not be empty");
  if (!frame.empty() && (frame[0] == '/' || frame.find(' ') != std::string::npos)) {
    throw InputError(flag, "'" + frame + "' is not a tf2 frame id (no leading '/', no spaces)");
  }
}

// Refuses bad flags and an unusable output before the (possibly long) dataset indexing.
void ValidateOptions(const MakeBagOptions& o) {
  if (!std::isfinite(o.start_time) || o.start_time < 1 || o.start_time > 4e9) {
    throw InputError("--start-time",
                     "must be between 1 and 4e9 seconds (ROS time is unsigned "
                     "32-bit seconds; 0 means 'latest' to tf2)");
  }
  if (!std::isfinite(o.rate) || o.rate < 1e-3 || o.rate > 1e5) {
    throw InputError("--rate",
                     "must be in [0.001, 1e5] frames per second (stamps are ROS "
                     "times: unsigned 32-bit seconds)");
  }
  ValidateTopic(o.image_topic, "--image-topic");
  ValidateTopic(o.camera_info_topic, "--camera-info-topic");
  if (o.with_depth) ValidateTopic(o.depth_topic, "--depth-topic");
  std::set<std::string> topics = {o.image_topic, o.camera_info_topic, "/tf", "/tf_static"};
  if (topics.size() != 4 || (o.with_depth && (topics.count(o.depth_topic) ||
                                              topics.count(CameraInfoTopicFor(o.depth_topic))))) {
    throw InputError("--image-topic/--camera-info-topic/--depth-topic",
                     "topics must differ from each other and from /tf and /tf_static");
  }
  ValidateFrame(o.world_frame, "--world-frame", false);
  ValidateFrame(o.camera_frame, "--camera-frame", false);
  ValidateFrame(o.body_frame, "--body-frame", true);
  if (o.world_frame == o.camera_frame || o.world_frame == o.body_frame ||
      o.body_frame == o.camera_frame) {
    throw InputError("--world-frame/--body-frame/--camera-frame", "must be different frames");
  }
  if (o.compression != "none" && o.compression != "lz4" && o.compression != "bz2") {
    throw InputError("--compression", "must be none, lz4 or bz2, not '" + o.compression + "'");
  }
  if (o.out.empty()) throw InputError("-o", "give the bag to write, e.g. -o sequence.bag");
  const fs::path out(o.out);
  if (fs::is_directory(out)) {
    throw InputError(o.out, "is a folder; give a file name for the bag, e.g. " +
                                (out / "sequence.bag").string());
  }
  if (fs::exists(out) && !o.force) {
    throw InputError(o.out, "exists already; remove it, choose another name or add --force");
  }
  const fs::path parent = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  if (fs::exists(parent) && !fs::is_directory(parent)) {
    throw InputError(o.out, "cannot write: '" + parent.string() +
                                "' is a file, not a folder; choose another output path");
  }
  if (!fs::is_directory(parent)) {
    throw InputError(o.out, "cannot write: folder '" + parent.string() +
                                "' does not exist (create it or choose another output path)");
  }
  if (::access(parent.c_str(), W_OK) != 0) {
    throw InputError(o.out, "cannot write: folder '" + parent.string() +
                                "' is not writable (permissions?); choose another output path");
  }
}

// A connection header as `rosbag record` writes it, with the latching flag a player honours.
template <typename M>
boost::shared_ptr<ros::M_string> ConnectionHeader(bool latching) {
  auto header = boost::make_shared<ros::M_string>();
  (*header)["type"] = ros::message_traits::datatype<M>();
  (*header)["md5sum"] = ros::message_traits::md5sum<M>();
  (*header)["message_definition"] = ros::message_traits::definition<M>();
  (*header)["callerid"] = kCallerId;
  (*header)["latching"] = latching ? "1" : "0";
  return header;
}

struct TopicCount {
  std::string type;
  size_t messages = 0;
};

struct WriteSummary {
  size_t frames = 0;
  size_t depth_frames = 0;
  size_t repeated_views = 0;  // e.g. the other lights of a DTU training view
  int width = 0, height = 0;
  double first_stamp = 0, last_stamp = 0;
  std::map<std::string, TopicCount> topics;
};

// Writes posed views into an open bag as a camera driver and a localisation would publish them,
// counting the messages of each topic.
class ViewWriter {
 public:
  ViewWriter(rosbag::Bag& bag, const MakeBagOptions& o, WriteSummary* s)
      : bag_(bag),
        o_(o),
        s_(s),
        with_body_(!o.body_frame.empty()),
        depth_info_topic_(CameraInfoTopicFor(o.depth_topic)) {}

  // body -> optical on /tf_static, when the camera hangs below a body frame.
  void WriteStatic(const ros::Time& start) {
    if (!with_body_) return;
    tf2_msgs::TFMessage tf_static;
    tf_static.transforms.push_back(
        adaptive_mvs_ros::StampedTransform(T_body_optical_, start, o_.body_frame, o_.camera_frame));
    Put("/tf_static", start - lead_, tf_static, tf_static_header_, "tf2_msgs/TFMessage");
  }

  void Write(const MultiViewSample& sample, const ros::Time& stamp) {
    const ViewData& view = sample.reference();
    std_msgs::Header header;
    header.seq = seq_++;
    header.stamp = stamp;
    header.frame_id = o_.camera_frame;
    // T_world_body * T_body_optical = T_world_cam: the optical frame sits where the data's
    // camera is.
    const adaptive_mvs_ros::PosedViewMessages m = adaptive_mvs_ros::MakePosedViewMessages(
        view, o_.with_depth && sample.has_depth_gt() ? sample.depth_gt : cv::Mat(), header,
        o_.world_frame, with_body_ ? o_.body_frame : o_.camera_frame,
        with_body_ ? view.T_world_cam * T_body_optical_.inverse() : view.T_world_cam);
    tf2_msgs::TFMessage tf;
    tf.transforms.push_back(m.pose);
    Put("/tf", stamp - lead_, tf, tf_header_, "tf2_msgs/TFMessage");
    Put(o_.image_topic, stamp, m.image, image_header_, "sensor_msgs/Image");
    Put(o_.camera_info_topic, stamp, m.info, info_header_, "sensor_msgs/CameraInfo");
    if (m.has_depth) {
      Put(o_.depth_topic, stamp, m.depth, image_header_, "sensor_msgs/Image");
      Put(depth_info_topic_, stamp, m.depth_info, info_header_, "sensor_msgs/CameraInfo");
      ++s_->depth_frames;
    }
    if (s_->frames == 0) {
      s_->first_stamp = stamp.toSec();
      s_->width = view.image.cols;
      s_->height = view.image.rows;
    }
    s_->last_stamp = stamp.toSec();
    ++s_->frames;
  }

 private:
  template <typename M>
  void Put(const std::string& topic, const ros::Time& t, const M& msg,
           const boost::shared_ptr<ros::M_string>& header, const char* type) {
    bag_.write(topic, t, msg, header);
    TopicCount& c = s_->topics[topic];
    c.type = type;
    ++c.messages;
  }

  rosbag::Bag& bag_;
  const MakeBagOptions& o_;
  WriteSummary* s_;
  const bool with_body_;
  const std::string depth_info_topic_;
  const Eigen::Isometry3d T_body_optical_ = OpticalInBodyFrame();
  const ros::Duration lead_{kTfLeadSeconds};
  const boost::shared_ptr<ros::M_string> image_header_ =
      ConnectionHeader<sensor_msgs::Image>(false);
  const boost::shared_ptr<ros::M_string> info_header_ =
      ConnectionHeader<sensor_msgs::CameraInfo>(false);
  const boost::shared_ptr<ros::M_string> tf_header_ = ConnectionHeader<tf2_msgs::TFMessage>(false);
  const boost::shared_ptr<ros::M_string> tf_static_header_ =
      ConnectionHeader<tf2_msgs::TFMessage>(true);
  uint32_t seq_ = 0;
};

// Frame `index` is stamped start + index / rate, from the start in whole nanoseconds, so that
// stamps do not carry the rounding of a double near 1e9 s.
ros::Time FrameStamp(const MakeBagOptions& o, size_t index) {
  const double offset = static_cast<double>(index) / o.rate;
  if (o.start_time + offset > 4294967295.0) {
    throw InputError("--rate", "frame " + std::to_string(index) + " at " + std::to_string(o.rate) +
                                   " frames per second lies past "
                                   "the end of ROS time (2^32 s); raise --rate or lower "
                                   "--start-time");
  }
  return ros::Time(o.start_time) + ros::Duration(offset);
}

void OpenBag(const MakeBagOptions& o, const std::string& path, rosbag::Bag* bag) {
  try {
    bag->open(path, rosbag::bagmode::Write);
  } catch (const rosbag::BagException& e) {
    throw InputError(o.out, std::string("cannot create the bag (") + e.what() +
                                "); check that its folder is writable and has space");
  }
  if (o.compression == "lz4") bag->setCompression(rosbag::compression::LZ4);
  if (o.compression == "bz2") bag->setCompression(rosbag::compression::BZ2);
}

void WriteBag(const MakeBagOptions& o, const MultiViewDataset& dataset, size_t count,
              const std::string& path, WriteSummary* s) {
  // A write that fails (a full disk) leaves rosbag's Bag unable to close: its destructor would
  // retry, throw again and abort the process. So a bag that failed is let go unclosed (the
  // caller removes its temporary file and reports the error).
  auto owner = std::make_unique<rosbag::Bag>();
  rosbag::Bag& bag = *owner;
  try {
    OpenBag(o, path, &bag);
    ViewWriter writer(bag, o, s);
    writer.WriteStatic(ros::Time(o.start_time));
    ProgressLine progress;
    const auto t0 = std::chrono::steady_clock::now();
    std::map<std::string, std::set<int>> written;  // view ids per scene
    for (size_t i = 0; i < count; ++i) {
      if (Interrupted()) {
        progress.Finish();
        bag.close();
        throw InputError(o.out, "interrupted after " + std::to_string(s->frames) +
                                    " frame(s): no bag written (the partial file was removed)");
      }
      const MultiViewSample sample = dataset.Load(i);
      if (!written[sample.scene].insert(sample.reference().id).second) {
        ++s->repeated_views;
        continue;
      }
      writer.Write(sample, FrameStamp(o, s->frames));
      const double elapsed =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double per_frame = elapsed / static_cast<double>(i + 1);
      progress.Update("make-bag: frame " + std::to_string(i + 1) + "/" + std::to_string(count) +
                          " (" + Fixed(100.0 * (i + 1) / count, 0) + " %), " +
                          Fixed(1.0 / std::max(per_frame, 1e-9), 1) + " frames/s, ETA " +
                          HumanSeconds(per_frame * static_cast<double>(count - i - 1)),
                      i + 1 == count);
    }
    progress.Finish();
    if (s->frames == 0) {
      bag.close();
      throw InputError(o.dataset.path, "no frame to write");
    }
    bag.close();
  } catch (const rosbag::BagException&) {
    (void)owner.release();
    throw;
  }
}

// The dataset of one camera trajectory, described on stderr with what indexing left out.
std::unique_ptr<MultiViewDataset> OpenOneScene(MakeBagOptions& o) {
  auto dataset = OpenDatasetFromCli(o.dataset);
  const std::vector<std::string> scenes = dataset->scenes();
  if (scenes.size() > 1) {
    std::string names;
    for (size_t i = 0; i < scenes.size() && i < 8; ++i) names += (i ? ", " : "") + scenes[i];
    if (scenes.size() > 8) names += ", ...";
    throw InputError(o.dataset.path,
                     "holds " + std::to_string(scenes.size()) + " scenes (" + names +
                         "); a bag holds one camera trajectory: pick one with --scenes NAME");
  }
  std::cerr << "make-bag: " << dataset->Describe() << "\n";
  if (!dataset->detection().empty()) std::cerr << "  format: " << dataset->detection() << "\n";
  const auto& skipped = dataset->skipped();
  for (size_t i = 0; i < skipped.size() && i < kMaxSkippedLines; ++i) {
    std::cerr << "  skipped: " << skipped[i] << "\n";
  }
  if (skipped.size() > kMaxSkippedLines) {
    std::cerr << "  ... and " << skipped.size() - kMaxSkippedLines << " more skipped\n";
  }
  return dataset;
}

void PrintMakeBagSummary(const MakeBagOptions& o, const MultiViewDataset& d, const WriteSummary& s,
                         double write_s, double open_s) {
  std::error_code ec;
  const uintmax_t bytes = fs::file_size(o.out, ec);
  const std::vector<std::string> scenes = d.scenes();
  std::cout << "amvs make-bag summary\n"
            << "  input: " << o.dataset.path << " (" << d.format() << ", "
            << (scenes.empty() ? std::string("-") : scenes.front()) << ")\n"
            << "  frames: " << s.frames << " of " << s.width << "x" << s.height;
  if (o.with_depth) std::cout << ", " << s.depth_frames << " with ground-truth depth";
  std::cout << "\n";
  if (!d.skipped().empty()) {
    // A line may stand for many frames (a TUM sequence counts its missing files in one).
    std::cout << "  left out while indexing: " << d.skipped().size()
              << " line(s) of frames or references (the first listed above)\n";
  }
  if (s.repeated_views > 0) {
    std::cout << "  repeated views skipped: " << s.repeated_views
              << " (same view id again, e.g. another light: pick one with --lights)\n";
  }
  if (o.with_depth && s.depth_frames < s.frames) {
    std::cout << "  note: " << s.frames - s.depth_frames
              << " frame(s) have no ground-truth depth and no depth message\n";
  }
  std::cout << "  stamps: " << Fixed(s.first_stamp, 3) << " .. " << Fixed(s.last_stamp, 3) << " s ("
            << Fixed(s.last_stamp - s.first_stamp, 3) << " s at " << o.rate << " Hz)\n"
            << "  frames: " << o.world_frame << " -> "
            << (o.body_frame.empty()
                    ? o.camera_frame
                    : o.body_frame + " (/tf) -> " + o.camera_frame + " (/tf_static)")
            << "\n"
            << "  topics:\n";
  for (const auto& [topic, t] : s.topics) {
    std::cout << "    " << topic << "  " << t.messages << " x " << t.type << "\n";
  }
  std::cout << "  wrote " << o.out << " (" << HumanBytes(bytes) << ", compression " << o.compression
            << ") in " << Fixed(write_s, 1) << " s ("
            << Fixed(s.frames / std::max(write_s, 1e-9), 1) << " frames/s; indexing took "
            << Fixed(open_s, 1) << " s)\n"
            << "  replay: rosbag play --clock " << o.out << "\n";
}

void RunMakeBag(MakeBagOptions& o, const CLI::App* cmd) {
  ValidateOptions(o);
  DatasetConfig& c = o.dataset.config;
  // The bag carries no depth hypotheses: a nominal range and scene depth keep the readers from
  // reading every depth map while indexing and from skipping frames with little valid depth.
  if (!HasOption(cmd, "--depth-min") && !HasOption(cmd, "--depth-max")) {
    c.depth_min = 0.01;
    c.depth_max = 1000;
  }
  if (!HasOption(cmd, "--scene-depth")) c.rgbd.scene_depth = 1.0;
  c.load_depth_gt = o.with_depth;
  if (!fs::exists(o.dataset.path)) {
    throw InputError(o.dataset.path,
                     "does not exist; give a dataset folder (an RGB-D sequence, "
                     "an MVSNet scan, what `amvs render` writes), see --help");
  }
  const auto t_open = std::chrono::steady_clock::now();
  const auto dataset = OpenOneScene(o);
  const size_t count = o.limit > 0 ? std::min(o.limit, dataset->size()) : dataset->size();
  const double open_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_open).count();

  InstallInterruptHandler();
  WriteSummary s;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    WriteWithTemporaryPath(o.out, [&](const std::string& tmp) {
      WriteBag(o, *dataset, count, tmp, &s);
      return true;
    });
  } catch (const rosbag::BagException& e) {
    throw InputError(o.out, std::string("writing the bag failed (disk full?): ") + e.what());
  }
  const double write_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  PrintMakeBagSummary(o, *dataset, s, write_s, open_s);
}

void AddMakeBagCommand(CLI::App& parent) {
  auto o = std::make_shared<MakeBagOptions>();
  // Every used frame becomes a message, and a bag frame needs no neighbours to be useful.
  o->dataset.config.rgbd.reference_stride = 1;
  o->dataset.config.num_sources = 1;
  CLI::App* cmd = parent.add_subcommand(
      "make-bag",
      "Write a dataset as a ROS bag (image, camera_info, tf, optional GT depth) to "
      "replay into the mapping node");
  cmd->footer(std::string(kMakeBagFooter) + "\n\n" + kDatasetFormatsHelp);
  AddDatasetOptions(cmd, o->dataset);
  cmd->add_option("-o,--out", o->out, "Bag file to write")->required();
  cmd->add_flag("--force", o->force, "Replace an existing bag");
  cmd->add_option("--image-topic", o->image_topic, "Image topic")->capture_default_str();
  cmd->add_option("--camera-info-topic", o->camera_info_topic, "CameraInfo topic of the images")
      ->capture_default_str();
  cmd->add_flag("--with-depth", o->with_depth,
                "Also write the ground-truth depth (REP 118) and its CameraInfo");
  cmd->add_option("--depth-topic", o->depth_topic,
                  "Depth topic; its CameraInfo goes to <folder of it>/camera_info")
      ->capture_default_str();
  cmd->add_option("--world-frame", o->world_frame, "Fixed frame of the poses")
      ->capture_default_str();
  cmd->add_option("--body-frame", o->body_frame,
                  "Camera body frame posed on /tf ('' = pose the optical frame directly)")
      ->capture_default_str();
  cmd->add_option("--camera-frame", o->camera_frame,
                  "Optical frame: header.frame_id of images and camera_info")
      ->capture_default_str();
  cmd->add_option("--start-time", o->start_time, "Stamp of the first frame, seconds")
      ->capture_default_str();
  cmd->add_option("--rate", o->rate, "Frames per second of the stamps")->capture_default_str();
  cmd->add_option("--limit", o->limit, "Only the first K frames (0 = all)");
  cmd->add_option("--compression", o->compression, "none | lz4 | bz2")->capture_default_str();
  cmd->callback([o, cmd]() { RunMakeBag(*o, cmd); });
}

const CommandRegistration kRegistration(90, AddMakeBagCommand);

}  // namespace
}  // namespace adaptive_mvs::tools
