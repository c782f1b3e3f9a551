// `amvs make-bag` and `amvs adapt-bag` end to end, run as a user runs them: a rendered RGB-D
// sequence becomes a bag whose messages are checked against the files, and the bag is replayed
// offline through the mapping pipeline. No ROS master is needed: both sides use the rosbag API.
#include <geometry_msgs/TransformStamped.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sys/wait.h>
#include <tf2_msgs/TFMessage.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/data/rgbd_sequence_dataset.h"
#include "adaptive_mvs/eval/depth_metrics.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "adaptive_mvs/learn/online_adapter_config.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/ros/conversions.h"
#include "adaptive_mvs/ros/frame_input.h"
#include "test_support.h"
#include "tools/amvs_command_test.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

constexpr int kViews = 16;
constexpr int kWidth = 160;
constexpr int kHeight = 128;

std::string FramePrefix(int i) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "frame-%06d", i);
  return buffer;
}

// One rendered sequence and its bag for the whole suite: rendering and writing take seconds
// that every test would otherwise pay again.
class BagToolsTest : public AmvsCommandTest {
 protected:
  BagToolsTest() : AmvsCommandTest("bag_tools") {}

  static void SetUpTestSuite() {
    const char* amvs = std::getenv("AMVS_BINARY");
    if (!amvs || !fs::exists(amvs)) return;
    shared_ = test::MakeScratchDir("amvs_bag_tools_shared");
    const std::string log = (shared_ / "setup_log.txt").string();
    const std::string render = std::string(amvs) +
                               " render --domain indoor-room --format rgbd --views " +
                               std::to_string(kViews) + " --width " + std::to_string(kWidth) +
                               " --height " + std::to_string(kHeight) + " --threads 2 --out " +
                               (shared_ / "render").string() + " >" + log + " 2>&1";
    if (std::system(render.c_str()) != 0) return;
    sequence_ = shared_ / "render" / "indoor-room_0";
    // The room has depth everywhere: punch holes (both "no measurement" codes of 16-bit depth)
    // so that the NaN of REP 118 is exercised.
    for (const auto& [frame, code] : {std::make_pair(0, 0), std::make_pair(1, 65535)}) {
      const std::string path = (sequence_ / (FramePrefix(frame) + ".depth.png")).string();
      cv::Mat depth = cv::imread(path, cv::IMREAD_UNCHANGED);
      if (depth.type() != CV_16UC1) return;
      depth(cv::Rect(0, 0, 32, 16)).setTo(code);
      if (!cv::imwrite(path, depth)) return;
    }
    bag_ = shared_ / "sequence.bag";
    const std::string make = std::string(amvs) + " make-bag " + sequence_.string() + " -o " +
                             bag_.string() + " --with-depth >>" + log + " 2>&1";
    make_bag_status_ = std::system(make.c_str());
  }
  static void TearDownTestSuite() {
    if (!shared_.empty()) fs::remove_all(shared_);
  }

  void SetUp() override {
    AmvsCommandTest::SetUp();
    if (IsSkipped()) return;
    std::ifstream in(shared_ / "setup_log.txt");
    setup_log_ = std::string(std::istreambuf_iterator<char>(in), {});
    ASSERT_TRUE(fs::is_directory(sequence_)) << "render failed:\n" << setup_log_;
    ASSERT_EQ(make_bag_status_, 0) << setup_log_;
    ASSERT_TRUE(fs::is_regular_file(bag_)) << setup_log_;
  }

  // The default weights of the source tree, which adapt-bag is told to start from.
  static std::string StartWeights() {
    return std::string(AMVS_SOURCE_DIR) + "/models/adaptive_mvs_default.pt";
  }
  // A small, quick run: the network at the rendered size, a keyframe every other frame, and a
  // guard check after every two steps that always accepts (so weights provably move).
  static std::string SmallRunFlags() {
    return " -c " + StartWeights() +
           " --threads 1 --device cpu --set max_input_width=160 --set max_input_height=128"
           " --set keyframe_min_translation=0.03 --set adaptation_steps_per_keyframe=1"
           " --set adaptation_validate_every=2 --set adaptation_guard=false";
  }

  static nlohmann::json ReadJson(const fs::path& path) {
    std::ifstream in(path);
    return nlohmann::json::parse(in);
  }

  static fs::path shared_, sequence_, bag_;
  static int make_bag_status_;
  std::string setup_log_;
};

fs::path BagToolsTest::shared_;
fs::path BagToolsTest::sequence_;
fs::path BagToolsTest::bag_;
int BagToolsTest::make_bag_status_ = -1;

template <typename M>
std::vector<typename M::ConstPtr> ReadTopic(const rosbag::Bag& bag, const std::string& topic) {
  std::vector<typename M::ConstPtr> out;
  for (const rosbag::MessageInstance& m : rosbag::View(bag, rosbag::TopicQuery(topic))) {
    auto msg = m.instantiate<M>();
    EXPECT_TRUE(msg) << topic << " holds " << m.getDataType();
    if (msg) out.push_back(msg);
  }
  return out;
}

