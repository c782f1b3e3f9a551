#include "adaptive_mvs/data/mvsnet_dataset.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/data/mvsnet_io.h"
#include "adaptive_mvs/data/pfm.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

std::string Fmt(const char* f, int v) {
  char b[64];
  std::snprintf(b, sizeof(b), f, v);
  return b;
}

cv::Mat TestImage(int w, int h, int seed) {
  cv::Mat img(h, w, CV_8UC3);
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      img.at<cv::Vec3b>(r, c) = cv::Vec3b((r * 3 + seed) % 256, (c * 5) % 256, 200);
    }
  }
  return img;
}

// World-to-camera of a camera at x = 10 * view looking along +z.
MvsnetCam TestCam(int view, double fx = 50, double cx = 31.5, double cy = 23.5) {
  MvsnetCam cam;
  cam.T_cam_world(0, 3) = -10.0 * view;
  cam.K << fx, 0, cx, 0, fx, cy, 0, 0, 1;
  cam.depth_min = 400;
  cam.depth_interval = 2.5;
  cam.depth_num = 64;
  return cam;
}

std::vector<PairEntry> FullPairs(int n) {
  std::vector<PairEntry> pairs(n);
  for (int i = 0; i < n; ++i) {
    pairs[i].ref = i;
    for (int j = 0; j < n; ++j) {
      if (j != i) pairs[i].sources.emplace_back(j, 100.0 - std::abs(i - j));
    }
    std::stable_sort(pairs[i].sources.begin(), pairs[i].sources.end(),
                     [](const auto& a, const auto& b) { return a.second > b.second; });
  }
  return pairs;
}

class MvsnetDatasetTest : public ::testing::Test {
 protected:
  void SetUp() override { root_ = adaptive_mvs::test::MakeScratchDir("amvs_mvsnet_dataset_test"); }
  void TearDown() override { fs::remove_all(root_); }

  // DTU-test layout scene (what the renderer writes), with GT depth.
  std::string WriteScene(const std::string& name, int views) {
    const fs::path d = fs::path(root_) / name;
    fs::create_directories(d / "images");
    fs::create_directories(d / "cams");
    fs::create_directories(d / "depths");
    for (int v = 0; v < views; ++v) {
      cv::imwrite((d / "images" / Fmt("%08d.jpg", v)).string(), TestImage(64, 48, v));
      WriteMvsnetCam((d / "cams" / Fmt("%08d_cam.txt", v)).string(), TestCam(v));
      cv::Mat depth(48, 64, CV_32FC1, cv::Scalar(450.f + v));
      depth(cv::Rect(0, 0, 16, 48)) = 0;  // a quarter invalid
      WritePfm((d / "depths" / Fmt("%08d.pfm", v)).string(), depth);
    }
    WritePairFile((d / "pair.txt").string(), FullPairs(views));
    return d.string();
  }

  std::string root_;
};

// OpenCV decodes a truncated JPEG with a warning and asserts on a huge header: both are named.
TEST(ReadRgbImageTest, TruncatedJpegAndImpossibleHeaderAreNamed) {
  const fs::path dir = test::MakeScratchDir("amvs_read_rgb");
  cv::Mat img(48, 64, CV_8UC3);
  cv::randu(img, 0, 255);
  const std::string jpg = (dir / "view.jpg").string();
  ASSERT_TRUE(cv::imwrite(jpg, img));
  EXPECT_EQ(ReadRgbImage(jpg).cols, 64);
  fs::resize_file(jpg, fs::file_size(jpg) / 2);
  try {
    ReadRgbImage(jpg);
    FAIL() << "truncated JPEG accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated JPEG"), std::string::npos) << e.what();
  }
  // A BMP header claiming 100000 x 100000 pixels and no pixel data.
  std::string bmp(54, '\0');
  auto put32 = [&](size_t at, uint32_t v) {
    for (int i = 0; i < 4; ++i) bmp[at + i] = static_cast<char>((v >> (8 * i)) & 0xFF);
  };
  bmp[0] = 'B';
  bmp[1] = 'M';
  put32(2, 54);
  put32(10, 54);  // pixel data offset
  put32(14, 40);  // BITMAPINFOHEADER
  put32(18, 100000);
  put32(22, 100000);
  bmp[26] = 1;   // planes
  bmp[28] = 24;  // bits per pixel
  const std::string huge = (dir / "huge.bmp").string();
  std::ofstream(huge, std::ios::binary) << bmp;
  EXPECT_THROW(ReadRgbImage(huge), InputError);
  fs::remove_all(dir);
}

