// The training corpus' realism: photographic textures, glossy and mirror-like surfaces, motion
// blur, pauses and pure rotations in the paths, the kitchen-clutter domain and the realism pass.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/synthetic/camera_paths.h"
#include "adaptive_mvs/synthetic/photo_textures.h"
#include "adaptive_mvs/synthetic/scene_renderer.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() { path_ = test::MakeScratchDir("amvs_corpus_test"); }
  ~TempDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

// A horizontal ramp: the red channel grows with x from 0 to 255, green is constant 128.
cv::Mat Ramp(int width, int height) {
  cv::Mat bgr(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(0, 128, static_cast<uint8_t>(255 * x / (width - 1)));
    }
  }
  return bgr;
}

TEST(PhotoLibraryTest, ListsOnePictureePerGroupAndLeavesPreviewsOut) {
  TempDir dir;
  const fs::path kde = dir.path() / "Lake" / "contents" / "images";
  fs::create_directories(kde);
  cv::imwrite((kde / "1280x800.png").string(), Ramp(320, 200));
  cv::imwrite((kde / "640x400.png").string(), Ramp(320, 200));
  cv::imwrite((kde / "400x640.png").string(), Ramp(200, 320));
  cv::imwrite((dir.path() / "Lake" / "contents" / "screenshot.png").string(), Ramp(320, 200));
  cv::imwrite((dir.path() / "stone.jpg").string(), Ramp(300, 300));
  std::ofstream(dir.path() / "notes.txt") << "not an image";

  PhotoLibrary::Config config;
  config.dirs = {dir.path().string(), (dir.path() / "missing").string()};
  config.max_side = 640;
  const PhotoLibrary library(config);
  ASSERT_EQ(library.size(), 2u) << library.Describe();
  // Of the KDE renderings: the landscape one that is at least max_side across, the smallest.
  EXPECT_EQ(fs::path(library.path(0)).filename(), "640x400.png");
  EXPECT_EQ(fs::path(library.path(1)).filename(), "stone.jpg");
  EXPECT_NE(library.Describe().find("2 photographs"), std::string::npos);
}

TEST(PhotoLibraryTest, DecodesToLinearRgbDownscalesAndMirrorTiles) {
  TempDir dir;
  cv::imwrite((dir.path() / "ramp.png").string(), Ramp(1000, 500));
  PhotoLibrary::Config config;
  config.dirs = {dir.path().string()};
  config.max_side = 200;
  const PhotoLibrary library(config);
  ASSERT_EQ(library.size(), 1u);
  const auto photo = library.Load(0);
  EXPECT_EQ(photo->width, 200);
  EXPECT_EQ(photo->height, 100);
  EXPECT_EQ(library.Load(0).get(), photo.get()) << "decoded once, then cached";
  // sRGB 128 is 0.216 in linear light.
  EXPECT_NEAR(photo->Sample(0.5, 0.25).y(), 0.2158, 0.003);
  // The ramp grows left to right, and mirrors at the right edge (u = 1) and the left (u = 0).
  EXPECT_LT(photo->Sample(0.2, 0.2).x(), photo->Sample(0.8, 0.2).x());
  EXPECT_NEAR(photo->Sample(0.8, 0.2).x(), photo->Sample(1.2, 0.2).x(), 1e-5);
  EXPECT_NEAR(photo->Sample(0.3, 0.2).x(), photo->Sample(-0.3, 0.2).x(), 1e-5);
  EXPECT_NEAR(photo->Sample(0.3, 0.1).x(), photo->Sample(2.3, 0.1).x(), 1e-5) << "period 2";
}

TEST(PhotoLibraryTest, AnUndecodableFileIsReportedByName) {
  TempDir dir;
  std::ofstream(dir.path() / "broken.png") << "\x89PNG\r\n\x1a\n truncated";
  PhotoLibrary::Config config;
  config.dirs = {dir.path().string()};
  const PhotoLibrary library(config);
  if (library.empty()) GTEST_SKIP() << "this OpenCV rejects the file up front";
  try {
    library.Load(0);
    FAIL() << "a truncated PNG decoded";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("broken.png"), std::string::npos) << e.what();
  }
}

