#include "adaptive_mvs/data/rgbd_sequence_dataset.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

std::string FramePath(const std::string& dir, int i, const std::string& what) {
  char b[64];
  std::snprintf(b, sizeof(b), "/frame-%06d.", i);
  return dir + b + what;
}

// Writes a 64x48 sequence: camera moving 1 cm per frame along x, looking at a wall at 2 m
// (depth 2000 mm) with a 65535 stripe and a 0 stripe; depth K = 50/50/31.5/23.5.
void WriteSequence(const std::string& dir, int frames, const std::string& color_ext = "png") {
  fs::create_directories(dir);
  std::ofstream(dir + "/camera-intrinsics.txt") << "50 0 31.5\n0 50 23.5\n0 0 1\n";
  for (int i = 0; i < frames; ++i) {
    cv::Mat color(48, 64, CV_8UC3, cv::Scalar(20, 100 + i, 200));
    cv::imwrite(FramePath(dir, i, "color." + color_ext), color);
    cv::Mat depth(48, 64, CV_16UC1, cv::Scalar(2000));
    depth.col(0).setTo(65535);
    depth.col(1).setTo(0);
    cv::imwrite(FramePath(dir, i, "depth.png"), depth);
    std::ofstream(FramePath(dir, i, "pose.txt"))
        << "1 0 0 " << 0.01 * i << "\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
  }
}

class RgbdSequenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = adaptive_mvs::test::MakeScratchDir("amvs_rgbd_test");
    seq_ = root_ + "/kitchen";
  }
  void TearDown() override { fs::remove_all(root_); }
  std::string root_, seq_;
};

TEST_F(RgbdSequenceTest, IndexesReferencesAndPicksParallaxNeighbours) {
  WriteSequence(seq_, 60);
  DatasetConfig config;
  config.num_sources = 2;
  config.rgbd.reference_stride = 20;
  const auto ds = OpenDataset("auto", seq_, config);
  EXPECT_EQ(ds->format(), "rgbd");
  EXPECT_EQ(ds->scenes(), std::vector<std::string>{"kitchen"});
  ASSERT_EQ(ds->size(), 3u);
  EXPECT_EQ(ds->SampleName(1), "kitchen/ref 20");
  const MultiViewSample s = ds->Load(1);
  ASSERT_EQ(s.num_sources(), 2);
  for (int k = 1; k <= 2; ++k) {
    const int gap = std::abs(s.views[k].id - 20);
    // At 2 m the 5 degree prior wants ~17 cm: far more than the 1 cm of adjacent frames.
    EXPECT_GE(gap, 10) << s.views[k].id;
    EXPECT_LE(gap, config.rgbd.max_frame_gap);
  }
  EXPECT_NEAR(s.views[0].T_world_cam.translation().x(), 0.2, 1e-12);
  EXPECT_DOUBLE_EQ(s.views[0].camera.fx(), 50);
  ASSERT_TRUE(s.has_depth_gt());
  EXPECT_FLOAT_EQ(s.depth_gt.at<float>(10, 10), 2.0f);
  EXPECT_EQ(s.depth_gt.at<float>(10, 0), 0.f);  // 65535 = invalid
  EXPECT_EQ(s.depth_gt.at<float>(10, 1), 0.f);  // 0 = invalid
  EXPECT_EQ(s.mask_gt.at<uint8_t>(10, 0), 0);
  EXPECT_LT(s.depth_min, 2.0);
  EXPECT_GT(s.depth_max, 2.0);
  EXPECT_LT(s.depth_max, 3.0);
  EXPECT_EQ(static_cast<int>(s.depth_hypotheses.size()), DatasetConfig::kDefaultNumDepths);
}

TEST_F(RgbdSequenceTest, FrameRangeStrideAndConfiguredRange) {
  WriteSequence(seq_, 40, "jpg");
  DatasetConfig config;
  config.num_sources = 1;
  config.num_depths = 32;
  config.depth_min = 0.5;
  config.depth_max = 4.0;
  config.depth_sampling = DepthSampling::kUniformInverseDepth;
  config.rgbd.scene_depth = 2.0;
  config.rgbd.first_frame = 5;
  config.rgbd.last_frame = 35;
  config.rgbd.frame_stride = 5;
  config.rgbd.reference_stride = 2;
  RgbdSequenceDataset ds(seq_, config);
  EXPECT_EQ(ds.frame_ids(), (std::vector<int>{5, 10, 15, 20, 25, 30, 35}));
  EXPECT_EQ(ds.size(), 4u);  // 5, 15, 25, 35
  const MultiViewSample s = ds.Load(0);
  EXPECT_EQ(s.views[0].id, 5);
  EXPECT_EQ(s.views[1].id % 5, 0);
  EXPECT_DOUBLE_EQ(s.depth_min, 0.5);
  EXPECT_DOUBLE_EQ(s.depth_max, 4.0);
  EXPECT_EQ(s.depth_hypotheses.size(), 32u);
  EXPECT_NE(s.views[0].image_path.find(".color.jpg"), std::string::npos);
}

