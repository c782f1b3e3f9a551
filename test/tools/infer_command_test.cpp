// `amvs infer` end to end on a rendered synthetic scan, run as a user runs it.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "amvs_command_test.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class InferCommandTest : public AmvsCommandTest {
 protected:
  InferCommandTest() : AmvsCommandTest("infer") {}
  // A rendered object-turntable scan of `views` views at width x height in DATA/ (MVSNet
  // layout, D = 16 in its cams); returns its folder.
  std::string RenderScan(int views, int width, int height) {
    test::SmallScan scan{"object-turntable", views, width, height};
    scan.seed = 0;
    scan.supersampling = 2;
    return test::ExportSmallScan(scan, (dir_ / "data").string(), 16);
  }
};

TEST_F(InferCommandTest, WritesDepthConfidenceAndLayoutForFusion) {
  const std::string scan = RenderScan(4, 160, 120);
  AdaptiveMvsNet net;
  SaveCheckpoint((dir_ / "w.pt").string(), *net, {});

  const fs::path out = dir_ / "out";
  ASSERT_EQ(Run("infer " + scan + " -c " + (dir_ / "w.pt").string() + " -o " + out.string() +
                " --num-views 3 --limit 2 --threads 2"),
            0)
      << Log();
  EXPECT_NE(Log().find("reference views: 2"), std::string::npos) << Log();
  const fs::path scene = out / fs::path(scan).filename();
  for (int id : {0, 1}) {
    char name[16];
    std::snprintf(name, sizeof(name), "%08d", id);
    const cv::Mat depth = ReadPfm((scene / "depth_est" / (std::string(name) + ".pfm")).string());
    const cv::Mat conf = ReadPfm((scene / "confidence" / (std::string(name) + ".pfm")).string());
    // 160x120 is cropped to 160x96 (multiples of 32); outputs are at 1/4 of that.
    EXPECT_EQ(depth.cols, 40);
    EXPECT_EQ(depth.rows, 24);
    EXPECT_EQ(conf.size(), depth.size());
    const MvsnetCam cam =
        ReadMvsnetCam((scene / "cams" / (std::string(name) + "_cam.txt")).string());
    double lo, hi;
    cv::minMaxLoc(depth, &lo, &hi);
    EXPECT_GE(lo, cam.depth_min - 1e-4);
    EXPECT_LE(hi, cam.depth_max + 1e-4);
    cv::minMaxLoc(conf, &lo, &hi);
    EXPECT_GE(lo, 0.0);
    EXPECT_LE(hi, 1.0);
    EXPECT_EQ(cam.depth_num, 16);
    EXPECT_EQ(cv::imread((scene / "depth_vis" / (std::string(name) + ".png")).string()).cols, 40);
    EXPECT_EQ(cv::imread((scene / "confidence_vis" / (std::string(name) + ".png")).string()).rows,
              24);
    EXPECT_EQ(cv::imread((scene / "images" / (std::string(name) + ".jpg")).string()).cols, 160);
  }
  const auto pairs = ReadPairFile((scene / "pair.txt").string());
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0].sources.size(), 2u);

  // The classical baseline writes the same layout on the same grid, without any checkpoint.
  const fs::path zncc = dir_ / "zncc";
  ASSERT_EQ(Run("infer " + scan + " -o " + zncc.string() +
                " --num-views 3 --limit 1 --method zncc --window 5"),
            0)
      << Log();
  EXPECT_NE(Log().find("plane-sweep stereo, zncc cost"), std::string::npos) << Log();
  const cv::Mat sweep =
      ReadPfm((zncc / fs::path(scan).filename() / "depth_est" / "00000000.pfm").string());
  EXPECT_EQ(sweep.cols, 40);
  EXPECT_EQ(sweep.rows, 24);
  EXPECT_NE(Run("infer " + scan + " -o " + zncc.string() + " --method census"), 0);
  EXPECT_NE(Log().find("census"), std::string::npos) << Log();
}