TEST(PhotoLibraryTest, EnvironmentVariableSetsTheFolders) {
  ::setenv("AMVS_PHOTO_DIRS", "/a:/b::/c", 1);
  EXPECT_EQ(PhotoLibrary::DefaultDirs(), (std::vector<std::string>{"/a", "/b", "/c"}));
  ::unsetenv("AMVS_PHOTO_DIRS");
  EXPECT_FALSE(PhotoLibrary::DefaultDirs().empty());
}

// A wall at z = 2 m in front of a camera at the origin looking along +z.
struct WallScene {
  Scene scene;
  PinholeCamera camera{60, 60, 31.5, 23.5, 64, 48};
  WallScene() {
    Texture t;
    t.kind = TextureKind::kGradientNoise;
    t.scale = 0.05;
    t.color_a = {0.8f, 0.7f, 0.6f};
    t.color_b = {0.1f, 0.2f, 0.3f};
    scene.primitives.push_back(MakeQuad(Pose({0, 0, 2}), 3, 3, t, "wall"));
    scene.ambient = Eigen::Vector3f::Constant(0.3f);
    PointLight light;
    light.position = {0, 0, 0.5};
    scene.point_lights.push_back(light);
  }
  static Eigen::Isometry3d Pose(const Eigen::Vector3d& t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = t;
    return T;
  }
};

TEST(SceneRendererRealismTest, PhotoTexturesStickToTheSurface) {
  TempDir dir;
  cv::imwrite((dir.path() / "ramp.png").string(), Ramp(400, 300));
  PhotoLibrary::Config config;
  config.dirs = {dir.path().string()};
  const PhotoLibrary library(config);
  WallScene w;
  Texture& t = w.scene.primitives[0].texture;
  t.kind = TextureKind::kPhoto;
  t.photo = library.Load(0);
  t.scale = 4.0;  // the picture spans 4 m of the wall: the ramp runs across the view
  t.photo_offset = {0.5, 0.5};
  t.color_a = Eigen::Vector3f::Ones();
  t.detail = 0;
  const SceneRenderer renderer(w.scene, {1});
  RenderOptions o;
  o.supersampling = 1;
  const RenderedView a = renderer.Render(w.camera, Eigen::Isometry3d::Identity(), o);
  // Red grows along the image's x (the wall's x) and green stays constant.
  const cv::Vec3f left = a.image.at<cv::Vec3f>(24, 8), right = a.image.at<cv::Vec3f>(24, 56);
  EXPECT_LT(left[0] + 0.05f, right[0]);
  EXPECT_NEAR(left[1], right[1], 0.03);
  // Moved 0.2 m sideways, the camera sees the same wall point (2 m away, 6 px per 0.2 m) with
  // the same colour: the texture is on the surface, not on the image.
  const RenderedView b = renderer.Render(w.camera, WallScene::Pose({0.2, 0, 0}), o);
  const cv::Vec3f moved = b.image.at<cv::Vec3f>(24, 50);
  const cv::Vec3f same = a.image.at<cv::Vec3f>(24, 56);
  EXPECT_NEAR(moved[0], same[0], 0.02);
}