// Images resized after their cams were written: K would be wrong without a word. 2x, 1.5x,
// 1.25x larger and 0.8x smaller are refused; the cams' own size loads.
TEST_F(MvsnetDatasetTest, ImagesAtAnotherSizeThanTheirCamsAreRefused) {
  for (const double scale : {2.0, 1.5, 1.25, 0.8, 1.0}) {
    SCOPED_TRACE("images at " + std::to_string(scale) + " x the cams' 64x48");
    const std::string scene =
        WriteScene("resized_" + std::to_string(static_cast<int>(scale * 100)), 3);
    const int w = static_cast<int>(std::lround(64 * scale)),
              h = static_cast<int>(std::lround(48 * scale));
    for (int v = 0; v < 3; ++v) {
      cv::imwrite((fs::path(scene) / "images" / Fmt("%08d.jpg", v)).string(), TestImage(w, h, v));
    }
    DatasetConfig config;
    config.num_sources = 2;
    const auto ds = OpenDataset("dtu-test", scene, config);
    if (scale == 1.0) {
      EXPECT_NO_THROW(ds->Load(0));
      continue;
    }
    try {
      ds->Load(0);
      ADD_FAILURE() << "images used with the 64x48 K";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("were the images resized?"), std::string::npos)
          << e.what();
    }
  }
}

TEST_F(MvsnetDatasetTest, DtuTestLayoutWithSeveralScenesAndGtDepth) {
  WriteScene("scan1", 5);
  WriteScene("my_rendered_room", 4);
  DatasetConfig config;
  config.num_sources = 3;
  const auto ds = OpenDataset("auto", root_, config);
  EXPECT_EQ(ds->format(), "dtu-test");
  EXPECT_NE(ds->detection().find("dtu-test"), std::string::npos) << ds->detection();
  EXPECT_EQ(ds->size(), 9u);
  EXPECT_TRUE(ds->skipped().empty());
  ASSERT_EQ(ds->scenes().size(), 2u);
  const MultiViewSample s = ds->Load(1);
  EXPECT_EQ(s.scene, "my_rendered_room");  // scenes sort by name
  EXPECT_EQ(s.name, ds->SampleName(1));
  ASSERT_EQ(s.num_sources(), 3);
  EXPECT_EQ(s.views[0].id, 1);
  EXPECT_EQ(s.views[0].image.type(), CV_32FC3);
  EXPECT_EQ(s.views[0].image.cols, 64);
  // RGB order: the file's red channel (third in OpenCV's BGR) is the constant 200.
  EXPECT_NEAR(s.views[0].image.at<cv::Vec3f>(10, 10)[0], 200 / 255.0, 0.03);
  EXPECT_NEAR(s.views[0].image.at<cv::Vec3f>(10, 10)[2], 31 / 255.0, 0.03);
  EXPECT_DOUBLE_EQ(s.views[0].camera.fx(), 50);
  EXPECT_DOUBLE_EQ(s.views[0].camera.cx(), 31.5);
  // extrinsic is world-to-camera: the camera centre is at x = 10 * view.
  EXPECT_NEAR(s.views[0].T_world_cam.translation().x(), 10.0, 1e-9);
  ASSERT_EQ(s.depth_hypotheses.size(), 64u);  // the cam file's DEPTH_NUM
  EXPECT_DOUBLE_EQ(s.depth_min, 400);
  EXPECT_DOUBLE_EQ(s.depth_hypotheses[1], 402.5);
  ASSERT_TRUE(s.has_depth_gt());
  EXPECT_EQ(s.depth_gt.size(), cv::Size(64, 48));
  EXPECT_FLOAT_EQ(s.depth_gt.at<float>(5, 40), 451.f);
  EXPECT_EQ(s.mask_gt.at<uint8_t>(5, 40), 255);
  EXPECT_EQ(s.mask_gt.at<uint8_t>(5, 4), 0);
  EXPECT_EQ(cv::countNonZero(s.mask_gt), 48 * 48);
}

