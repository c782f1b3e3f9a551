#include "adaptive_mvs/fusion/depth_fusion.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/eval/point_cloud_metrics.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;
using test::ViewName;

// Exact surface samples (4 rays per pixel) of every view, for distance checks.
std::vector<Eigen::Vector3f> SurfaceSamples(const SyntheticSequence& seq) {
  const SceneRenderer renderer(seq.scene);
  std::vector<Eigen::Vector3f> pts;
  for (const auto& T : seq.T_world_cam) {
    for (double y = -0.25; y < seq.camera.height(); y += 0.5) {
      for (double x = -0.25; x < seq.camera.width(); x += 0.5) {
        const auto hit =
            renderer.Intersect(T.translation(), T.linear() * seq.camera.Backproject(x, y, 1));
        if (hit) pts.push_back(hit->point.cast<float>());
      }
    }
  }
  return pts;
}

class DepthFusionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::TestScratchDir("fusion");
    seq_ = test::RenderSmallScan();
    SyntheticExportOptions options;
    options.num_depths = 16;
    scene_ = ExportMvsnet(seq_, dir_.string(), options).directory;
  }
  void TearDown() override { fs::remove_all(dir_); }

  static size_t IndexOf(const MvsnetDepthFusion& f, int id) {
    for (size_t i = 0; i < f.pairs().size(); ++i) {
      if (f.pairs()[i].ref == id) return i;
    }
    return f.pairs().size();
  }

  fs::path dir_;
  SyntheticSequence seq_;
  std::string scene_;
};

TEST_F(DepthFusionTest, ExactDepthsFuseOntoTheTrueSurface) {
  MvsnetFusionLayout layout;
  layout.scene_dir = scene_;
  layout.depth_dir = "depths";
  DepthFusionConfig config;
  config.consistency.min_consistent_views = 2;
  config.max_neighbours = 7;
  config.cache_views = 4;  // raised to 8 internally; must still work
  MvsnetDepthFusion fusion(layout, config);
  EXPECT_FALSE(fusion.has_confidence());
  PointCloud cloud;
  const DepthFusionSummary s = fusion.FuseAll(&cloud);
  ASSERT_EQ(s.views.size(), 8u);
  ASSERT_GT(cloud.size(), 8u * 160 * 128 / 10) << "too few points survived";
  EXPECT_EQ(cloud.colors.size(), cloud.size());
  EXPECT_EQ(cloud.num_views.size(), cloud.size());
  EXPECT_GE(*std::min_element(cloud.num_views.begin(), cloud.num_views.end()), 2);
  EXPECT_EQ(s.kept_pixels, static_cast<long long>(cloud.size()));
  EXPECT_EQ(s.image_width, 160);

  const std::vector<float> d = NearestDistances(SurfaceSamples(seq_), cloud.points);
  std::vector<float> sorted = d;
  std::sort(sorted.begin(), sorted.end());
  const float median_depth = 0.5f * static_cast<float>(seq_.depth_min + seq_.depth_max);
  // Half a pixel footprint is the sampling gap of the reference surface itself.
  const float footprint = median_depth / static_cast<float>(seq_.camera.fx());
  EXPECT_LT(sorted[sorted.size() / 2], 0.5f * footprint);
  EXPECT_LT(sorted[sorted.size() * 99 / 100], 0.01f * median_depth);
}