TEST(SceneRendererRealismTest, HighlightsMoveWithTheViewerLambertianShadingDoesNot) {
  WallScene w;
  w.scene.primitives[0].texture.kind = TextureKind::kSolid;
  w.scene.primitives[0].texture.detail = 0;
  const SceneRenderer matte(w.scene, {1});
  w.scene.primitives[0].specular = 0.8f;
  w.scene.primitives[0].shininess = 400;
  const SceneRenderer glossy(w.scene, {1});
  RenderOptions o;
  o.supersampling = 1;
  // The same wall point (x = 0) seen from two positions.
  const Eigen::Isometry3d centre = Eigen::Isometry3d::Identity();
  const Eigen::Isometry3d side = WallScene::Pose({0.5, 0, 0});
  const float matte_a = matte.Render(w.camera, centre, o).image.at<cv::Vec3f>(24, 32)[1];
  const float matte_b = matte.Render(w.camera, side, o).image.at<cv::Vec3f>(24, 17)[1];
  const float glossy_a = glossy.Render(w.camera, centre, o).image.at<cv::Vec3f>(24, 32)[1];
  const float glossy_b = glossy.Render(w.camera, side, o).image.at<cv::Vec3f>(24, 17)[1];
  EXPECT_NEAR(matte_a, matte_b, 0.02) << "Lambertian: the same from everywhere";
  // Seen head-on under the light the highlight is there; from the side it is not.
  EXPECT_GT(glossy_a, matte_a + 0.1);
  EXPECT_GT(glossy_a - glossy_b, 0.1);
}

TEST(SceneRendererRealismTest, AMirrorShowsTheSceneAndKeepsItsOwnDepth) {
  WallScene w;
  // A mirror at 2 m facing the camera (the wall's place), a red box behind the camera.
  w.scene.primitives[0].reflectivity = 0.9f;
  Texture red;
  red.kind = TextureKind::kSolid;
  red.color_a = {0.9f, 0.05f, 0.05f};
  red.detail = 0;
  w.scene.primitives.push_back(MakeBox(WallScene::Pose({0, 0, -1.5}), {2, 2, 0.1}, red, "red"));
  w.scene.ambient = Eigen::Vector3f::Constant(0.8f);
  const SceneRenderer renderer(w.scene, {1});
  RenderOptions o;
  o.supersampling = 1;
  const RenderedView v = renderer.Render(w.camera, Eigen::Isometry3d::Identity(), o);
  const cv::Vec3f c = v.image.at<cv::Vec3f>(24, 32);
  EXPECT_GT(c[0], 2 * c[2]) << "the mirror shows the red box";
  EXPECT_NEAR(v.depth.at<float>(24, 32), 2.0f, 1e-4) << "depth is the mirror's";
}

TEST(SceneRendererRealismTest, MotionBlurSmearsTheImageNotTheDepth) {
  WallScene w;
  Texture& t = w.scene.primitives[0].texture;
  t.kind = TextureKind::kStripes;  // vertical stripes, 6 px apart at 2 m
  t.axis = Eigen::Vector3d::UnitX();
  t.scale = 0.2;
  t.detail = 0;
  const SceneRenderer renderer(w.scene, {1});
  RenderOptions sharp;
  sharp.supersampling = 3;
  RenderOptions blurred = sharp;
  blurred.motion_blur = true;
  blurred.shutter_open = WallScene::Pose({-0.05, 0, 0});  // 1.5 px either way at 2 m
  blurred.shutter_close = WallScene::Pose({0.05, 0, 0});
  const RenderedView a = renderer.Render(w.camera, Eigen::Isometry3d::Identity(), sharp);
  const RenderedView b = renderer.Render(w.camera, Eigen::Isometry3d::Identity(), blurred);
  EXPECT_EQ(cv::norm(a.depth, b.depth, cv::NORM_INF), 0.0);
  // Sideways motion across vertical stripes: the edges soften, the brightness stays.
  auto energy = [](const cv::Mat& img) {
    double e = 0;
    for (int y = 0; y < img.rows; ++y) {
      for (int x = 1; x < img.cols; ++x) {
        const float d = img.at<cv::Vec3f>(y, x)[1] - img.at<cv::Vec3f>(y, x - 1)[1];
        e += d * d;
      }
    }
    return e;
  };
  EXPECT_LT(energy(b.image), 0.7 * energy(a.image));
  EXPECT_NEAR(cv::mean(a.image)[1], cv::mean(b.image)[1], 0.03);
}