TEST_F(MvsnetDatasetTest, ConfigOverridesDepthSampling) {
  WriteScene("scan4", 3);
  DatasetConfig config;
  config.num_depths = 16;
  config.interval_scale = 2.0;
  config.load_depth_gt = false;
  MvsnetDataset ds(MvsnetLayout::kDtuTest, root_ + "/scan4", config);  // one scene folder
  ASSERT_EQ(ds.scenes(), std::vector<std::string>{"scan4"});
  const MultiViewSample s = ds.Load(0);
  ASSERT_EQ(s.depth_hypotheses.size(), 16u);
  EXPECT_DOUBLE_EQ(s.depth_hypotheses[1] - s.depth_hypotheses[0], 5.0);
  EXPECT_DOUBLE_EQ(s.depth_max, 400 + 15 * 5.0);
  EXPECT_FALSE(s.has_depth_gt());
  config.depth_min = 100;
  config.depth_max = 900;
  config.depth_sampling = DepthSampling::kUniformInverseDepth;
  const MultiViewSample r = MvsnetDataset(MvsnetLayout::kDtuTest, root_, config).Load(0);
  EXPECT_DOUBLE_EQ(r.depth_min, 100);
  EXPECT_DOUBLE_EQ(r.depth_max, 900);
  EXPECT_GT(r.depth_hypotheses[1] - r.depth_hypotheses[0],
            0);  // increasing, finer near the camera
  EXPECT_LT(r.depth_hypotheses[1] - r.depth_hypotheses[0],
            r.depth_hypotheses[15] - r.depth_hypotheses[14]);
}

TEST_F(MvsnetDatasetTest, SceneFilter) {
  WriteScene("scan1", 3);
  WriteScene("scan2", 3);
  DatasetConfig config;
  config.scenes = {"scan2"};
  const auto ds = OpenDataset("dtu-test", root_, config);
  EXPECT_EQ(ds->scenes(), std::vector<std::string>{"scan2"});
  config.scenes = {"scan9"};
  EXPECT_THROW(OpenDataset("dtu-test", root_, config), InputError);
}

