#include "adaptive_mvs/data/colmap_dataset.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

// Camera x positions (all at z = 0 looking along +z); points on a bumpy wall at z ~ 5.
const std::vector<double> kCameraX = {0.0, 0.1, 0.45, 1.0, 2.0};

class ColmapTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ws_ = adaptive_mvs::test::MakeScratchDir("amvs_colmap_test");
    model_ = ws_ + "/sparse";
    fs::create_directories(model_);
    fs::create_directories(ws_ + "/images");
    WriteModel();
  }
  void TearDown() override { fs::remove_all(ws_); }

  // Undistorted workspace: images/, sparse/{cameras,images,points3D}.txt.
  void WriteModel() {
    std::ofstream(model_ + "/cameras.txt") << "# Camera list with one line of data per camera:\n"
                                           << "1 PINHOLE 64 48 50 50 32 24\n";
    std::vector<Eigen::Vector3d> points;
    for (int y = -4; y <= 4; ++y) {
      for (int x = -4; x <= 8; ++x) {
        points.emplace_back(0.3 * x, 0.3 * y, 5.0 + 0.05 * ((x + y) % 3));
      }
    }
    std::ostringstream images, pts;
    images << "# Image list with two lines of data per image:\n";
    std::vector<std::vector<std::pair<int, int>>> tracks(points.size());
    for (size_t i = 0; i < kCameraX.size(); ++i) {
      const int id = static_cast<int>(i) + 1;
      // World-to-camera: identity rotation, t = -C.
      images << id << " 1 0 0 0 " << -kCameraX[i] << " 0 0 1 img " << id << ".png\n";
      int idx = 0;
      for (size_t p = 0; p < points.size(); ++p) {
        const Eigen::Vector3d q = points[p] - Eigen::Vector3d(kCameraX[i], 0, 0);
        const double u = 50 * q.x() / q.z() + 32, v = 50 * q.y() / q.z() + 24;
        if (u < 0 || u > 64 || v < 0 || v > 48) continue;
        images << u << " " << v << " " << p + 100 << " ";
        tracks[p].emplace_back(id, idx++);
      }
      images << "10 10 -1\n";
      cv::imwrite(ws_ + "/images/img " + std::to_string(id) + ".png",
                  cv::Mat(48, 64, CV_8UC3, cv::Scalar(10 * id, 40, 80)));
    }
    for (size_t p = 0; p < points.size(); ++p) {
      pts << p + 100 << " " << points[p].x() << " " << points[p].y() << " " << points[p].z()
          << " 128 128 128 0.5";
      for (const auto& [img, idx] : tracks[p]) pts << " " << img << " " << idx;
      pts << "\n";
    }
    std::ofstream(model_ + "/images.txt") << images.str();
    std::ofstream(model_ + "/points3D.txt") << "# 3D point list\n" << pts.str();
  }

  static void ExpectError(const std::function<void()>& f, const std::string& path,
                          const std::string& what) {
    try {
      f();
      FAIL() << "no error for " << path;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  }
  std::string ws_, model_;
};

// Points behind the camera (an inverted pose, or points of another model) are named as such,
// not reported as too few points.
TEST_F(ColmapTest, PointsBehindTheCameraAreNamed) {
  std::ifstream in(model_ + "/points3D.txt");
  std::ostringstream flipped;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') {
      flipped << line << "\n";
      continue;
    }
    std::istringstream f(line);
    long id;
    double x, y, z;
    f >> id >> x >> y >> z;
    std::string rest;
    std::getline(f, rest);
    flipped << id << " " << x << " " << y << " " << -z << rest << "\n";
  }
  in.close();
  std::ofstream(model_ + "/points3D.txt") << flipped.str();
  DatasetConfig config;
  config.num_sources = 2;
  std::string said;
  try {
    const auto ds = OpenDataset("colmap", ws_, config);
    for (const auto& s : ds->skipped()) said += s + "\n";
  } catch (const InputError& e) {
    said = e.what();
  }
  EXPECT_NE(said.find("lie behind the camera"), std::string::npos) << said;
  EXPECT_EQ(said.find("only"), std::string::npos) << said;
}

TEST_F(ColmapTest, LoadsWorkspaceAndChoosesNeighboursFromSharedPoints) {
  DatasetConfig config;
  config.num_sources = 2;
  const auto ds = OpenDataset("auto", ws_, config);
  EXPECT_EQ(ds->format(), "colmap");
  EXPECT_EQ(ds->size(), 5u);
  auto* colmap = dynamic_cast<ColmapDataset*>(ds.get());
  ASSERT_NE(colmap, nullptr);
  EXPECT_EQ(fs::path(colmap->images_dir()).filename(), "images");
  const MultiViewSample s = ds->Load(0);
  EXPECT_EQ(s.views[0].id, 1);
  // 0.45 m at 5 m is ~5 degrees, the prior's favourite; 1 m (11 degrees) is next, because the
  // prior falls off slowly above 5 degrees and fast below (0.1 m: 1.1 degrees).
  EXPECT_EQ(s.views[1].id, 3);
  EXPECT_EQ(s.views[2].id, 4);
  // COLMAP's principal point 32 (pixel corners at integers) is 31.5 here.
  EXPECT_DOUBLE_EQ(s.views[0].camera.cx(), 31.5);
  EXPECT_DOUBLE_EQ(s.views[0].camera.fx(), 50);
  EXPECT_NEAR(s.views[2].T_world_cam.translation().x(), 1.0, 1e-12);
  EXPECT_LT(s.depth_min, 5.0);
  EXPECT_GT(s.depth_max, 5.1);
  EXPECT_GT(s.depth_min, 4.0);
  EXPECT_LT(s.depth_max, 6.0);
  EXPECT_NE(s.views[0].image_path.find("img 1.png"), std::string::npos);
  EXPECT_EQ(s.views[0].image.size(), cv::Size(64, 48));
  // Pointing at the model folder works too.
  EXPECT_EQ(OpenDataset("colmap", model_, config)->size(), 5u);
}