TEST_F(BagToolsTest, MakeBagWritesImagesCameraInfoTfAndDepth) {
  rosbag::Bag bag(bag_.string(), rosbag::bagmode::Read);
  std::map<std::string, std::string> types;
  std::map<std::string, std::string> latching;
  rosbag::View all(bag);
  for (const rosbag::ConnectionInfo* c : all.getConnections()) {
    types[c->topic] = c->datatype;
    if (c->header && c->header->count("latching")) latching[c->topic] = c->header->at("latching");
  }
  const std::map<std::string, std::string> expected_types = {
      {"/camera/image_raw", "sensor_msgs/Image"},
      {"/camera/camera_info", "sensor_msgs/CameraInfo"},
      {"/camera/depth/image", "sensor_msgs/Image"},
      {"/camera/depth/camera_info", "sensor_msgs/CameraInfo"},
      {"/tf", "tf2_msgs/TFMessage"},
      {"/tf_static", "tf2_msgs/TFMessage"}};
  EXPECT_EQ(types, expected_types);
  EXPECT_EQ(latching["/tf_static"], "1");
  EXPECT_EQ(latching["/tf"], "0");

  const auto images = ReadTopic<sensor_msgs::Image>(bag, "/camera/image_raw");
  const auto infos = ReadTopic<sensor_msgs::CameraInfo>(bag, "/camera/camera_info");
  const auto depths = ReadTopic<sensor_msgs::Image>(bag, "/camera/depth/image");
  const auto depth_infos = ReadTopic<sensor_msgs::CameraInfo>(bag, "/camera/depth/camera_info");
  const auto tfs = ReadTopic<tf2_msgs::TFMessage>(bag, "/tf");
  const auto statics = ReadTopic<tf2_msgs::TFMessage>(bag, "/tf_static");
  ASSERT_EQ(images.size(), static_cast<size_t>(kViews));
  ASSERT_EQ(infos.size(), images.size());
  ASSERT_EQ(depths.size(), images.size());
  ASSERT_EQ(depth_infos.size(), images.size());
  ASSERT_EQ(tfs.size(), images.size());
  ASSERT_EQ(statics.size(), 1u);
  ASSERT_EQ(statics[0]->transforms.size(), 1u);

  // The optical frame: z forward = body x, x right = body -y, y down = body -z (REP 103).
  const geometry_msgs::TransformStamped& st = statics[0]->transforms[0];
  EXPECT_EQ(st.header.frame_id, "camera_link");
  EXPECT_EQ(st.child_frame_id, "camera_optical");
  const Eigen::Isometry3d T_link_optical = adaptive_mvs_ros::TransformToIsometry(st.transform);
  EXPECT_TRUE((T_link_optical.linear() * Eigen::Vector3d::UnitZ())
                  .isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE((T_link_optical.linear() * Eigen::Vector3d::UnitX())
                  .isApprox(-Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE((T_link_optical.linear() * Eigen::Vector3d::UnitY())
                  .isApprox(-Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_NEAR(T_link_optical.translation().norm(), 0.0, 1e-12);
  EXPECT_NEAR(st.transform.rotation.x, -0.5, 1e-12);
  EXPECT_NEAR(st.transform.rotation.y, 0.5, 1e-12);
  EXPECT_NEAR(st.transform.rotation.z, -0.5, 1e-12);
  EXPECT_NEAR(st.transform.rotation.w, 0.5, 1e-12);

  const Eigen::Matrix3d K = ReadMatrix3File((sequence_ / "camera-intrinsics.txt").string());
  for (int i = 0; i < kViews; ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    const sensor_msgs::Image& image = *images[i];
    const ros::Time stamp = ros::Time(1e9) + ros::Duration(i / 10.0);
    EXPECT_EQ(image.header.stamp, stamp);
    EXPECT_EQ(image.header.frame_id, "camera_optical");
    EXPECT_EQ(image.encoding, "rgb8");
    EXPECT_EQ(image.width, static_cast<uint32_t>(kWidth));
    EXPECT_EQ(image.height, static_cast<uint32_t>(kHeight));
    EXPECT_EQ(image.step, static_cast<uint32_t>(3 * kWidth));
    // Pixels as in the PNG (lossless both ways).
    cv::Mat bgr = cv::imread((sequence_ / (FramePrefix(i) + ".color.png")).string());
    ASSERT_FALSE(bgr.empty());
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    const cv::Mat msg_rgb(kHeight, kWidth, CV_8UC3, const_cast<uint8_t*>(image.data.data()));
    EXPECT_EQ(cv::norm(rgb, msg_rgb, cv::NORM_INF), 0.0);

    for (const auto* info : {infos[i].get(), depth_infos[i].get()}) {
      EXPECT_EQ(info->header.stamp, stamp);
      EXPECT_EQ(info->header.frame_id, "camera_optical");
      EXPECT_EQ(info->width, image.width);
      EXPECT_EQ(info->height, image.height);
      EXPECT_NEAR(info->K[0], K(0, 0), 1e-9);
      EXPECT_NEAR(info->K[2], K(0, 2), 1e-9);
      EXPECT_NEAR(info->K[4], K(1, 1), 1e-9);
      EXPECT_NEAR(info->K[5], K(1, 2), 1e-9);
      for (double d : info->D) EXPECT_EQ(d, 0.0);
    }

    // /tf then /tf_static give the dataset's camera-to-world pose.
    ASSERT_EQ(tfs[i]->transforms.size(), 1u);
    const geometry_msgs::TransformStamped& t = tfs[i]->transforms[0];
    EXPECT_EQ(t.header.stamp, stamp);
    EXPECT_EQ(t.header.frame_id, "world");
    EXPECT_EQ(t.child_frame_id, "camera_link");
    const Eigen::Isometry3d T_world_optical =
        adaptive_mvs_ros::TransformToIsometry(t.transform) * T_link_optical;
    const Eigen::Matrix4d expected =
        ReadMatrix4File((sequence_ / (FramePrefix(i) + ".pose.txt")).string());
    EXPECT_LT((T_world_optical.matrix() - expected).cwiseAbs().maxCoeff(), 1e-6)
        << T_world_optical.matrix() << "\nvs\n"
        << expected;

    // REP 118 depth: metres, NaN where the PNG has no measurement.
    const sensor_msgs::Image& depth = *depths[i];
    EXPECT_EQ(depth.header.stamp, stamp);
    EXPECT_EQ(depth.header.frame_id, "camera_optical");
    EXPECT_EQ(depth.encoding, "32FC1");
    ASSERT_EQ(depth.width, image.width);
    ASSERT_EQ(depth.height, image.height);
    const cv::Mat png =
        cv::imread((sequence_ / (FramePrefix(i) + ".depth.png")).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(png.type(), CV_16UC1);
    const cv::Mat d(kHeight, kWidth, CV_32FC1, const_cast<uint8_t*>(depth.data.data()));
    int invalid = 0, mismatched = 0;
    for (int r = 0; r < kHeight; ++r) {
      for (int c = 0; c < kWidth; ++c) {
        const uint16_t mm = png.at<uint16_t>(r, c);
        const float m = d.at<float>(r, c);
        if (mm == 0 || mm == 65535) {
          ++invalid;
          mismatched += !std::isnan(m);
        } else {
          mismatched += !(std::abs(m - mm / 1000.0) < 1e-6);
        }
      }
    }
    EXPECT_EQ(mismatched, 0) << invalid << " invalid pixels";
    if (i < 2) EXPECT_EQ(invalid, 32 * 16);
  }
}

TEST_F(BagToolsTest, MakeBagRefusesBadInputsWithAClearMessage) {
  EXPECT_NE(
      Run("make-bag " + (dir_ / "no_such_folder").string() + " -o " + (dir_ / "x.bag").string()),
      0);
  EXPECT_NE(Log().find("no_such_folder"), std::string::npos) << Log();
  EXPECT_NE(Log().find("does not exist"), std::string::npos) << Log();

  EXPECT_NE(Run("make-bag " + sequence_.string() + " -o " + (dir_ / "missing" / "x.bag").string()),
            0);
  EXPECT_NE(Log().find("does not exist"), std::string::npos) << Log();
  EXPECT_FALSE(fs::exists(dir_ / "missing"));

  EXPECT_NE(Run("make-bag " + sequence_.string() + " -o " + dir_.string()), 0);
  EXPECT_NE(Log().find("is a folder"), std::string::npos) << Log();

  EXPECT_NE(Run("make-bag " + sequence_.string() + " -o " + bag_.string()), 0);
  EXPECT_NE(Log().find("--force"), std::string::npos) << Log();

  if (::geteuid() != 0) {  // root writes anywhere
    const fs::path locked = dir_ / "locked";
    fs::create_directories(locked);
    fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_NE(Run("make-bag " + sequence_.string() + " -o " + (locked / "x.bag").string()), 0);
    EXPECT_NE(Log().find("not writable"), std::string::npos) << Log();
    fs::permissions(locked, fs::perms::owner_all);
  }
  EXPECT_NE(
      Run("make-bag " + sequence_.string() + " -o " + (dir_ / "x.bag").string() + " --rate 0"), 0);
  EXPECT_NE(Log().find("--rate"), std::string::npos) << Log();
  // Nothing half-written is left behind.
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().extension() == ".bag", false) << e.path();
  }
}

// A full disk while writing (a file-size limit here): a clear error, no bag and no temporary
// file left, no abort from rosbag's destructor.
TEST_F(BagToolsTest, MakeBagOnAFullDiskFailsCleanly) {
  const fs::path out = dir_ / "full";
  fs::create_directories(out);
  const std::string cmd = "trap '' XFSZ; ulimit -f 600; exec " + amvs_ + " make-bag " +
                          sequence_.string() + " -o " + (out / "x.bag").string() +
                          " --with-depth >" + (dir_ / "log.txt").string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status)) << Log();
  EXPECT_NE(WEXITSTATUS(status), 0) << Log();
  EXPECT_NE(Log().find("writing the bag failed"), std::string::npos) << Log();
  EXPECT_EQ(Log().find("terminate called"), std::string::npos) << Log();
  EXPECT_TRUE(fs::is_empty(out)) << Log();
}

TEST_F(BagToolsTest, AdaptBagRefusesABagWithoutTheImageTopic) {
  const fs::path other = dir_ / "other.bag";
  ASSERT_EQ(Run("make-bag " + sequence_.string() + " -o " + other.string() +
                " --image-topic /other/image --limit 2"),
            0)
      << Log();
  EXPECT_NE(Run("adapt-bag " + other.string() + " -o " + (dir_ / "out").string() + " -c " +
                StartWeights()),
            0);
  EXPECT_NE(Log().find("no messages on /camera/image_raw"), std::string::npos) << Log();
  EXPECT_NE(Log().find("/other/image"), std::string::npos) << Log();
  EXPECT_NE(Log().find("--image-topic"), std::string::npos) << Log();

  EXPECT_NE(Run("adapt-bag " + (dir_ / "none.bag").string() + " -o " + (dir_ / "out").string()), 0);
  EXPECT_NE(Log().find("does not exist"), std::string::npos) << Log();
  {
    std::ofstream garbage(dir_ / "garbage.bag");
    garbage << "not a bag";
  }
  EXPECT_NE(Run("adapt-bag " + (dir_ / "garbage.bag").string() + " -o " + (dir_ / "out").string() +
                " -c " + StartWeights()),
            0);
  EXPECT_NE(Log().find("not a readable ROS bag"), std::string::npos) << Log();
  EXPECT_NE(Run("adapt-bag " + bag_.string() + " -o " + (dir_ / "out").string() + " -c " +
                StartWeights() + " --set no_such_key=1"),
            0);
  EXPECT_NE(Log().find("no_such_key"), std::string::npos) << Log();
  // queue_policy is adapt-bag's own choice: a --set of it is refused, a bad one in a config
  // file named.
  EXPECT_NE(Run("adapt-bag " + bag_.string() + " -o " + (dir_ / "out").string() + " -c " +
                StartWeights() + " --set queue_policy=bogus"),
            0);
  EXPECT_NE(Log().find("adapt-bag chooses queue_policy itself"), std::string::npos) << Log();
  std::ofstream(dir_ / "bad_policy.yaml") << "queue_policy: bogus\n";
  EXPECT_NE(Run("adapt-bag " + bag_.string() + " -o " + (dir_ / "out").string() + " -c " +
                StartWeights() + " --config " + (dir_ / "bad_policy.yaml").string()),
            0);
  EXPECT_NE(Log().find("bogus"), std::string::npos) << Log();
  EXPECT_NE(Run("adapt-bag " + bag_.string() + " -o " + (dir_ / "out").string() + " -c " +
                StartWeights() + " --world-frame map"),
            0);
  EXPECT_NE(Log().find("'map' is not a frame of the bag's tf"), std::string::npos) << Log();
  EXPECT_NE(Log().find("camera_link, camera_optical, world"), std::string::npos) << Log();
}

TEST_F(BagToolsTest, AdaptBagSkipsAndCountsFramesWithoutAPose) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  // The same bag with /tf starting at the fourth frame: the first three images have no pose.
  const fs::path late = dir_ / "late_tf.bag";
  {
    rosbag::Bag in(bag_.string(), rosbag::bagmode::Read);
    rosbag::Bag out(late.string(), rosbag::bagmode::Write);
    int tf_seen = 0;
    for (const rosbag::MessageInstance& m : rosbag::View(in)) {
      if (m.getTopic() == "/tf" && tf_seen++ < 3) continue;
      out.write(m.getTopic(), m.getTime(), m, m.getConnectionHeader());
    }
  }
  const fs::path out = dir_ / "late";
  ASSERT_EQ(Run("adapt-bag " + late.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-adapt --no-images --limit 6"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  EXPECT_EQ(s["frames"]["read"], 6) << s.dump(2);
  EXPECT_EQ(s["frames"]["without_pose"], 3) << s.dump(2);
  EXPECT_EQ(s["frames"]["fed"], 3) << s.dump(2);
  EXPECT_NE(Log().find("3 skipped without a pose"), std::string::npos) << Log();
  EXPECT_NE(Log().find("no transform world <- camera_optical"), std::string::npos) << Log();
}

// adapt-bag reads images by the live node's rules (adaptive_mvs_ros::DecideFrameInput, which the
// node calls as well): a frame id with a leading '/' is tf2's frame without it, an image stamped
// zero takes its record time, and an image without the camera_info of its stamp is rejected
// with the reason the node gives.
TEST_F(BagToolsTest, AdaptBagReadsFramesByTheLiveNodesInputRules) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path odd = dir_ / "odd_inputs.bag";
  std::string expected_rejection;
  {
    rosbag::Bag in(bag_.string(), rosbag::bagmode::Read);
    rosbag::Bag out(odd.string(), rosbag::bagmode::Write);
    int images = 0, infos = 0;
    for (const rosbag::MessageInstance& m : rosbag::View(in)) {
      if (m.getTopic() == "/camera/image_raw") {
        sensor_msgs::Image image = *m.instantiate<sensor_msgs::Image>();
        if (images == 0) image.header.frame_id = "/" + image.header.frame_id;
        if (images == 1) image.header.stamp = ros::Time();
        if (images == 2) {
          try {
            adaptive_mvs_ros::DecideFrameInput(image, nullptr, m.getTime(), {"", "--camera-frame"});
          } catch (const InputError& e) {
            expected_rejection = e.what();
          }
        }
        ++images;
        out.write(m.getTopic(), m.getTime(), image);
      } else if (m.getTopic() == "/camera/camera_info") {
        sensor_msgs::CameraInfo info = *m.instantiate<sensor_msgs::CameraInfo>();
        if (infos == 1) info.header.stamp = ros::Time();  // paired with the zero-stamped image
        if (infos++ != 2) out.write(m.getTopic(), m.getTime(), info);  // the third has none
      } else {
        out.write(m.getTopic(), m.getTime(), m, m.getConnectionHeader());
      }
    }
  }
  ASSERT_FALSE(expected_rejection.empty()) << "DecideFrameInput accepted an image without info";
  const fs::path out = dir_ / "odd";
  ASSERT_EQ(Run("adapt-bag " + odd.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-adapt --no-images --limit 6"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  EXPECT_EQ(s["frames"]["read"], 6) << s.dump(2);
  EXPECT_EQ(s["frames"]["without_pose"], 0) << s.dump(2);  // "/camera_optical" found in tf
  EXPECT_EQ(s["frames"]["rejected"], 1) << s.dump(2);
  EXPECT_EQ(s["frames"]["fed"], 5) << s.dump(2);  // the zero stamp took its record time
  EXPECT_EQ(s["frames"]["first_rejected"], expected_rejection) << s.dump(2);
}

// Poses with NaN or a non-unit quaternion are left out, counted and named as such (not blamed
// on --world-frame).
TEST_F(BagToolsTest, AdaptBagNamesInvalidTransforms) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path broken = dir_ / "broken_tf.bag";
  {
    rosbag::Bag in(bag_.string(), rosbag::bagmode::Read);
    rosbag::Bag out(broken.string(), rosbag::bagmode::Write);
    int tf_seen = 0;
    for (const rosbag::MessageInstance& m : rosbag::View(in)) {
      if (m.getTopic() == "/tf" && tf_seen < 3) {
        tf2_msgs::TFMessage tf = *m.instantiate<tf2_msgs::TFMessage>();
        for (auto& t : tf.transforms) {
          if (tf_seen == 0)
            t.transform.rotation.w = NAN;
          else
            t.transform.rotation.w += 1.0;  // norm far from 1
        }
        ++tf_seen;
        out.write(m.getTopic(), m.getTime(), tf);
        continue;
      }
      out.write(m.getTopic(), m.getTime(), m, m.getConnectionHeader());
    }
  }
  const fs::path out = dir_ / "broken";
  ASSERT_EQ(Run("adapt-bag " + broken.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-adapt --no-images --limit 6"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  EXPECT_EQ(s["frames"]["without_pose"], 3) << s.dump(2);
  EXPECT_GE(s["frames"]["invalid_transforms"].get<int>(), 3) << s.dump(2);
  EXPECT_NE(s["frames"]["first_invalid_transform"].get<std::string>().find("not finite"),
            std::string::npos)
      << s.dump(2);
  EXPECT_NE(Log().find("the bag's tf holds invalid transforms"), std::string::npos) << Log();
  EXPECT_EQ(Log().find("check --world-frame"), std::string::npos) << Log();
}

// A tf jump of 100 m half-way through the bag (a relocalisation): adapt-bag counts it and names
// it, and no map point lands between the two places.
TEST_F(BagToolsTest, AdaptBagHoldsAPoseJumpOutOfTheMap) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path jumped = dir_ / "jump_tf.bag";
  {
    rosbag::Bag in(bag_.string(), rosbag::bagmode::Read);
    rosbag::Bag out(jumped.string(), rosbag::bagmode::Write);
    int tf_seen = 0;
    for (const rosbag::MessageInstance& m : rosbag::View(in)) {
      if (m.getTopic() == "/tf") {
        tf2_msgs::TFMessage tf = *m.instantiate<tf2_msgs::TFMessage>();
        if (tf_seen++ >= kViews / 2) {
          for (auto& t : tf.transforms) t.transform.translation.x += 100;
        }
        out.write(m.getTopic(), m.getTime(), tf);
        continue;
      }
      out.write(m.getTopic(), m.getTime(), m, m.getConnectionHeader());
    }
  }
  const fs::path out = dir_ / "jump";
  ASSERT_EQ(Run("adapt-bag " + jumped.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-adapt --no-images"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  EXPECT_EQ(s["frames"]["pose_jumps"], 1) << s.dump(2);
  EXPECT_NE(s["frames"]["last_pose_jump"].get<std::string>().find("pose jump at"),
            std::string::npos);
  EXPECT_NE(Log().find("1 pose jump(s)"), std::string::npos) << Log();
  const PointCloud map = ReadPly((out / "map.ply").string());
  ASSERT_GT(map.size(), 0u);
  int far = 0, between = 0;
  for (const auto& p : map.points) {
    between += p.x() > 20 && p.x() < 80;
    far += p.x() >= 80;
  }
  EXPECT_EQ(between, 0);
  EXPECT_GT(far, 0) << "mapping resumed at the new pose";
}

std::map<std::string, torch::Tensor> Weights(const std::string& path) {
  AdaptiveMvsNet net = LoadCheckpoint(path, torch::kCPU);
  return NamedTensors(*net);
}

// Largest absolute difference over all parameters and buffers.
double MaxDifference(const std::map<std::string, torch::Tensor>& a,
                     const std::map<std::string, torch::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double max_diff = 0;
  for (const auto& [name, t] : a) {
    const auto it = b.find(name);
    if (it == b.end()) {
      ADD_FAILURE() << "missing " << name;
      continue;
    }
    max_diff = std::max(max_diff, (t - it->second).abs().max().item<double>());
  }
  return max_diff;
}

// A scored replay with the guard on: every guard decision is audited against the bag's depth
// in summary.json and on the console.
TEST_F(BagToolsTest, AdaptBagAuditsTheGuardsDecisionsAgainstTheDepth) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path out = dir_ / "audit";
  ASSERT_EQ(Run("adapt-bag " + bag_.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-images --set adaptation_guard=true --set adaptation_holdout_every=2"
                " --set adaptation_steps_per_keyframe=2"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  SCOPED_TRACE(s.dump(2) + "\n" + Log());
  ASSERT_TRUE(s.contains("guard_audit"));
  const nlohmann::json& g = s["guard_audit"];
  const int64_t decisions = g["decisions"];
  EXPECT_GT(decisions, 0);
  EXPECT_EQ(decisions, s["adaptation"]["accepted_updates"].get<int64_t>() +
                           s["adaptation"]["rejected_updates"].get<int64_t>());
  EXPECT_EQ(g["accepted_better"].get<int64_t>() + g["accepted_worse"].get<int64_t>(),
            s["adaptation"]["accepted_updates"].get<int64_t>());
  EXPECT_LE(s["adaptation"]["rejected_inconsistent"].get<int64_t>(),
            s["adaptation"]["rejected_updates"].get<int64_t>());
  EXPECT_EQ(g["min_gain_t"].get<double>(), OnlineAdapterConfig().min_gain_t);
  ASSERT_EQ(g["list"].size(), static_cast<size_t>(decisions));
  for (const auto& d : g["list"]) {
    // The consistency statistic of each check (null only where an error was not finite).
    EXPECT_TRUE(d["gain_t"].is_number()) << d["gain_t"];
    if (d["accepted"].get<bool>()) EXPECT_GE(d["gain_t"].get<double>(), g["min_gain_t"]);
    for (const char* key : {"abs_rel_serving", "abs_rel_candidate", "photometric_serving",
                            "photometric_ground_truth", "coarse_serving_refined_poses"}) {
      EXPECT_TRUE(std::isfinite(d[key].get<double>()) && d[key].get<double>() > 0) << key;
    }
  }
  EXPECT_NE(Log().find("guard audit"), std::string::npos);
}

TEST_F(BagToolsTest, AdaptBagAdaptsAndWritesEveryOutput) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path out = dir_ / "adapt";
  ASSERT_EQ(Run("adapt-bag " + bag_.string() + " -o " + out.string() + SmallRunFlags() +
                " --score-initial"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  SCOPED_TRACE(s.dump(2) + "\n" + Log());
  EXPECT_EQ(s["frames"]["read"], kViews);
  EXPECT_EQ(s["frames"]["fed"], kViews);
  EXPECT_EQ(s["frames"]["without_pose"], 0);
  EXPECT_EQ(s["frames"]["with_gt"], kViews);
  const int inferred = s["keyframes"]["inferred"];
  // Keyframes withheld for lack of parallax are written too (NaN depth, their reason in
  // keyframes.csv): every keyframe the pipeline delivers has its files.
  const int withheld = s["keyframes"]["withheld"];
  const int delivered = inferred + withheld;
  EXPECT_GE(inferred, 3);
  EXPECT_EQ(s["keyframes"]["written"], delivered);
  EXPECT_GT(s["keyframes"]["mean_inference_ms"].get<double>(), 0);
  EXPECT_GT(s["adaptation"]["steps"].get<int>(), 0);
  EXPECT_GT(s["adaptation"]["accepted_updates"].get<int>(), 0);
  ASSERT_TRUE(s["depth_metrics"].is_object());
  EXPECT_GT(s["depth_metrics"]["keyframes"].get<int>(), 0);
  for (const char* key : {"abs_rel", "mae", "rmse", "delta_125"}) {
    const double v = s["depth_metrics"][key];
    EXPECT_TRUE(std::isfinite(v)) << key;
    EXPECT_GE(v, 0) << key;
  }
  EXPECT_LE(s["depth_metrics"]["delta_125"].get<double>(), 1.0);

  // Prequential halves: together they are every scored keyframe and every pixel; the curve has
  // one point per keyframe, each with the weights version that inferred it, in order.
  const nlohmann::json& p = s["prequential"];
  ASSERT_TRUE(p.is_object());
  const int scored = s["depth_metrics"]["keyframes"];
  EXPECT_EQ(p["keyframes"], scored);
  EXPECT_EQ(p["first_half"]["keyframes"].get<int>() + p["second_half"]["keyframes"].get<int>(),
            scored);
  EXPECT_EQ(p["first_half"]["keyframes"], scored / 2);
  EXPECT_EQ(p["first_half"]["pixels"].get<int64_t>() + p["second_half"]["pixels"].get<int64_t>(),
            s["depth_metrics"]["pixels"].get<int64_t>());
  ASSERT_EQ(p["curve"].size(), static_cast<size_t>(scored));
  int64_t last_keyframe = -1, last_version = -1;
  for (const auto& point : p["curve"]) {
    EXPECT_GT(point["keyframe"].get<int64_t>(), last_keyframe);
    EXPECT_GE(point["weights_version"].get<int64_t>(), last_version);
    last_keyframe = point["keyframe"];
    last_version = point["weights_version"];
  }
  EXPECT_EQ(p["second_half"]["last_keyframe"], p["curve"].back()["keyframe"]);
  EXPECT_NE(Log().find("prequential"), std::string::npos) << Log();

  // Weights: a loadable checkpoint that moved away from the start, checked against the start
  // weights by how well each one's depth agrees across views (kept only if it agrees better).
  EXPECT_EQ(s["outputs"]["weights"], (out / "adapted.pt").string());
  const nlohmann::json& saved = s["saved_weights"];
  ASSERT_TRUE(saved.is_object());
  EXPECT_TRUE(saved["checked"].get<bool>());
  EXPECT_GT(saved["start_mean_error"].get<double>(), 0);
  EXPECT_GT(saved["adapted_mean_error"].get<double>(), 0);
  const double tolerance = saved["tolerance"];
  const double min_gain = saved["min_gain"];
  EXPECT_DOUBLE_EQ(min_gain, 0.01);  // the default: the adapted weights must agree better
  EXPECT_DOUBLE_EQ(saved["error_limit"].get<double>(), -min_gain);
  EXPECT_EQ(saved["passed"].get<bool>(),
            saved["adapted_mean_error"].get<double>() <=
                    saved["start_mean_error"].get<double>() * (1 - min_gain) &&
                saved["adapted_within_3"].get<double>() >=
                    saved["start_within_3"].get<double>() * (1 - tolerance));
  EXPECT_EQ(saved["saved"], saved["passed"].get<bool>() ? "adapted" : "start");
  const std::string kept_adapted =
      (out / (saved["passed"].get<bool>() ? "adapted.pt" : "adapted_rejected.pt")).string();
  EXPECT_GT(MaxDifference(Weights(StartWeights()), Weights(kept_adapted)), 0);
  EXPECT_NE(Log().find("saved weights: "), std::string::npos) << Log();
  for (const char* pass : {"final_weights", "initial_weights"}) {
    EXPECT_GT(s[pass]["self_consistency"]["seen_pixels"].get<int64_t>(), 0) << pass;
  }

  const PointCloud map = ReadPly((out / "map.ply").string());
  EXPECT_GT(map.size(), 0u);
  EXPECT_EQ(s["map"]["points"].get<int64_t>(), static_cast<int64_t>(map.size()));

  // The finest depth the weights give: half the input size with a refinement, else a quarter.
  const int stride = ReadCheckpointInfo(StartWeights()).config.refine ? 2 : 4;
  int pfms = 0;
  // The ground truth each keyframe was scored against, on the depth's grid: scoring the two
  // files again gives the keyframe's row in keyframes.csv.
  EXPECT_EQ(s["outputs"]["depth_gt"], (out / "depth_gt").string());
  std::map<int64_t, double> file_abs_rel;
  for (const auto& e : fs::directory_iterator(out / "depth")) {
    const cv::Mat depth = ReadPfm(e.path().string());
    const cv::Mat conf = ReadPfm((out / "confidence" / e.path().filename()).string());
    EXPECT_EQ(depth.cols, kWidth / stride);
    EXPECT_EQ(depth.rows, kHeight / stride);
    EXPECT_EQ(conf.size(), depth.size());
    const cv::Mat gt = ReadPfm((out / "depth_gt" / e.path().filename()).string());
    ASSERT_EQ(gt.size(), depth.size()) << e.path();
    EXPECT_GT(cv::countNonZero(gt > 0), gt.total() / 2) << e.path();
    const DepthMetrics m = ComputeDepthMetrics(depth, gt);
    if (m.pixels > 0) file_abs_rel[std::stoll(e.path().stem().string())] = m.abs_rel;
    const std::string png = e.path().stem().string() + ".png";
    EXPECT_TRUE(fs::exists(out / "depth_vis" / png)) << png;
    EXPECT_TRUE(fs::exists(out / "confidence_vis" / png)) << png;
    EXPECT_EQ(cv::imread((out / "images" / png).string()).cols, kWidth);
    ++pfms;
  }
  EXPECT_EQ(pfms, delivered);

  std::ifstream csv(out / "keyframes.csv");
  std::string header, line;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("keyframe,stamp,", 0), 0u) << header;
  EXPECT_NE(header.find("abs_rel"), std::string::npos);
  std::vector<std::string> columns;
  {
    std::stringstream h(header);
    for (std::string c; std::getline(h, c, ',');) columns.push_back(c);
  }
  const size_t abs_rel_column =
      std::find(columns.begin(), columns.end(), "abs_rel") - columns.begin();
  int rows = 0, compared = 0;
  while (std::getline(csv, line)) {
    if (line.empty()) continue;
    ++rows;
    std::stringstream fields(line);
    std::vector<std::string> f;
    for (std::string v; std::getline(fields, v, ',');) f.push_back(v);
    ASSERT_GT(f.size(), abs_rel_column) << line;
    const auto it = file_abs_rel.find(std::stoll(f[0]));
    if (it == file_abs_rel.end() || f[abs_rel_column].empty()) continue;
    EXPECT_NEAR(std::stod(f[abs_rel_column]), it->second, 1e-5) << line;
    ++compared;
  }
  EXPECT_EQ(rows, delivered);
  EXPECT_EQ(compared, static_cast<int>(file_abs_rel.size()));
  EXPECT_GE(compared, 3);

  // The saved weights scored by a second pass over the whole bag, and the start weights by the
  // same pass (--score-initial).
  ASSERT_TRUE(s["final_weights"].is_object());
  ASSERT_TRUE(s["initial_weights"].is_object());
  // The pass scored the adapted weights, under the name they were kept by.
  EXPECT_EQ(s["final_weights"]["weights"], kept_adapted);
  EXPECT_EQ(s["initial_weights"]["weights"], StartWeights());
  const double final_abs_rel = s["final_weights"]["depth_metrics"]["abs_rel"];
  const double initial_abs_rel = s["initial_weights"]["depth_metrics"]["abs_rel"];
  EXPECT_TRUE(std::isfinite(final_abs_rel));
  EXPECT_GT(initial_abs_rel, 0);
  // The weights moved, so their depth does.
  EXPECT_NE(final_abs_rel, initial_abs_rel);
  EXPECT_NEAR(s["final_weights"]["abs_rel_change_vs_initial"].get<double>(),
              final_abs_rel / initial_abs_rel - 1, 1e-9);
  EXPECT_NE(Log().find("final weights (adapted"), std::string::npos) << Log();
  // Every keyframe the run inferred before its first accepted update used the start weights:
  // the initial pass infers it again with the same history and scores it the same.
  auto abs_rel_by_keyframe = [](const fs::path& csv_path, bool only_start_weights) {
    std::ifstream in(csv_path);
    std::string head, row;
    std::getline(in, head);
    std::vector<std::string> names;
    std::stringstream h(head);
    for (std::string c; std::getline(h, c, ',');) names.push_back(c);
    auto col = [&](const char* name) {
      return std::find(names.begin(), names.end(), name) - names.begin();
    };
    std::map<int64_t, std::string> by_keyframe;
    while (std::getline(in, row)) {
      std::vector<std::string> f;
      std::stringstream fields(row);
      for (std::string v; std::getline(fields, v, ',');) f.push_back(v);
      if (f.size() < names.size()) continue;
      if (only_start_weights && f[col("weights_version")] != "0") continue;
      by_keyframe[std::stoll(f[0])] = f[col("abs_rel")];
    }
    return by_keyframe;
  };
  const auto run_rows = abs_rel_by_keyframe(out / "keyframes.csv", true);
  const auto initial_rows = abs_rel_by_keyframe(out / "initial_weights" / "keyframes.csv", false);
  EXPECT_EQ(initial_rows.size(),
            abs_rel_by_keyframe(out / "final_weights" / "keyframes.csv", false).size());
  ASSERT_FALSE(run_rows.empty());
  for (const auto& [keyframe, abs_rel] : run_rows) {
    ASSERT_TRUE(initial_rows.count(keyframe)) << keyframe;
    EXPECT_EQ(initial_rows.at(keyframe), abs_rel) << "keyframe " << keyframe;
  }
  EXPECT_FALSE(fs::exists(out / "final_weights" / "map.ply"));

  // The same folder again is refused (results would mix) unless --force.
  EXPECT_NE(Run("adapt-bag " + bag_.string() + " -o " + out.string() + SmallRunFlags()), 0);
  EXPECT_NE(Log().find("--force"), std::string::npos) << Log();
}

// Adapted weights whose depth agrees less across views than the start weights' are not saved
// as adapted.pt: the start weights are, and the adapted ones are kept beside them. A tolerance
// of -90 % (a gain no adaptation makes) forces that verdict here; --keep-adapted overrides it.
TEST_F(BagToolsTest, AdaptBagSavesTheStartWeightsWhenTheAdaptedOnesAgreeLess) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  const fs::path out = dir_ / "rejected";
  ASSERT_EQ(Run("adapt-bag " + bag_.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-images --consistency-tolerance -0.9"),
            0)
      << Log();
  nlohmann::json s = ReadJson(out / "summary.json");
  SCOPED_TRACE(s.dump(2) + "\n" + Log());
  ASSERT_GT(s["adaptation"]["accepted_updates"].get<int>(), 0);
  EXPECT_TRUE(s["saved_weights"]["checked"].get<bool>());
  EXPECT_FALSE(s["saved_weights"]["passed"].get<bool>());
  EXPECT_EQ(s["saved_weights"]["saved"], "start");
  EXPECT_EQ(bytes(out / "adapted.pt"), bytes(StartWeights()));  // the start checkpoint, whole
  const fs::path rejected = out / "adapted_rejected.pt";
  EXPECT_EQ(s["saved_weights"]["rejected"], rejected.string());
  EXPECT_GT(MaxDifference(Weights(StartWeights()), Weights(rejected.string())), 0);
  EXPECT_NE(Log().find("saved weights: the START weights"), std::string::npos);

  const fs::path kept = dir_ / "kept";
  ASSERT_EQ(Run("adapt-bag " + bag_.string() + " -o " + kept.string() + SmallRunFlags() +
                " --no-images --consistency-tolerance -0.9 --keep-adapted"),
            0)
      << Log();
  s = ReadJson(kept / "summary.json");
  EXPECT_FALSE(s["saved_weights"]["passed"].get<bool>());
  EXPECT_EQ(s["saved_weights"]["saved"], "adapted");
  EXPECT_FALSE(fs::exists(kept / "adapted_rejected.pt"));
  EXPECT_GT(MaxDifference(Weights(StartWeights()), Weights((kept / "adapted.pt").string())), 0);
  EXPECT_NE(Log().find("(--keep-adapted), although"), std::string::npos) << Log();
}

// SIGTERM while a window is in flight: adapt-bag gives the work in flight --stop-grace
// seconds, then writes what is done without it and exits 130; a second signal stops the wait at
// once. Windows of 512 planes with 4 adaptation steps per keyframe keep a step in flight for
// seconds at any moment (a run at the largest sizes a config allows takes minutes per step).
TEST_F(BagToolsTest, AdaptBagInterruptedInFlightWritesWhatIsDoneAndExits130) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  struct Case {
    std::string name;
    double grace;
    bool second_signal;
  };
  // A grace far shorter than a step or a forward pass here, so that the work in flight cannot
  // finish within it even on a loaded machine.
  for (const Case& c : {Case{"grace", 0.1, false}, Case{"second_signal", 600, true}}) {
    SCOPED_TRACE(c.name);
    const fs::path out = dir_ / ("interrupted_" + c.name);
    const fs::path log = dir_ / ("interrupted_" + c.name + ".txt");
    const std::string cmd = "exec " + amvs_ + " adapt-bag " + bag_.string() + " -o " +
                            out.string() + SmallRunFlags() +
                            " --set num_depths=512 --set adaptation_steps_per_keyframe=4"
                            " --set adaptation_max_pending_steps=8 --stop-grace " +
                            std::to_string(c.grace) + " >" + log.string() + " 2>&1";
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    auto read_log = [&] {
      std::ifstream in(log);
      return std::string(std::istreambuf_iterator<char>(in), {});
    };
    // Interrupted once two keyframes' files are out: inference and adaptation are under way.
    auto written = [&] {
      if (!fs::is_directory(out / "depth")) return 0;
      int n = 0;
      for (const auto& e : fs::directory_iterator(out / "depth"))
        n += e.path().extension() == ".pfm";
      return n;
    };
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(300);
    while (written() < 2 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_GE(written(), 2) << read_log();
    kill(pid, SIGTERM);
    if (c.second_signal) {
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      kill(pid, SIGTERM);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    const std::string text = read_log();
    ASSERT_TRUE(WIFEXITED(status)) << text;
    EXPECT_EQ(WEXITSTATUS(status), 130) << text;
    EXPECT_NE(
        text.find("did not finish " + std::string(c.second_signal ? "before the second interrupt"
                                                                  : "within --stop-grace 0.1 s")),
        std::string::npos)
        << text;
    // Everything that was done is at its final path, complete and loadable.
    const nlohmann::json s = ReadJson(out / "summary.json");
    EXPECT_TRUE(s["interrupted"].get<bool>());
    EXPECT_TRUE(s["in_flight_abandoned"].get<bool>());
    EXPECT_FALSE(s.contains("not_written")) << s.dump(2);
    EXPECT_NO_THROW(Weights((out / "adapted.pt").string()));
    EXPECT_NO_THROW(ReadPly((out / "map.ply").string()));
    std::ifstream csv(out / "keyframes.csv");
    std::string line;
    int rows = -1;  // the header
    while (std::getline(csv, line)) rows += !line.empty();
    EXPECT_GE(rows, 1);
    for (const auto& e : fs::directory_iterator(out)) {
      EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
    }
  }
}

// --force replaces the earlier run's outputs (no stale depth map stays beside the new ones); a
// full disk (a file-size limit here) fails with a message naming what was not written, and
// keeps what fitted, with no temporary files.
TEST_F(BagToolsTest, AdaptBagForceReplacesTheEarlierRunAndAFullDiskKeepsWhatFits) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path out = dir_ / "again";
  const std::string flags = SmallRunFlags() + " --no-adapt --no-images";
  ASSERT_EQ(Run("adapt-bag " + bag_.string() + " -o " + out.string() + flags + " --limit 8"), 0)
      << Log();
  std::ofstream(out / "depth" / "stale_99999.pfm") << "from an earlier run";
  std::ofstream(out / "notes.txt") << "the user's own file";
  ASSERT_EQ(
      Run("adapt-bag " + bag_.string() + " -o " + out.string() + flags + " --limit 4 --force"), 0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  int depth_files = 0;
  for (const auto& e : fs::directory_iterator(out / "depth")) {
    EXPECT_EQ(e.path().filename().string().find("stale"), std::string::npos);
    ++depth_files;
  }
  EXPECT_EQ(depth_files, s["keyframes"]["written"].get<int>()) << s.dump(2);
  EXPECT_TRUE(fs::exists(out / "notes.txt"));  // not ours: kept

  // About 600 KiB per file: the depth maps, the map and the logs fit, the 1.4 MB weights do not.
  const fs::path full = dir_ / "full";
  const std::string cmd = "trap '' XFSZ; ulimit -f 1200; exec " + amvs_ + " adapt-bag " +
                          bag_.string() + " -o " + full.string() + flags + " --limit 8 >" +
                          (dir_ / "log.txt").string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status)) << Log();
  EXPECT_NE(WEXITSTATUS(status), 0) << Log();
  const std::string log = Log();
  EXPECT_NE(log.find("could not write " + (full / "adapted.pt").string()), std::string::npos)
      << log;
  EXPECT_NE(log.find("Free space"), std::string::npos) << log;
  EXPECT_EQ(log.find("terminate called"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(full / "adapted.pt"));
  ASSERT_TRUE(fs::exists(full / "summary.json")) << log;
  const nlohmann::json f = ReadJson(full / "summary.json");
  ASSERT_TRUE(f.contains("not_written")) << f.dump(2);
  EXPECT_EQ(f["not_written"].size(), 1u) << f.dump(2);
  EXPECT_TRUE(fs::exists(full / "keyframes.csv"));
  EXPECT_TRUE(fs::exists(full / "map.ply"));
  for (const auto& e : fs::recursive_directory_iterator(full)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
}

TEST_F(BagToolsTest, AdaptBagNoAdaptKeepsTheStartWeights) {
  if (!fs::exists(StartWeights())) GTEST_SKIP() << "no default weights at " << StartWeights();
  const fs::path out = dir_ / "frozen";
  ASSERT_EQ(Run("adapt-bag " + bag_.string() + " -o " + out.string() + SmallRunFlags() +
                " --no-adapt --no-images --limit 8"),
            0)
      << Log();
  const nlohmann::json s = ReadJson(out / "summary.json");
  EXPECT_EQ(s["frames"]["read"], 8) << s.dump(2);
  EXPECT_EQ(s["adaptation"]["steps"], 0) << s.dump(2);
  EXPECT_EQ(s["adaptation"]["enabled"], false);
  EXPECT_FALSE(fs::exists(out / "images"));
  EXPECT_EQ(MaxDifference(Weights(StartWeights()), Weights((out / "adapted.pt").string())), 0.0);
}

}  // namespace
}  // namespace adaptive_mvs