TEST_F(MvsnetDatasetTest, BlendedMvsSkipsBadSamplesOnceWithClearReasons) {
  const fs::path pid = fs::path(root_) / "5a3ca9cb270f0e3f14d0eddb";
  fs::create_directories(pid / "blended_images");
  fs::create_directories(pid / "cams");
  fs::create_directories(pid / "rendered_depth_maps");
  const int n = 6;
  for (int v = 0; v < n; ++v) {
    const std::string img = (pid / "blended_images" / Fmt("%08d.jpg", v)).string();
    if (v == 2) {
      std::ofstream(img).flush();  // 0-byte image
    } else {
      cv::imwrite(img, TestImage(64, 48, v));
    }
    cv::imwrite((pid / "blended_images" / Fmt("%08d_masked.jpg", v)).string(), TestImage(8, 8, v));
    MvsnetCam cam = TestCam(v);
    if (v == 4) cam.depth_min = -1.0;
    WriteMvsnetCam((pid / "cams" / Fmt("%08d_cam.txt", v)).string(), cam);
    WritePfm((pid / "rendered_depth_maps" / Fmt("%08d.pfm", v)).string(),
             cv::Mat(48, 64, CV_32FC1, cv::Scalar(420.f)));
  }
  auto pairs = FullPairs(n);
  pairs[5].sources.resize(2);  // ref 5: two sources listed, one of them (2) empty
  pairs[5].sources = {{2, 9.0}, {3, 8.0}};
  WritePairFile((pid / "cams" / "pair.txt").string(), pairs);

  DatasetConfig config;
  config.num_sources = 2;
  const auto ds = OpenDataset("auto", root_, config);
  EXPECT_EQ(ds->format(), "blendedmvs");
  // Usable references: 0, 1, 3 (2 has an empty image, 4 has DEPTH_MIN <= 0, 5 too few sources).
  EXPECT_EQ(ds->size(), 3u);
  // Three references skipped, and the sources left out of kept samples said once.
  ASSERT_EQ(ds->skipped().size(), 4u);
  std::string all;
  for (const auto& l : ds->skipped()) all += l + "\n";
  EXPECT_NE(all.find("ref 2: reference image"), std::string::npos) << all;
  EXPECT_NE(all.find("empty (0 bytes)"), std::string::npos) << all;
  EXPECT_NE(all.find("ref 4: DEPTH_MIN -1"), std::string::npos) << all;
  EXPECT_NE(all.find("left out of samples that had enough others"), std::string::npos) << all;
  EXPECT_NE(all.find("ref 5: only 1 usable source view(s) of 2"), std::string::npos) << all;
  // Sources skip the empty image 2 and take the next ones from pair.txt.
  for (size_t i = 0; i < ds->size(); ++i) {
    const MultiViewSample s = ds->Load(i);
    ASSERT_EQ(s.num_sources(), 2);
    for (const auto& v : s.views) EXPECT_NE(v.id, 2);
    EXPECT_TRUE(s.has_depth_gt());
  }
  // A PID folder on its own also works.
  EXPECT_EQ(OpenDataset("blendedmvs", pid.string(), config)->size(), 3u);
}

TEST_F(MvsnetDatasetTest, DtuTrainingLayoutScalesIntrinsicsAndIteratesLights) {
  const fs::path r(root_);
  fs::create_directories(r / "Cameras" / "train");
  const int n = 4;
  for (int v = 0; v < n; ++v) {
    // K at the 1/4 depth-map resolution (16x12 for 64x48 images).
    WriteMvsnetCam((r / "Cameras" / "train" / Fmt("%08d_cam.txt", v)).string(),
                   TestCam(v, 12.5, 7.5, 5.5));
  }
  WritePairFile((r / "Cameras" / "pair.txt").string(), FullPairs(n));
  for (int scan : {1, 12}) {
    const fs::path img_dir = r / "Rectified" / ("scan" + std::to_string(scan) + "_train");
    const fs::path depth_dir = r / "Depths" / ("scan" + std::to_string(scan) + "_train");
    fs::create_directories(img_dir);
    fs::create_directories(depth_dir);
    for (int v = 0; v < n; ++v) {
      for (int light = 0; light < 7; ++light) {
        cv::imwrite(
            (img_dir / (Fmt("rect_%03d_", v + 1) + std::to_string(light) + "_r5000.png")).string(),
            TestImage(64, 48, v + light));
      }
      WritePfm((depth_dir / Fmt("depth_map_%04d.pfm", v)).string(),
               cv::Mat(12, 16, CV_32FC1, cv::Scalar(500.f)));
    }
  }
  DatasetConfig config;
  config.num_sources = 2;
  config.mvsnet.lights = {0, 3};
  const auto ds = OpenDataset("auto", root_, config);
  EXPECT_EQ(ds->format(), "dtu-train");
  EXPECT_EQ(ds->scenes(), (std::vector<std::string>{"scan1", "scan12"}));
  EXPECT_EQ(ds->size(), 2u * n * 2);
  EXPECT_EQ(ds->SampleName(1), "scan1/ref 0 light 3");
  const MultiViewSample s = ds->Load(1);
  EXPECT_NE(s.views[0].image_path.find("rect_001_3_r5000.png"), std::string::npos);
  EXPECT_DOUBLE_EQ(s.views[0].camera.fx(), 50);
  EXPECT_DOUBLE_EQ(s.views[0].camera.cx(), 30);
  EXPECT_DOUBLE_EQ(s.views[0].camera.cy(), 22);
  EXPECT_EQ(s.views[0].camera.width(), 64);
  ASSERT_TRUE(s.has_depth_gt());
  EXPECT_EQ(s.depth_gt.size(), cv::Size(16, 12));
  // The network's 1/4 feature map camera is the file's K again.
  EXPECT_DOUBLE_EQ(s.views[0].camera.ScaledForStride(4).cx(), 7.5);
}