TEST_F(DepthFusionTest, CorruptedDepthInOneViewIsDropped) {
  const int bad = 3;
  const std::string path = (fs::path(scene_) / "depths" / (ViewName(bad) + ".pfm")).string();
  cv::Mat depth = ReadPfm(path);
  const cv::Rect region(40, 30, 80, 60);
  cv::Mat roi = depth(region);
  // 10 % nearer: far beyond the 1 % test, and in free space (the view sees through it), so no
  // other view can see a surface there. (Deeper can land on a surface behind the object.)
  roi *= 0.9;
  WritePfm(path, depth);

  MvsnetFusionLayout layout;
  layout.scene_dir = scene_;
  layout.depth_dir = "depths";
  DepthFusionConfig config;
  config.consistency.min_consistent_views = 1;
  config.max_neighbours = 7;
  MvsnetDepthFusion fusion(layout, config);
  ConsistencyResult result;
  const ViewFusionStats stats = fusion.FuseReference(IndexOf(fusion, bad), nullptr, &result);
  EXPECT_GT(stats.kept_pixels, 0);
  long long valid_in_region = 0, kept_in_region = 0;
  for (int r = region.y; r < region.y + region.height; ++r) {
    for (int c = region.x; c < region.x + region.width; ++c) {
      valid_in_region += depth.at<float>(r, c) > 0;
      kept_in_region += result.fused_depth.at<float>(r, c) > 0;
    }
  }
  ASSERT_GT(valid_in_region, 500);
  // A few survive where a 1-pixel reprojection tolerance reaches across a depth edge to a
  // closer surface; nearly all corrupted pixels must go.
  EXPECT_LT(kept_in_region, valid_in_region / 50)
      << kept_in_region << " of " << valid_in_region << " corrupted pixels survived";

  // The same view uncorrupted keeps most of that region.
  roi /= 0.9;
  WritePfm(path, depth);
  MvsnetDepthFusion clean(layout, config);
  ConsistencyResult clean_result;
  clean.FuseReference(IndexOf(clean, bad), nullptr, &clean_result);
  const int kept_clean = cv::countNonZero(clean_result.fused_depth(region) > 0);
  EXPECT_GT(kept_clean, valid_in_region / 2);
  std::cout << "corrupted region: " << valid_in_region << " valid pixels, " << kept_in_region
            << " kept corrupted, " << kept_clean << " kept clean\n";
}

// Absurd depth values (3e38, as a broken depth file gives) in every view agree with each
// other, but are no depth: they are never fused into points (which would break the metrics).
TEST_F(DepthFusionTest, AbsurdDepthValuesAreNeverFused) {
  MvsnetFusionLayout layout;
  layout.scene_dir = scene_;
  layout.depth_dir = "depths";
  std::vector<std::pair<std::string, cv::Mat>> originals;
  for (const auto& e : fs::directory_iterator(fs::path(scene_) / "depths")) {
    if (e.path().extension() != ".pfm") continue;
    cv::Mat depth = ReadPfm(e.path().string());
    originals.emplace_back(e.path().string(), depth.clone());
    depth(cv::Rect(0, 0, depth.cols, depth.rows / 2)).setTo(3e38f);
    WritePfm(e.path().string(), depth);
  }
  ASSERT_GE(originals.size(), 2u);
  DepthFusionConfig config;
  config.consistency.min_consistent_views = 1;
  config.max_neighbours = 7;
  MvsnetDepthFusion fusion(layout, config);
  PointCloud cloud;
  fusion.FuseAll(&cloud);
  for (const auto& [path, depth] : originals) WritePfm(path, depth);  // for the other tests
  EXPECT_GT(cloud.size(), 0u);                                        // the real half still fuses
  for (const auto& p : cloud.points) {
    ASSERT_LT(p.cwiseAbs().maxCoeff(), 1e6f) << p.transpose();
  }
}

// amvs infer's layout: depth and confidence at 1/4 of the image, cams at image resolution.
TEST_F(DepthFusionTest, QuarterResolutionDepthWithConfidence) {
  const fs::path scene(scene_);
  fs::create_directories(scene / "depth_est");
  fs::create_directories(scene / "confidence");
  for (int v = 0; v < 8; ++v) {
    const cv::Mat full = ReadPfm((scene / "depths" / (ViewName(v) + ".pfm")).string());
    cv::Mat quarter(full.rows / 4, full.cols / 4, CV_32FC1);
    for (int r = 0; r < quarter.rows; ++r) {
      for (int c = 0; c < quarter.cols; ++c) quarter.at<float>(r, c) = full.at<float>(4 * r, 4 * c);
    }
    cv::Mat conf(quarter.size(), CV_32FC1, cv::Scalar(0.9f));
    conf(cv::Rect(0, 0, quarter.cols / 2, quarter.rows)) = 0.5f;  // left half not confident
    WritePfm((scene / "depth_est" / (ViewName(v) + ".pfm")).string(), quarter);
    WritePfm((scene / "confidence" / (ViewName(v) + ".pfm")).string(), conf);
  }
  MvsnetFusionLayout layout;
  layout.scene_dir = scene_;  // defaults: depth_est/ and confidence/
  DepthFusionConfig config;
  config.consistency.min_consistent_views = 1;
  MvsnetDepthFusion fusion(layout, config);
  ASSERT_TRUE(fusion.has_confidence());
  PointCloud cloud;
  ConsistencyResult result;
  fusion.FuseReference(0, &cloud, &result);
  ASSERT_EQ(result.fused_depth.cols, 40);
  EXPECT_EQ(cv::countNonZero(result.fused_depth(cv::Rect(0, 0, 20, 32)) > 0), 0);
  EXPECT_GT(cv::countNonZero(result.fused_depth(cv::Rect(20, 0, 20, 32)) > 0), 50);
  const std::vector<float> d = NearestDistances(SurfaceSamples(seq_), cloud.points);
  std::vector<float> sorted = d;
  std::sort(sorted.begin(), sorted.end());
  const float median_depth = 0.5f * static_cast<float>(seq_.depth_min + seq_.depth_max);
  EXPECT_LT(sorted[sorted.size() * 95 / 100], 0.01f * median_depth)
      << "intrinsics not scaled to the depth map correctly";
  for (float c : cloud.confidence) EXPECT_FLOAT_EQ(c, 0.9f);
}

