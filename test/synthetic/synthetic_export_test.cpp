#include "adaptive_mvs/synthetic/synthetic_export.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/geometry/view_selection.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

namespace fs = std::filesystem;

class SyntheticExportTest : public ::testing::Test {
 protected:
  void SetUp() override { root_ = test::TestScratchDir("export"); }
  void TearDown() override { fs::remove_all(root_); }

  static SyntheticSequence Sequence(const std::string& domain, int views) {
    SyntheticSequenceRequest r;
    r.domain = domain;
    r.seed = 7;
    r.num_views = views;
    r.width = 96;
    r.height = 72;
    r.frame_stride = 4;
    return BuildSyntheticSequence(r);
  }

  static RenderedView Render(const SyntheticSequence& s, int i) {
    return SceneRenderer(s.scene).Render(s.camera, s.T_world_cam[i], s.render_options[i]);
  }

  static void ExpectNoTemporaryFiles(const fs::path& dir) {
    for (const auto& entry : fs::recursive_directory_iterator(dir)) {
      EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos)
          << "left behind: " << entry.path();
    }
  }

  fs::path root_;
};

Eigen::Matrix4d ReadMatrix4(const std::string& path) {
  std::ifstream in(path);
  Eigen::Matrix4d M;
  for (int i = 0; i < 16; ++i) {
    if (!(in >> M(i / 4, i % 4))) ADD_FAILURE() << path << ": fewer than 16 numbers";
  }
  std::string extra;
  EXPECT_FALSE(in >> extra) << path << ": trailing '" << extra << "'";
  return M;
}