TEST_F(ColmapTest, ParsersReadCommentsEmptyPointLinesAndSimplePinhole) {
  std::ofstream(model_ + "/cameras.txt") << "# c\n\n7 SIMPLE_PINHOLE 100 80 60 50 40\n";
  const auto cams = ReadColmapCameras(model_ + "/cameras.txt");
  ASSERT_EQ(cams.size(), 1u);
  EXPECT_DOUBLE_EQ(cams.at(7).camera.fy(), 60);
  EXPECT_DOUBLE_EQ(cams.at(7).camera.cy(), 39.5);
  std::ofstream(model_ + "/images.txt") << "# i\n1 1 0 0 0 0 0 0 7 a.png\n\n"
                                        << "2 1 0 0 0 1 0 0 7 b.png\n1 2 5 3 4 -1\n";
  const auto imgs = ReadColmapImages(model_ + "/images.txt");
  ASSERT_EQ(imgs.size(), 2u);
  EXPECT_TRUE(imgs[0].point3d_ids.empty());
  EXPECT_EQ(imgs[1].point3d_ids, std::vector<long>{5});
  EXPECT_NEAR(imgs[1].T_world_cam.translation().x(), -1, 1e-12);
  // Fields separated by a carriage return (a file edited on another system): found by
  // fuzz_colmap_text, where locating NAME read past the end of the line.
  std::ofstream(model_ + "/images.txt") << "3 1 0 0 0\r0.1 0 0 7 c d.png\n\n";
  const auto cr = ReadColmapImages(model_ + "/images.txt");
  ASSERT_EQ(cr.size(), 1u);
  EXPECT_EQ(cr[0].name, "c d.png");
}

TEST_F(ColmapTest, MalformedTruncatedAndMissingFiles) {
  const std::string cams = model_ + "/cameras.txt";
  std::ofstream(cams) << "1 OPENCV 64 48 50 50 32 24 0.1 0 0 0\n";
  ExpectError([&] { ReadColmapCameras(cams); }, cams, "colmap image_undistorter");
  std::ofstream(cams) << "1 PINHOLE 64 48 50 50 32\n";
  ExpectError([&] { ReadColmapCameras(cams); }, cams, "line 1: a PINHOLE camera has 4 parameters");
  std::ofstream(cams) << "1 PINHOLE 64 x 50 50 32 24\n";
  ExpectError([&] { ReadColmapCameras(cams); }, cams, "HEIGHT on line 1");
  std::ofstream(cams) << "# nothing\n";
  ExpectError([&] { ReadColmapCameras(cams); }, cams, "no camera");

  const std::string imgs = model_ + "/images.txt";
  std::ofstream(imgs) << "1 1 0 0 0 0 0 0 1\n";
  ExpectError([&] { ReadColmapImages(imgs); }, imgs, "line 1: expected IMAGE_ID");
  std::ofstream(imgs) << "1 2 0 0 0 0 0 0 1 a.png\n\n";
  ExpectError([&] { ReadColmapImages(imgs); }, imgs, "quaternion");
  std::ofstream(imgs) << "1 1 0 0 0 0 0 0 1 a.png\n1 2 3 4\n";
  ExpectError([&] { ReadColmapImages(imgs); }, imgs, "line 2: POINTS2D");
  std::ofstream(imgs) << "1 1 0 0 0 0 0 0 1 a.png\n\n1 1 0 0 0 0 0 0 1 b.png\n\n";
  ExpectError([&] { ReadColmapImages(imgs); }, imgs, "duplicate IMAGE_ID");

  const std::string pts = model_ + "/points3D.txt";
  std::ofstream(pts) << "1 0 0 1 2 3 4 0.5 1\n";
  ExpectError([&] { ReadColmapPoints3D(pts); }, pts, "line 1: expected POINT3D_ID");
  std::ofstream(pts) << "1 0 zero 1 2 3 4 0.5\n";
  ExpectError([&] { ReadColmapPoints3D(pts); }, pts, "Y on line 1");
  fs::remove(pts);
  ExpectError([&] { ReadColmapPoints3D(pts); }, pts, "cannot open");
  ExpectError([&] { ColmapDataset d(ws_); }, pts, "missing");
}

TEST_F(ColmapTest, BinaryModelAndUnknownCameraAreExplained) {
  std::ofstream(model_ + "/images.txt") << "1 1 0 0 0 0 0 0 9 img 1.png\n\n";
  ExpectError([&] { ColmapDataset d(ws_); }, model_ + "/images.txt", "CAMERA_ID 9");
  fs::remove_all(model_);
  fs::create_directories(ws_ + "/sparse/0");
  std::ofstream(ws_ + "/sparse/0/cameras.bin") << "x";
  ExpectError([&] { OpenDataset("auto", ws_); }, ws_ + "/sparse/0", "colmap model_converter");
}

}  // namespace
}  // namespace adaptive_mvs