TEST(CameraPathRealismTest, HandheldStopsGivePausesAndPureRotations) {
  HandheldPathConfig c;
  c.num_frames = 600;
  c.seed = 5;
  c.shake_translation = 0;
  c.shake_rotation_deg = 0;
  const std::vector<Eigen::Isometry3d> plain = HandheldPath(c);
  c.stop_share = 0.5;
  const std::vector<Eigen::Isometry3d> stops = HandheldPath(c);
  int still = 0, rotating_on_the_spot = 0, still_plain = 0;
  for (size_t i = 1; i < stops.size(); ++i) {
    const double step = (stops[i].translation() - stops[i - 1].translation()).norm();
    const double turn = RotationAngle(RelativePose(stops[i - 1], stops[i]));
    still += step < 1e-6;
    rotating_on_the_spot += step < 1e-6 && turn > 0.1 * M_PI / 180;
    still_plain += (plain[i].translation() - plain[i - 1].translation()).norm() < 1e-6;
  }
  EXPECT_EQ(still_plain, 0);
  EXPECT_GT(still, 100) << "about half of the windows stand still";
  EXPECT_GT(rotating_on_the_spot, 20) << "the gaze turns while the centre stands";
  EXPECT_TRUE(plain[0].isApprox(stops[0]));
}

TEST(CameraPathRealismTest, RobotsTurnOnTheSpotAtWaypoints) {
  RobotPathConfig c;
  c.waypoints = {{3, 0}, {3, 3}, {0, 3}, {0, 0}};
  c.num_frames = 900;
  c.seed = 2;
  c.spin_share = 1.0;
  const std::vector<Eigen::Isometry3d> poses = RobotPath(c);
  int spinning = 0;
  for (size_t i = 1; i < poses.size(); ++i) {
    const double step = (poses[i].translation() - poses[i - 1].translation()).norm();
    spinning +=
        step < 1e-9 && RotationAngle(RelativePose(poses[i - 1], poses[i])) > 0.5 * M_PI / 180;
  }
  EXPECT_GT(spinning, 30) << "at least one turn of 60+ degrees at 30 deg/s";
}

SyntheticSequenceRequest Small(const std::string& domain, uint64_t seed, int views = 6) {
  SyntheticSequenceRequest r;
  r.domain = domain;
  r.seed = seed;
  r.num_views = views;
  r.width = 96;
  r.height = 64;
  r.frame_stride = 10;
  r.supersampling = 1;
  return r;
}

TEST(SyntheticRealismTest, KitchenSeesCloseSurfacesAndThinStructures) {
  const SyntheticSequence s = BuildSyntheticSequence(Small("kitchen-clutter", 3, 12));
  int thin = 0;
  for (const Primitive& p : s.scene.primitives) {
    thin += p.kind == PrimitiveKind::kCylinder && p.half_extents.x() < 0.02;
  }
  EXPECT_GE(thin, 8) << "chair and table legs, cable, coat stand";
  EXPECT_GT(s.scene.primitives.size(), 30u) << "clutter";
  const SceneRenderer renderer(s.scene, {1});
  double nearest = 1e9, farthest = 0;
  for (size_t i = 0; i < s.T_world_cam.size(); i += 3) {
    const RenderedView v = renderer.Render(s.camera, s.T_world_cam[i], s.render_options[i]);
    double lo, hi;
    cv::minMaxLoc(v.depth, &lo, &hi, nullptr, nullptr, v.depth > 0);
    nearest = std::min(nearest, lo);
    farthest = std::max(farthest, hi);
    EXPECT_EQ(cv::countNonZero(v.depth), static_cast<int>(v.depth.total())) << "a closed room";
  }
  std::printf("[ figures  ] kitchen-clutter depth %.2f..%.2f m\n", nearest, farthest);
  EXPECT_LT(nearest, 1.2);
  EXPECT_LT(farthest, 7.0);
}