TEST_F(MvsnetDatasetTest, LoadIsThreadSafe) {
  WriteScene("scan1", 6);
  const auto ds = OpenDataset("dtu-test", root_);
  auto load_all = [&] {
    double sum = 0;
    for (size_t i = 0; i < ds->size(); ++i) sum += cv::sum(ds->Load(i).views[1].image)[0];
    return sum;
  };
  auto a = std::async(std::launch::async, load_all);
  auto b = std::async(std::launch::async, load_all);
  EXPECT_DOUBLE_EQ(a.get(), b.get());
}

TEST_F(MvsnetDatasetTest, BrokenFilesGiveErrorsNamingThem) {
  const std::string scene = WriteScene("scan1", 3);
  std::ofstream(scene + "/pair.txt") << "1\n0\n2 1 1.0\n";
  try {
    OpenDataset("dtu-test", root_);
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(scene + "/pair.txt"), std::string::npos) << msg;
    EXPECT_NE(msg.find("neighbour count 2"), std::string::npos) << msg;
  }
  WritePairFile(scene + "/pair.txt", FullPairs(3));
  std::ofstream(scene + "/cams/00000001_cam.txt") << "extrinsic\n1 0 0\n";
  DatasetConfig one;
  one.num_sources = 1;
  // Ref 1 is unusable; the others fall back to the remaining source.
  const auto ds1 = OpenDataset("dtu-test", root_, one);
  ASSERT_EQ(ds1->skipped().size(), 2u);
  EXPECT_NE(ds1->skipped()[0].find("ref 1: " + scene + "/cams/00000001_cam.txt"), std::string::npos)
      << ds1->skipped()[0];
  EXPECT_NE(ds1->skipped()[0].find("truncated"), std::string::npos) << ds1->skipped()[0];
  // The references that fell back are said too: their source 1 was left out.
  EXPECT_NE(ds1->skipped()[1].find("source view(s) named in pair.txt left out"), std::string::npos)
      << ds1->skipped()[1];
  EXPECT_NE(ds1->skipped()[1].find("source 1: "), std::string::npos) << ds1->skipped()[1];
  EXPECT_EQ(ds1->size(), 2u);
  EXPECT_EQ(ds1->Load(0).views[1].id, 2);
  // With 2 sources nothing is usable: the error says why.
  try {
    OpenDataset("dtu-test", root_);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no usable sample"), std::string::npos) << e.what();
  }
  // Unreadable image at load time.
  std::ofstream(scene + "/images/00000000.jpg") << "not a jpeg";
  try {
    ds1->Load(0);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("00000000.jpg"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ds1->Load(ds1->size()), std::out_of_range);
}

TEST_F(MvsnetDatasetTest, DetectionFailureListsWhatEachFormatNeeds) {
  fs::create_directories(root_ + "/empty_dir");
  try {
    OpenDataset("auto", root_ + "/empty_dir");
    FAIL() << "no error";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    for (const auto& f : DatasetFormats()) EXPECT_NE(msg.find(f + ":"), std::string::npos) << msg;
    EXPECT_NE(msg.find("pair.txt"), std::string::npos) << msg;
  }
  EXPECT_THROW(OpenDataset("kitti", root_), InputError);
  EXPECT_THROW(OpenDataset("dtu-test", root_ + "/missing"), InputError);
  EXPECT_THROW(OpenDataset("dtu-test", root_ + "/empty_dir"), InputError);
  DatasetConfig bad;
  bad.num_sources = 0;
  EXPECT_THROW(OpenDataset("dtu-test", root_, bad), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
