// render -> fuse -> evaluate end to end through the `amvs` program, as a user runs it.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "amvs_command_test.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class FuseCommandTest : public AmvsCommandTest {
 protected:
  FuseCommandTest() : AmvsCommandTest("fuse_cmd") {}
};

TEST_F(FuseCommandTest, RenderFuseEvaluate) {
  const fs::path data = dir_ / "data";
  ASSERT_EQ(Run("render --domain object-turntable --views 8 --width 160 --height 128 "
                "--supersampling 1 --gt-points --gt-density 3 --threads 2 --out " +
                data.string()),
            0)
      << Log();
  const fs::path scene = data / "object-turntable_0";
  ASSERT_TRUE(fs::exists(scene / "gt_points.ply")) << Log();
  EXPECT_NE(Log().find("ground-truth surface points"), std::string::npos) << Log();

  const fs::path fused = dir_ / "fused.ply";
  ASSERT_EQ(Run("fuse " + scene.string() + " --depth-dir depths --min-views 2 --threads 2 -o " +
                fused.string()),
            0)
      << Log();
  const std::string log = Log();
  for (const char* s :
       {"reprojection error < 1", "relative depth difference < 0.01", "agreeing views >= 2",
        "confidence > 0.8", "points kept:", "points/s", "confidence: none"}) {
    EXPECT_NE(log.find(s), std::string::npos) << "missing '" << s << "' in\n" << log;
  }
  const PointCloud cloud = ReadPly(fused.string());
  ASSERT_GT(cloud.size(), 1000u);

  const fs::path json = dir_ / "eval.json";
  ASSERT_EQ(Run("evaluate --cloud " + fused.string() + " --gt-cloud " +
                (scene / "gt_points.ply").string() + " --cap 0.05 --thresholds 0.002,0.01 --json " +
                json.string()),
            0)
      << Log();
  EXPECT_NE(Log().find("accuracy"), std::string::npos) << Log();
  std::ifstream in(json);
  const nlohmann::json j = nlohmann::json::parse(in);
  const auto& c = j.at("cloud");
  // Exact depths: the fused points lie on the surface (accuracy well below the ~1.7 mm spacing
  // of the ground-truth samples); completeness is bounded by the fused cloud's own sampling
  // (one point per pixel of a 160 x 128 image, 8 to 20 mm apart at these depths).
  EXPECT_LT(c.at("accuracy").get<double>(), 0.0015) << j.dump(2);
  EXPECT_LT(c.at("completeness").get<double>(), 0.01) << j.dump(2);
  EXPECT_GT(c.at("thresholds").at(1).at("precision").get<double>(), 0.99) << j.dump(2);
  EXPECT_GT(c.at("thresholds").at(1).at("fscore").get<double>(), 0.7) << j.dump(2);

  // Depth evaluation of the ground truth against itself is perfect.
  ASSERT_EQ(Run("evaluate --depth-dir " + (scene / "depths").string() + " --gt-depth-dir " +
                (scene / "depths").string() + " --abs-thresholds 0.01"),
            0)
      << Log();
  EXPECT_NE(Log().find("coverage 100.00 %"), std::string::npos) << Log();

  // Bad input: a clear message and exit code 2, nothing written.
  EXPECT_NE(Run("fuse " + scene.string() + " --depth-dir depths --reproj-px -1 -o " +
                (dir_ / "x.ply").string()),
            0);
  EXPECT_NE(Log().find("--reproj-px"), std::string::npos) << Log();
  EXPECT_FALSE(fs::exists(dir_ / "x.ply"));
  EXPECT_NE(Run("evaluate --cloud " + fused.string()), 0);
  EXPECT_NE(Log().find("--gt-cloud"), std::string::npos) << Log();

  // Nothing to score is said, never printed as a perfect 0: clouds 1 km apart under a 5 cm
  // cap...
  PointCloud moved = ReadPly((scene / "gt_points.ply").string());
  for (auto& p : moved.points) p.x() += 1000;
  WritePly((dir_ / "moved.ply").string(), moved);
  ASSERT_EQ(
      Run("evaluate --cloud " + fused.string() + " --gt-cloud " + (dir_ / "moved.ply").string() +
          " --cap 0.05 --thresholds 0.01 --json " + json.string()),
      0)
      << Log();
  EXPECT_NE(Log().find("n/a (no distance under the cap)"), std::string::npos) << Log();
  EXPECT_NE(Log().find("the clouds do not overlap"), std::string::npos) << Log();
  {
    std::ifstream again(json);
    const nlohmann::json k = nlohmann::json::parse(again);
    EXPECT_TRUE(k.at("cloud").at("accuracy").is_null()) << k.dump(2);
    EXPECT_TRUE(k.at("cloud").at("overall").is_null()) << k.dump(2);
  }
  // ... and predictions that are all zero.
  const fs::path zeros = dir_ / "zeros";
  fs::create_directories(zeros);
  for (const auto& e : fs::directory_iterator(scene / "depths")) {
    if (e.path().extension() != ".pfm") continue;
    const cv::Mat d = ReadPfm(e.path().string());
    WritePfm((zeros / e.path().filename()).string(), cv::Mat::zeros(d.size(), CV_32FC1));
  }
  EXPECT_NE(Run("evaluate --depth-dir " + zeros.string() + " --gt-depth-dir " +
                (scene / "depths").string()),
            0);
  EXPECT_NE(Log().find("no pixel has both a valid prediction and valid ground truth"),
            std::string::npos)
      << Log();
}

}  // namespace
}  // namespace adaptive_mvs
