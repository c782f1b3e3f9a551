#include "adaptive_mvs/data/middlebury_dataset.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/geometry/pose.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

// One par-file line for a camera on a ring of radius 0.6 around the origin.
std::string ParLine(const std::string& name, double angle) {
  const Eigen::Vector3d eye(0.6 * std::cos(angle), 0.6 * std::sin(angle), 0.2);
  const Eigen::Isometry3d T_world_cam =
      LookAt(eye, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ());
  const Eigen::Matrix3d R = T_world_cam.linear().transpose();
  const Eigen::Vector3d t = -R * eye;
  std::ostringstream s;
  s << std::setprecision(17) << name << " 80 0 31.5 0 80 23.5 0 0 1";
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) s << " " << R(r, c);
  }
  s << " " << t.x() << " " << t.y() << " " << t.z();
  return s.str();
}

class MiddleburyTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = adaptive_mvs::test::MakeScratchDir("amvs_middlebury_test"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string WriteSet(int n, const std::string& extra_line = "") {
    std::ostringstream par;
    par << n << "\n";
    for (int i = 0; i < n; ++i) {
      const std::string name = "ring" + std::to_string(i) + ".png";
      cv::imwrite(dir_ + "/" + name, cv::Mat(48, 64, CV_8UC3, cv::Scalar(i, 50, 90)));
      par << ParLine(name, 2 * M_PI * i / n) << "\n";
    }
    par << extra_line;
    const std::string path = dir_ + "/ring_par.txt";
    std::ofstream(path) << par.str();
    return path;
  }
  void ExpectError(const std::string& text, const std::string& what) {
    const std::string path = dir_ + "/bad_par.txt";
    std::ofstream(path) << text;
    try {
      ReadMiddleburyParFile(path);
      FAIL() << "no error for: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  }
  std::string dir_;
};

TEST_F(MiddleburyTest, ParsesRingAndChoosesAdjacentViews) {
  const std::string par = WriteSet(12);
  const auto views = ReadMiddleburyParFile(par);
  ASSERT_EQ(views.size(), 12u);
  EXPECT_EQ(views[3].name, "ring3.png");
  EXPECT_NEAR(views[0].T_world_cam.translation().x(), 0.6, 1e-9);
  EXPECT_DOUBLE_EQ(views[0].K(0, 2), 31.5);

  DatasetConfig config;
  config.num_sources = 2;
  const auto ds = OpenDataset("auto", dir_, config);
  EXPECT_EQ(ds->format(), "middlebury");
  EXPECT_EQ(ds->scenes(), std::vector<std::string>{"ring"});
  ASSERT_EQ(ds->size(), 12u);
  const MultiViewSample s = ds->Load(0);
  ASSERT_EQ(s.num_sources(), 2);
  // 30 degrees apart on the ring: the two neighbours 1 and 11.
  std::set<int> ids = {s.views[1].id, s.views[2].id};
  EXPECT_EQ(ids, (std::set<int>{1, 11}));
  // The axes meet at the origin, at depth sqrt(0.6^2 + 0.2^2) from every camera.
  auto* mb = dynamic_cast<MiddleburyDataset*>(ds.get());
  ASSERT_NE(mb, nullptr);
  EXPECT_LT(mb->convergence_point().norm(), 1e-6);
  const double d = std::sqrt(0.4);
  EXPECT_NEAR(s.depth_min, d * 0.5, 1e-6);
  EXPECT_NEAR(s.depth_max, d * 1.5, 1e-6);
  EXPECT_FALSE(s.has_depth_gt());
  EXPECT_EQ(s.views[1].image.size(), cv::Size(64, 48));

  config.middlebury.has_bounding_box = true;
  config.middlebury.bbox_min = Eigen::Vector3d(-0.05, -0.05, -0.05);
  config.middlebury.bbox_max = Eigen::Vector3d(0.05, 0.05, 0.05);
  config.depth_margin = 0;
  const MultiViewSample b = OpenDataset("middlebury", par, config)->Load(0);
  EXPECT_GT(b.depth_min, d - 0.1);
  EXPECT_LT(b.depth_min, d - 0.05);
  EXPECT_GT(b.depth_max, d + 0.05);
  EXPECT_LT(b.depth_max, d + 0.1);
}

TEST_F(MiddleburyTest, MissingImageIsSkippedOnce) {
  WriteSet(8);
  fs::remove(dir_ + "/ring2.png");
  DatasetConfig config;
  config.num_sources = 1;  // 45 degree steps: views 1 and 3 keep one neighbour each
  const auto ds = OpenDataset("middlebury", dir_, config);
  EXPECT_EQ(ds->size(), 7u);
  ASSERT_EQ(ds->skipped().size(), 1u);
  EXPECT_NE(ds->skipped()[0].find("ring2.png is missing"), std::string::npos);
}

TEST_F(MiddleburyTest, MalformedTruncatedAndMissingFiles) {
  const std::string good = ParLine("a.png", 0.3);
  ExpectError("", "empty");
  ExpectError("two\n" + good + "\n", "'two'");
  ExpectError("2\n" + good + "\n", "truncated: announces 2 images but has only 1");
  ExpectError("1\n" + good + "\n" + good + "\n", "announces 1 images but has 2");
  // A count beyond any size (found by fuzz_middlebury_par: the cast to size_t was undefined).
  ExpectError(std::string(60, '2') + "0\n" + good + "\n", "positive whole number");
  ExpectError("1\n" + good.substr(0, good.rfind(' ')) + "\n", "line 2: expected 22 fields");
  std::string bad_num = good;
  bad_num.replace(bad_num.find(" 80 "), 4, " 8O ");
  ExpectError("1\n" + bad_num + "\n", "k11 on line 2");
  ExpectError("1\na.png 80 0 31.5 0 80 23.5 0 0 1 2 0 0 0 1 0 0 0 1 0 0 0\n",
              "line 2 (a.png): rotation part is not orthonormal");
  const std::string missing = dir_ + "/none_par.txt";
  try {
    ReadMiddleburyParFile(missing);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos);
  }
  EXPECT_THROW(MiddleburyDataset(dir_ + "/nothing_here"), InputError);
}

// ../shared/data/middlebury-templeSR, when present.
TEST(MiddleburyTempleTest, SixteenViewsAndADepthRangeAroundTheTemple) {
  const char* env = std::getenv("AMVS_SHARED_DATA");
  const std::string dir = env ? std::string(env) + "/middlebury-templeSR" : "";
  if (dir.empty() || !fs::is_directory(dir)) {
    GTEST_SKIP() << "Middlebury templeSR not found (AMVS_SHARED_DATA=" << (env ? env : "<unset>")
                 << "); skipping the real-data checks";
  }
  // Tight bounding box from the set's README.txt.
  const Eigen::Vector3d lo(-0.073568, 0.021728, -0.012445), hi(0.028855, 0.181892, 0.062736);
  DatasetConfig config;
  config.num_sources = 4;
  const auto ds = OpenDataset("auto", dir, config);
  ASSERT_EQ(ds->size(), 16u);
  EXPECT_TRUE(ds->skipped().empty());
  config.middlebury.has_bounding_box = true;
  config.middlebury.bbox_min = lo;
  config.middlebury.bbox_max = hi;
  const auto boxed = OpenDataset("middlebury", dir, config);
  ASSERT_EQ(boxed->size(), 16u);
  for (size_t i = 0; i < ds->size(); i += 5) {
    const MultiViewSample s = ds->Load(i);
    const MultiViewSample b = boxed->Load(i);
    ASSERT_EQ(s.num_sources(), 4);
    EXPECT_EQ(s.reference().image.size(), cv::Size(640, 480));
    const Eigen::Isometry3d T_cam_world = s.reference().T_world_cam.inverse();
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d corner((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(),
                                   (c & 4) ? hi.z() : lo.z());
      const double z = (T_cam_world * corner).z();
      EXPECT_GT(z, s.depth_min) << s.name;
      EXPECT_LT(z, s.depth_max) << s.name;
      EXPECT_GT(z, b.depth_min) << b.name;
      EXPECT_LT(z, b.depth_max) << b.name;
    }
    EXPECT_LT(b.depth_max - b.depth_min, 0.5 * (s.depth_max - s.depth_min));
    // The box projects into the image: the cameras look at the temple.
    const Eigen::Vector2d uv = s.reference().camera.Project(T_cam_world * (0.5 * (lo + hi)));
    EXPECT_TRUE(s.reference().camera.Contains(uv.x(), uv.y())) << uv.transpose();
    for (int k = 1; k <= 4; ++k) {
      EXPECT_GT(Baseline(s.views[0].T_world_cam, s.views[k].T_world_cam), 0.01) << s.name;
    }
  }
}

}  // namespace
}  // namespace adaptive_mvs
