// `amvs infer` end to end on a rendered synthetic scan, run as a user runs it.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/data/synthetic_domains.h"
#include "adaptive_mvs/data/synthetic_export.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "amvs_command_test.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class InferCommandTest : public AmvsCommandTest {
 protected:
  InferCommandTest() : AmvsCommandTest("infer") {}
};

TEST_F(InferCommandTest, WritesDepthConfidenceAndLayoutForFusion) {
  SyntheticSequenceRequest request;
  request.domain = "object-turntable";
  request.num_views = 4;
  request.width = 160;
  request.height = 120;
  const SyntheticSequence seq = BuildSyntheticSequence(request);
  SyntheticExportOptions export_options;
  export_options.num_depths = 16;
  const SyntheticExportSummary scan = ExportMvsnet(seq, (dir_ / "data").string(), export_options);
  AdaptiveMvsNet net;
  SaveCheckpoint((dir_ / "w.pt").string(), *net, {});

  const fs::path out = dir_ / "out";
  ASSERT_EQ(Run("infer " + scan.directory + " -c " + (dir_ / "w.pt").string() + " -o " +
                out.string() + " --num-views 3 --limit 2 --threads 2"),
            0)
      << Log();
  EXPECT_NE(Log().find("reference views: 2"), std::string::npos) << Log();
  const fs::path scene = out / seq.name;
  for (int id : {0, 1}) {
    char name[16];
    std::snprintf(name, sizeof(name), "%08d", id);
    const cv::Mat depth = ReadPfm((scene / "depth_est" / (std::string(name) + ".pfm")).string());
    const cv::Mat conf = ReadPfm((scene / "confidence" / (std::string(name) + ".pfm")).string());
    // 160x120 is cropped to 160x96 (multiples of 32); outputs are at 1/4 of that.
    EXPECT_EQ(depth.cols, 40);
    EXPECT_EQ(depth.rows, 24);
    EXPECT_EQ(conf.size(), depth.size());
    const MvsnetCam cam = ReadMvsnetCam((scene / "cams" / (std::string(name) + "_cam.txt")).string());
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
  ASSERT_EQ(Run("infer " + scan.directory + " -o " + zncc.string() +
                " --num-views 3 --limit 1 --method zncc --window 5"),
            0)
      << Log();
  EXPECT_NE(Log().find("plane-sweep stereo, zncc cost"), std::string::npos) << Log();
  const cv::Mat sweep = ReadPfm((zncc / seq.name / "depth_est" / "00000000.pfm").string());
  EXPECT_EQ(sweep.cols, 40);
  EXPECT_EQ(sweep.rows, 24);
  EXPECT_NE(Run("infer " + scan.directory + " -o " + zncc.string() + " --method census"), 0);
  EXPECT_NE(Log().find("census"), std::string::npos) << Log();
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

}  // namespace
}  // namespace adaptive_mvs