TEST_F(DepthFusionTest, BadInputsGiveClearErrors) {
  const fs::path scene(scene_);
  MvsnetFusionLayout layout;
  layout.scene_dir = scene_;
  layout.depth_dir = "depths";
  DepthFusionConfig config;
  config.consistency.min_consistent_views = 1;

  // min-views that can never be reached.
  DepthFusionConfig impossible = config;
  impossible.max_neighbours = 2;
  impossible.consistency.min_consistent_views = 3;
  EXPECT_THROW(MvsnetDepthFusion(layout, impossible), InputError);

  // Confidence of the wrong size.
  fs::create_directories(scene / "conf_bad");
  for (int v = 0; v < 8; ++v) {
    WritePfm((scene / "conf_bad" / (ViewName(v) + ".pfm")).string(),
             cv::Mat(10, 10, CV_32FC1, cv::Scalar(1.f)));
  }
  layout.confidence_dir = "conf_bad";
  try {
    MvsnetDepthFusion f(layout, config);
    f.FuseReference(0, nullptr);
    FAIL() << "no error for a confidence map of the wrong size";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("confidence map is 10x10"), std::string::npos) << e.what();
  }

  // A truncated PFM names the file.
  layout.confidence_dir = "none";
  const std::string depth0 = (scene / "depths" / (ViewName(0) + ".pfm")).string();
  { std::ofstream(depth0, std::ios::binary | std::ios::trunc) << "Pf\n160 128\n-1\n0123"; }
  try {
    MvsnetDepthFusion f(layout, config);
    f.FuseReference(0, nullptr);
    FAIL() << "no error for a truncated PFM";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(depth0), std::string::npos) << e.what();
  }

  // Missing folders.
  layout.depth_dir = "nope";
  EXPECT_THROW(MvsnetDepthFusion(layout, config), InputError);
  layout.depth_dir = "depths";
  layout.pair_file = "missing_pair.txt";
  EXPECT_THROW(MvsnetDepthFusion(layout, config), InputError);

  // No image and no --cam-scale.
  MvsnetFusionLayout no_images;
  no_images.scene_dir = scene_;
  no_images.depth_dir = "depths";
  no_images.images_dir = "no_such_images";
  try {
    MvsnetDepthFusion f(no_images, config);
    f.LoadView(1);
    FAIL() << "no error without images";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--cam-scale"), std::string::npos) << e.what();
  }
  DepthFusionConfig scaled = config;
  scaled.image_scale = 1;
  MvsnetDepthFusion f(no_images, scaled);
  EXPECT_TRUE(f.LoadView(1)->colors.empty());
}

TEST(CameraForDepthMapTest, StrideAndResizeConventions) {
  const PinholeCamera image(400, 400, 319.5, 239.5, 640, 480);
  const PinholeCamera stride = CameraForDepthMap(image, 160, 120, CameraScaling::kAuto, "t");
  EXPECT_DOUBLE_EQ(stride.cx(), 319.5 / 4);
  EXPECT_DOUBLE_EQ(stride.fx(), 100);
  const PinholeCamera resized = CameraForDepthMap(image, 160, 120, CameraScaling::kResize, "t");
  EXPECT_DOUBLE_EQ(resized.cx(), (319.5 + 0.5) / 4 - 0.5);
  EXPECT_THROW(CameraForDepthMap(image, 150, 120, CameraScaling::kStride, "t"), InputError);
  EXPECT_NO_THROW(CameraForDepthMap(image, 150, 120, CameraScaling::kAuto, "t"));
  EXPECT_THROW(CameraForDepthMap(image, 800, 600, CameraScaling::kAuto, "t"), InputError);
  EXPECT_THROW(ParseCameraScaling("bilinear", "--cam-scaling"), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