TEST(SyntheticRealismTest, RealismKeepsTheLayoutAndAddsBlurExposureAndGloss) {
  SyntheticSequenceRequest r = Small("indoor-room", 7, 20);
  r.photo_share = 0;
  const SyntheticSequence plain = BuildSyntheticSequence(r);
  r.realism = true;
  const SyntheticSequence real = BuildSyntheticSequence(r);
  ASSERT_EQ(plain.scene.primitives.size(), real.scene.primitives.size());
  for (size_t i = 0; i < plain.scene.primitives.size(); ++i) {
    EXPECT_TRUE(
        plain.scene.primitives[i].T_world_object.isApprox(real.scene.primitives[i].T_world_object));
  }
  int glossy = 0, blurred = 0;
  for (const Primitive& p : real.scene.primitives) glossy += p.specular > 0 || p.reflectivity > 0;
  std::set<double> exposures;
  for (const RenderOptions& o : real.render_options) {
    blurred += o.motion_blur;
    exposures.insert(o.exposure);
  }
  EXPECT_GT(glossy, 0);
  EXPECT_GT(exposures.size(), 10u) << "exposure drifts";
  // Blur is drawn per sequence: some seed of a few has it.
  for (uint64_t seed = 8; blurred == 0 && seed < 14; ++seed) {
    r.seed = seed;
    for (const RenderOptions& o : BuildSyntheticSequence(r).render_options)
      blurred += o.motion_blur;
  }
  EXPECT_GT(blurred, 0);
  // Without photographs, asking for them says what to do.
  TempDir empty;
  PhotoLibrary::Config config;
  config.dirs = {empty.path().string()};
  const PhotoLibrary none(config);
  r.photo_library = &none;
  r.photo_share = 0.5;
  try {
    BuildSyntheticSequence(r);
    FAIL() << "photographs were asked for with none installed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("AMVS_PHOTO_DIRS"), std::string::npos) << e.what();
  }
}

TEST(SyntheticRealismTest, PhotographsPaintTheRequestedShareOfTheSurfaces) {
  TempDir dir;
  cv::imwrite((dir.path() / "a.png").string(), Ramp(400, 300));
  cv::imwrite((dir.path() / "b.png").string(), Ramp(300, 300));
  PhotoLibrary::Config config;
  config.dirs = {dir.path().string()};
  const PhotoLibrary library(config);
  SyntheticSequenceRequest r = Small("object-turntable", 2, 4);
  r.photo_library = &library;
  for (const double share : {0.0, 0.5, 1.0}) {
    r.photo_share = share;
    const SyntheticSequence s = BuildSyntheticSequence(r);
    int photos = 0;
    for (const Primitive& p : s.scene.primitives) photos += p.texture.kind == TextureKind::kPhoto;
    const double got = static_cast<double>(photos) / s.scene.primitives.size();
    if (share == 0.0) EXPECT_EQ(photos, 0);
    if (share == 1.0) EXPECT_EQ(got, 1.0);
    if (share == 0.5) EXPECT_TRUE(got > 0.15 && got < 0.85) << got;
  }
}

TEST(SyntheticRealismTest, InstalledPhotographsPaintAShareOfTheSurfaces) {
  if (PhotoLibrary::Installed().empty()) {
    GTEST_SKIP() << "no wallpaper package installed (scripts/setup.sh installs them)";
  }
  // The share is drawn per surface (0.55 by default) and the draws depend on the installed
  // photographs: counted over several scenes, not one of about ten surfaces.
  SyntheticSequenceRequest r = Small("object-turntable", 1, 2);
  r.realism = true;
  int photos = 0, textures = 0;
  SyntheticSequence s;
  for (uint64_t seed = 6; seed >= 1; --seed) {
    r.seed = seed;
    s = BuildSyntheticSequence(r);
    for (const Primitive& p : s.scene.primitives) {
      ++textures;
      photos += p.texture.kind == TextureKind::kPhoto && p.texture.photo != nullptr;
    }
  }
  EXPECT_GT(photos, textures / 4) << photos << " of " << textures;
  EXPECT_LT(photos, textures);
  const SceneRenderer renderer(s.scene, {1});
  const RenderedView v = renderer.Render(s.camera, s.T_world_cam[0], s.render_options[0]);
  const double mean = cv::mean(v.image)[1];
  EXPECT_GT(mean, 0.05);
  EXPECT_LT(mean, 0.95);
}

}  // namespace
}  // namespace adaptive_mvs