TEST_F(InferCommandTest, ARefinedCheckpointWritesHalfResolutionDepth) {
  const std::string scan = RenderScan(3, 128, 96);
  MvsNetConfig config;
  config.refine = true;
  AdaptiveMvsNet net(config);
  {
    at::NoGradGuard no_grad;
    net->refine->residual->weight.normal_(0.0, 0.05);  // so that fast and reference can differ
  }
  CheckpointInfo info;
  info.config = config;
  SaveCheckpoint((dir_ / "refined.pt").string(), *net, info);
  std::map<std::string, cv::Mat> depth;
  for (const std::string path : {"fast", "reference"}) {
    const fs::path out = dir_ / path;
    ASSERT_EQ(Run("infer " + scan + " -c " + (dir_ / "refined.pt").string() + " -o " +
                  out.string() + " --num-views 3 --limit 1 --threads 2 --path " + path),
              0)
        << Log();
    EXPECT_NE(Log().find("refined: depth at 1/2"), std::string::npos) << Log();
    const fs::path scene = out / fs::path(scan).filename();
    depth[path] = ReadPfm((scene / "depth_est" / "00000000.pfm").string());
    EXPECT_EQ(depth[path].cols, 64);  // 1/2 of 128x96
    EXPECT_EQ(depth[path].rows, 48);
    EXPECT_EQ(ReadPfm((scene / "confidence" / "00000000.pfm").string()).size(), depth[path].size());
    EXPECT_EQ(cv::imread((scene / "depth_vis" / "00000000.png").string()).cols, 64);
  }
  const MvsnetCam cam = ReadMvsnetCam(
      (dir_ / "fast" / fs::path(scan).filename() / "cams" / "00000000_cam.txt").string());
  EXPECT_LE(cv::norm(depth["fast"], depth["reference"], cv::NORM_INF),
            1e-4 * (cam.depth_max - cam.depth_min));
}