TEST_F(RgbdSequenceTest, ColourIntrinsicsReprojectTheDepth) {
  WriteSequence(seq_, 30);
  DatasetConfig config;
  config.num_sources = 1;
  config.rgbd.reference_stride = 15;
  config.rgbd.color_fx = config.rgbd.color_fy = 40;  // wider colour camera
  config.rgbd.color_cx = 31.5;
  config.rgbd.color_cy = 23.5;
  const auto ds = OpenDataset("rgbd", seq_, config);
  const MultiViewSample s = ds->Load(0);
  EXPECT_DOUBLE_EQ(s.views[0].camera.fx(), 40);
  ASSERT_EQ(s.depth_gt.size(), cv::Size(64, 48));
  // The depth camera sees only the middle 80% of the colour image.
  EXPECT_FLOAT_EQ(s.depth_gt.at<float>(23, 31), 2.0f);
  EXPECT_EQ(s.depth_gt.at<float>(23, 2), 0.f);
  EXPECT_EQ(s.depth_gt.at<float>(1, 31), 0.f);
  // No holes inside the covered region.
  for (int c = 8; c < 56; ++c) EXPECT_GT(s.depth_gt.at<float>(23, c), 0.f) << c;
}

TEST(ReprojectDepthTest, IdentityMagnificationAndZBuffer) {
  const PinholeCamera cam(50, 50, 15.5, 11.5, 32, 24);
  cv::Mat depth(24, 32, CV_32FC1, cv::Scalar(3.f));
  depth(cv::Rect(10, 10, 4, 4)) = 1.f;
  const cv::Mat same = ReprojectDepth(depth, cam, cam);
  EXPECT_EQ(cv::norm(same, depth, cv::NORM_INF), 0);
  // Magnified 2x: every pixel covered, the near square grows to 8x8.
  const PinholeCamera tele(100, 100, 15.5, 11.5, 32, 24);
  const cv::Mat mag = ReprojectDepth(depth, cam, tele);
  EXPECT_EQ(cv::countNonZero(mag), 32 * 24);
  EXPECT_EQ(cv::countNonZero(mag == 1.f), 64);
  // Moving the camera sideways makes the near square cover far pixels: nearest wins.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation().x() = 0.02;  // points shift right in the target, the near ones by 1 px
  const cv::Mat moved = ReprojectDepth(depth, cam, cam, T);
  EXPECT_FLOAT_EQ(moved.at<float>(11, 14), 1.f);
  EXPECT_FLOAT_EQ(moved.at<float>(11, 8), 3.f);
  EXPECT_EQ(moved.at<float>(11, 10), 0.f);  // disoccluded: nothing seen there
}

TEST_F(RgbdSequenceTest, MalformedFilesAreReportedWithTheirNames) {
  WriteSequence(seq_, 30);
  std::ofstream(FramePath(seq_, 3, "pose.txt")) << "1 0 0 0\n0 1 0 0\n0 0 1\n";
  std::ofstream(FramePath(seq_, 4, "pose.txt")) << "-inf 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
  std::ofstream(FramePath(seq_, 5, "pose.txt")) << "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
  std::ofstream(FramePath(seq_, 6, "color.png")).flush();  // 0 bytes
  DatasetConfig config;
  config.num_sources = 1;
  const auto ds = OpenDataset("rgbd", seq_, config);
  ASSERT_EQ(ds->skipped().size(), 4u);
  EXPECT_NE(ds->skipped()[0].find(FramePath(seq_, 3, "pose.txt")), std::string::npos);
  EXPECT_NE(ds->skipped()[0].find("truncated"), std::string::npos) << ds->skipped()[0];
  EXPECT_NE(ds->skipped()[1].find("'-inf'"), std::string::npos) << ds->skipped()[1];
  EXPECT_NE(ds->skipped()[2].find("orthonormal"), std::string::npos) << ds->skipped()[2];
  EXPECT_NE(ds->skipped()[3].find("empty"), std::string::npos) << ds->skipped()[3];

  auto expect_error = [](const std::function<void()>& f, const std::string& path,
                         const std::string& what) {
    try {
      f();
      FAIL() << "no error for " << path;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  const std::string intr = seq_ + "/camera-intrinsics.txt";
  std::ofstream(intr) << "50 0 31.5\n0 50 23.5\n0 0 x\n";
  expect_error([&] { RgbdSequenceDataset d(seq_); }, intr, "'x'");
  std::ofstream(intr) << "50 0 31.5\n0 50 23.5\n";
  expect_error([&] { RgbdSequenceDataset d(seq_); }, intr, "truncated");
  fs::remove(intr);
  expect_error([&] { RgbdSequenceDataset d(seq_); }, intr, "missing");
  const std::string missing_pose = seq_ + "/nope.pose.txt";
  expect_error([&] { ReadMatrix4File(missing_pose); }, missing_pose, "cannot open");
  const std::string depth8 = seq_ + "/eight.png";
  cv::imwrite(depth8, cv::Mat(4, 4, CV_8UC1, cv::Scalar(9)));
  expect_error([&] { ReadDepthPng16(depth8); }, depth8, "16-bit");
  expect_error([&] { ReadDepthPng16(seq_ + "/none.png"); }, seq_ + "/none.png", "missing");
  // A frame number no int holds is named, not a bare "stoi".
  std::ofstream(intr) << "50 0 31.5\n0 50 23.5\n0 0 1\n";
  const std::string long_name = seq_ + "/frame-12345678901234567890.pose.txt";
  std::ofstream(long_name) << "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
  expect_error([&] { RgbdSequenceDataset d(seq_); }, long_name, "more than 9 digits");
}

// ../shared/data/7scenes-redkitchen, when present.
class SevenScenesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const char* env = std::getenv("AMVS_SHARED_DATA");
    dir_ = env ? std::string(env) + "/7scenes-redkitchen" : "";
    if (dir_.empty() || !fs::is_directory(dir_)) {
      GTEST_SKIP() << "7-Scenes data not found (AMVS_SHARED_DATA=" << (env ? env : "<unset>")
                   << "); skipping the real-data checks";
    }
  }
  std::string dir_;
};