TEST_F(SyntheticExportTest, MvsnetLayoutHasTheDocumentedFilesAndContent) {
  const SyntheticSequence s = Sequence("object-turntable", 12);
  SyntheticExportOptions options;
  options.num_depths = 128;
  int progress_calls = 0;
  options.progress = [&](int done, int total, double) {
    ++progress_calls;
    EXPECT_EQ(total, 12);
    EXPECT_EQ(done, progress_calls);
  };
  const SyntheticExportSummary summary = ExportMvsnet(s, root_.string(), options);
  const fs::path dir = root_ / "object-turntable_7";
  EXPECT_EQ(summary.directory, dir.string());
  EXPECT_EQ(summary.num_views, 12);
  EXPECT_EQ(progress_calls, 12);
  EXPECT_EQ(summary.file_counts.at("images"), 12);
  EXPECT_EQ(summary.file_counts.at("pair.txt"), 1);
  EXPECT_GT(summary.depth_max, summary.depth_min);
  ExpectNoTemporaryFiles(dir);

  const std::vector<PairEntry> pairs = ReadPairFile((dir / "pair.txt").string());
  ASSERT_EQ(pairs.size(), 12u);
  for (int i = 0; i < 12; ++i) {
    const std::string name = MvsnetViewName(i);
    ASSERT_EQ(name.size(), 8u);
    const RenderedView view = Render(s, i);

    const cv::Mat depth = ReadPfm((dir / "depths" / (name + ".pfm")).string());
    ASSERT_EQ(depth.type(), CV_32FC1);
    EXPECT_EQ(cv::norm(depth, view.depth, cv::NORM_INF), 0.0) << "depth " << name;

    const cv::Mat jpg = cv::imread((dir / "images" / (name + ".jpg")).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(jpg.empty()) << name;
    cv::Mat rgb8;
    cv::cvtColor(jpg, rgb8, cv::COLOR_BGR2RGB);
    cv::Mat expected;
    view.image.convertTo(expected, CV_8UC3, 255.0);
    // JPEG at quality 95 with chroma subsampling: close on average, channel means nearly equal
    // (a swapped R/B order would show up here).
    EXPECT_LT(cv::norm(rgb8, expected, cv::NORM_L1) / rgb8.total() / 3, 8.0) << name;
    const cv::Scalar got_mean = cv::mean(rgb8), want_mean = cv::mean(expected);
    for (int ch = 0; ch < 3; ++ch) {
      EXPECT_NEAR(got_mean[ch], want_mean[ch], 1.5) << "channel " << ch << " of " << name;
    }

    const MvsnetCam cam = ReadMvsnetCam((dir / "cams" / (name + "_cam.txt")).string());
    EXPECT_TRUE(cam.T_cam_world.isApprox(s.T_world_cam[i].inverse().matrix(), 1e-8)) << name;
    EXPECT_TRUE(cam.K.isApprox(s.camera.K(), 1e-9)) << name;
    EXPECT_EQ(cam.depth_num, 128);
    double lo, hi;
    cv::minMaxLoc(view.depth, &lo, &hi, nullptr, nullptr, view.depth > 0);
    EXPECT_GT(cam.depth_min, 0);
    EXPECT_LT(cam.depth_min, lo);
    EXPECT_GT(cam.depth_max, hi);
    EXPECT_LT(cam.depth_max, hi * 1.05);
    EXPECT_NEAR(cam.depth_min + 127 * cam.depth_interval, cam.depth_max, 1e-6 * cam.depth_max);

    // pair.txt: 10 neighbours, best first, PoseScore at the median depth.
    const PairEntry& p = pairs[i];
    EXPECT_EQ(p.ref, i);
    ASSERT_EQ(p.sources.size(), 10u) << name;
    std::vector<float> valid;
    for (int v = 0; v < view.depth.rows; ++v) {
      for (int u = 0; u < view.depth.cols; ++u) {
        if (view.depth.at<float>(v, u) > 0) valid.push_back(view.depth.at<float>(v, u));
      }
    }
    std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
    const double median = valid[valid.size() / 2];
    for (size_t k = 0; k < p.sources.size(); ++k) {
      const auto [id, score] = p.sources[k];
      EXPECT_NE(id, i);
      if (k > 0) EXPECT_LE(score, p.sources[k - 1].second);
      const double expected_score =
          PoseScore(s.camera, s.T_world_cam[i], s.camera, s.T_world_cam[id], median);
      EXPECT_NEAR(score, expected_score, 1e-5 * std::max(1.0, expected_score));
    }
    EXPECT_GT(p.sources[0].second, 0) << name;
  }
}

TEST_F(SyntheticExportTest, RgbdLayoutRoundTripsColourDepthPoseAndIntrinsics) {
  const SyntheticSequence s = Sequence("outdoor-facades", 3);  // sky: invalid depth
  const SyntheticExportSummary summary = ExportRgbd(s, root_.string());
  const fs::path dir = root_ / "outdoor-facades_7";
  EXPECT_EQ(summary.format, "rgbd");
  EXPECT_EQ(summary.file_counts.at("color"), 3);
  EXPECT_LT(summary.valid_fraction, 1.0);
  ExpectNoTemporaryFiles(dir);
  EXPECT_EQ(RgbdFramePrefix(2), "frame-000002");

  std::ifstream kin((dir / "camera-intrinsics.txt").string());
  Eigen::Matrix3d K;
  for (int i = 0; i < 9; ++i) ASSERT_TRUE(kin >> K(i / 3, i % 3));
  EXPECT_TRUE(K.isApprox(s.camera.K(), 1e-12));

  for (int i = 0; i < 3; ++i) {
    const std::string prefix = (dir / RgbdFramePrefix(i)).string();
    const RenderedView view = Render(s, i);
    const cv::Mat color = cv::imread(prefix + ".color.png", cv::IMREAD_UNCHANGED);
    ASSERT_EQ(color.type(), CV_8UC3);
    cv::Mat expected_bgr;
    cv::cvtColor(view.image, expected_bgr, cv::COLOR_RGB2BGR);
    expected_bgr.convertTo(expected_bgr, CV_8UC3, 255.0);
    EXPECT_EQ(cv::norm(color, expected_bgr, cv::NORM_INF), 0.0) << "PNG must be lossless BGR";

    const cv::Mat depth = cv::imread(prefix + ".depth.png", cv::IMREAD_UNCHANGED);
    ASSERT_EQ(depth.type(), CV_16UC1);
    int invalid = 0;
    for (int v = 0; v < depth.rows; ++v) {
      for (int u = 0; u < depth.cols; ++u) {
        const float gt = view.depth.at<float>(v, u);
        const uint16_t mm = depth.at<uint16_t>(v, u);
        if (gt <= 0) {
          EXPECT_EQ(mm, 0);
          ++invalid;
        } else if (gt < 65.0f) {
          EXPECT_NEAR(mm, gt * 1000.0, 0.5001);
        }
      }
    }
    EXPECT_GT(invalid, 0) << "the sky has no depth";

    const Eigen::Matrix4d pose = ReadMatrix4(prefix + ".pose.txt");
    EXPECT_TRUE(pose.isApprox(s.T_world_cam[i].matrix(), 1e-12)) << "camera-to-world";
  }
}

TEST_F(SyntheticExportTest, UnwritableOutputAndBadOptionsAreInputErrorsNamingTheProblem) {
  const SyntheticSequence s = Sequence("indoor-room", 2);
  // A regular file where a directory should be: nothing can be created below it.
  fs::create_directories(root_);
  const fs::path blocker = root_ / "not_a_directory";
  std::ofstream(blocker.string()) << "x";
  const std::string out = (blocker / "out").string();
  for (const bool mvsnet : {true, false}) {
    try {
      if (mvsnet) {
        ExportMvsnet(s, out);
      } else {
        ExportRgbd(s, out);
      }
      ADD_FAILURE() << "wrote below a regular file";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(out), std::string::npos) << e.what();
    }
  }
  SyntheticExportOptions bad;
  bad.num_depths = 1;
  try {
    ExportMvsnet(s, (root_ / "ok").string(), bad);
    ADD_FAILURE() << "num_depths 1 accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("num_depths"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ExportRgbd(s, ""), InputError);
}

TEST_F(SyntheticExportTest, FewerViewsThanNeighboursGiveShorterPairLists) {
  const SyntheticSequence s = Sequence("indoor-room", 4);
  ExportMvsnet(s, root_.string());
  const auto pairs = ReadPairFile((root_ / "indoor-room_7" / "pair.txt").string());
  ASSERT_EQ(pairs.size(), 4u);
  for (const auto& p : pairs) EXPECT_EQ(p.sources.size(), 3u);
}

// The `amvs render` front end, when the test runs under ctest (which names the binary).
TEST_F(SyntheticExportTest, RenderCommandWritesScenesAndExplainsErrors) {
  const char* binary = std::getenv("AMVS_BINARY");
  if (!binary || !fs::exists(binary)) GTEST_SKIP() << "AMVS_BINARY not set (run under ctest)";
  fs::create_directories(root_);
  const std::string log = (root_ / "log.txt").string();
  auto run = [&](const std::string& args) {
    const std::string cmd = std::string(binary) + " render " + args + " > " + log + " 2>&1";
    const int status = std::system(cmd.c_str());
    std::ifstream in(log);
    std::stringstream text;
    text << in.rdbuf();
    return std::make_pair(WEXITSTATUS(status), text.str());
  };
  const auto [ok, ok_text] = run("--domain indoor-room --out " + (root_ / "cli").string() +
                                 " --views 3 --width 64 --height 48 --scenes 2 --seed 4");
  EXPECT_EQ(ok, 0) << ok_text;
  EXPECT_TRUE(fs::exists(root_ / "cli" / "indoor-room_4" / "pair.txt")) << ok_text;
  EXPECT_TRUE(fs::exists(root_ / "cli" / "indoor-room_5" / "depths" / "00000002.pfm"));
  EXPECT_NE(ok_text.find("view 3/3"), std::string::npos) << ok_text;
  EXPECT_NE(ok_text.find("64x48"), std::string::npos) << ok_text;

  const auto [bad, bad_text] = run("--domain nowhere --out " + (root_ / "cli").string());
  EXPECT_EQ(bad, 2) << bad_text;
  EXPECT_NE(bad_text.find("object-turntable"), std::string::npos) << bad_text;
  const auto [no_out, no_out_text] = run("--domain indoor-room");
  EXPECT_EQ(no_out, 2);
  EXPECT_NE(no_out_text.find("--out"), std::string::npos) << no_out_text;
  const auto [help, help_text] = run("--help");
  EXPECT_EQ(help, 0);
  EXPECT_NE(help_text.find("amvs info"), std::string::npos);
  EXPECT_NE(help_text.find("pair.txt"), std::string::npos);
}

}  // namespace
}  // namespace adaptive_mvs