TEST_F(InferCommandTest, SceneRangeNarrowsTheHypothesesInASecondPass) {
  // An RGB-D sequence: its reader would take the range from the ground-truth depth, so auto
  // runs two passes, the checkpoint's range and then one fitted to the first.
  SyntheticSequenceRequest request;
  request.domain = "indoor-room";
  request.seed = 3;
  request.num_views = 9;
  request.width = 160;
  request.height = 128;
  request.frame_stride = 3;
  request.supersampling = 1;
  const SyntheticSequence seq = BuildSyntheticSequence(request);
  const SyntheticExportSummary exported = ExportRgbd(seq, (dir_ / "data").string());
  const std::string model = std::string(AMVS_SOURCE_DIR) + "/models/adaptive_mvs_default.pt";
  // The checkpoint's range and plane step, whatever the default weights were trained with;
  // the fitted pass at that step (spacing), as for weights trained on one fixed range.
  const MvsNetConfig net = ReadCheckpointInfo(model).config;
  const double lo = net.depth_min, hi = net.depth_max;
  const int planes = net.num_depths;
  const std::string common = "infer " + exported.directory + " --format rgbd -c " + model +
                             " --num-views 3 --ref-stride 4 --max-frame-gap 8 --limit 2 "
                             "--depth-range-planes spacing --threads 2 --no-images -o ";
  auto cam_of = [&](const fs::path& out, const std::string& id) {
    fs::path scene;
    for (const auto& e : fs::directory_iterator(out)) {
      if (e.is_directory()) scene = e.path();
    }
    return ReadMvsnetCam((scene / "cams" / (id + "_cam.txt")).string());
  };
  ASSERT_EQ(Run(common + (dir_ / "checkpoint").string() + " --depth-range checkpoint"), 0) << Log();
  EXPECT_NE(Log().find("depth range: checkpoint"), std::string::npos) << Log();
  const MvsnetCam wide = cam_of(dir_ / "checkpoint", "00000000");
  EXPECT_NEAR(wide.depth_min, lo, 1e-4);
  EXPECT_NEAR(wide.depth_max, hi, 1e-3 * hi);
  EXPECT_EQ(wide.depth_num, planes);

  ASSERT_EQ(Run(common + (dir_ / "scene").string()), 0) << Log();
  EXPECT_NE(Log().find("depth range: scene (two passes"), std::string::npos) << Log();
  EXPECT_NE(Log().find("2 view(s) fitted"), std::string::npos) << Log();
  fs::path scene_dir;
  for (const auto& e : fs::directory_iterator(dir_ / "scene")) {
    if (e.is_directory()) scene_dir = e.path();
  }
  for (const std::string id : {"00000000", "00000004"}) {
    const MvsnetCam cam = cam_of(dir_ / "scene", id);
    // The checkpoint's plane spacing over the fitted range: fewer planes.
    EXPECT_LT(cam.depth_num, planes);
    EXPECT_EQ(cam.depth_num % 8, 0);
    EXPECT_NEAR(1 / cam.depth_min - 1 / cam.depth_max,
                (cam.depth_num - 1) * (1 / lo - 1 / hi) / (planes - 1), 1e-3);
    EXPECT_GT(cam.depth_min, 0.6) << id;  // the room is 1.5..4.5 m deep
    EXPECT_LT(cam.depth_max, 12.0) << id;
    EXPECT_LT(1 / cam.depth_min - 1 / cam.depth_max, 0.5 * (1 / lo - 1 / hi)) << id;
    // Most of the true depth lies inside, and so does what was predicted.
    const cv::Mat gt = ReadPfm((scene_dir / "depth_gt" / (id + ".pfm")).string());
    const cv::Mat est = ReadPfm((scene_dir / "depth_est" / (id + ".pfm")).string());
    const int valid = cv::countNonZero(gt > 0);
    const int inside = cv::countNonZero((gt >= cam.depth_min) & (gt <= cam.depth_max));
    EXPECT_GT(inside, 0.9 * valid) << id;
    double lo, hi;
    cv::minMaxLoc(est, &lo, &hi);
    EXPECT_GE(lo, cam.depth_min - 1e-4);
    EXPECT_LE(hi, cam.depth_max + 1e-4);
  }
  // The classical methods have no range of their own.
  EXPECT_NE(Run(common + (dir_ / "zncc").string() + " --method zncc --depth-range scene"), 0);
  EXPECT_NE(Log().find("--depth-range"), std::string::npos) << Log();
}

TEST_F(InferCommandTest, BadInputsFailWithAMessage) {
  EXPECT_NE(Run("infer " + dir_.string() + " -c " + (dir_ / "none.pt").string() + " -o " +
                (dir_ / "o").string()),
            0);
  EXPECT_NE(Log().find("none.pt"), std::string::npos) << Log();
  {
    std::ofstream bad(dir_ / "bad.pt");
    bad << "garbage";
  }
  EXPECT_NE(Run("infer " + dir_.string() + " -c " + (dir_ / "bad.pt").string() + " -o " +
                (dir_ / "o").string()),
            0);
  EXPECT_NE(Log().find("not a readable adaptive_mvs checkpoint"), std::string::npos) << Log();
}

// Weights that load but compute NaN (scaled by 1e30) stop infer with a message instead of
// writing depth maps of NaN with exit code 0.
TEST_F(InferCommandTest, WeightsThatComputeNaNAreAnError) {
  const std::string scan = RenderScan(3, 160, 120);
  AdaptiveMvsNet net;
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) p.mul_(1e30);
  }
  SaveCheckpoint((dir_ / "scaled.pt").string(), *net, {});
  EXPECT_NE(Run("infer " + scan + " -c " + (dir_ / "scaled.pt").string() + " -o " +
                (dir_ / "out").string() + " --num-views 3 --limit 1 --threads 2"),
            0);
  EXPECT_NE(Log().find("NaN or Inf"), std::string::npos) << Log();
  EXPECT_NE(Log().find("scaled.pt"), std::string::npos) << Log();
}

}  // namespace
}  // namespace adaptive_mvs