TEST_F(SevenScenesTest, LoadsAtColourIntrinsicsWithParallaxNeighbours) {
  DatasetConfig config;
  config.num_sources = 4;
  config.rgbd.reference_stride = 50;
  config.rgbd.color_fx = config.rgbd.color_fy = 525;
  config.rgbd.color_cx = 320;
  config.rgbd.color_cy = 240;
  const auto ds = OpenDataset("auto", dir_, config);
  EXPECT_EQ(ds->format(), "rgbd");
  EXPECT_EQ(ds->size(), 20u);
  EXPECT_TRUE(ds->skipped().empty()) << ds->skipped().front();
  std::vector<int> gaps;
  for (size_t i : {size_t{0}, size_t{7}, size_t{15}}) {
    const MultiViewSample s = ds->Load(i);
    ASSERT_EQ(s.num_sources(), 4);
    EXPECT_DOUBLE_EQ(s.reference().camera.fx(), 525);
    EXPECT_EQ(s.reference().image.size(), cv::Size(640, 480));
    ASSERT_EQ(s.depth_gt.size(), cv::Size(640, 480));
    for (int k = 1; k <= 4; ++k) gaps.push_back(std::abs(s.views[k].id - s.views[0].id));
    double lo, hi;
    cv::minMaxLoc(s.depth_gt, &lo, &hi, nullptr, nullptr, s.mask_gt);
    EXPECT_GT(lo, 0.2);
    EXPECT_LT(hi, 10.0);  // no 65535 mm read as 65.5 m
    const double valid = cv::countNonZero(s.mask_gt) / 307200.0;
    EXPECT_GT(valid, 0.4);
    // The border the depth camera (585) does not see in the colour camera (525) is empty.
    EXPECT_EQ(cv::countNonZero(s.mask_gt.colRange(0, 25)), 0);
    EXPECT_LT(s.depth_min, lo * 1.2);
    EXPECT_GT(s.depth_max, hi * 0.9);
    // Re-projection is a scaling about the centre: colour pixel u sees depth pixel
    // (u - 320) * 585 / 525 + 320.
    const cv::Mat raw = ReadDepthPng16(FramePath(dir_, s.views[0].id, "depth.png"));
    int compared = 0, agree = 0;
    for (int v = 100; v < 380; v += 37) {
      for (int u = 100; u < 540; u += 41) {
        const int ud = static_cast<int>(std::lround((u - 320) * 585.0 / 525 + 320));
        const int vd = static_cast<int>(std::lround((v - 240) * 585.0 / 525 + 240));
        const float a = s.depth_gt.at<float>(v, u), b = raw.at<float>(vd, ud);
        if (a > 0 && b > 0) {
          ++compared;
          if (std::abs(a - b) < 0.03 * b) ++agree;
        }
      }
    }
    EXPECT_GT(compared, 40);
    EXPECT_GT(agree, 0.9 * compared);
  }
  std::sort(gaps.begin(), gaps.end());
  EXPECT_GE(gaps[gaps.size() / 2], 10) << "median neighbour gap";
  EXPECT_GE(gaps.front(), 2);
}

}  // namespace
}  // namespace adaptive_mvs
