#include "adaptive_mvs/synthetic/scene_renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/core.hpp>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/synthetic/scene.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"

namespace adaptive_mvs {
namespace {

// An odd-sized image whose principal point is a pixel centre.
PinholeCamera SmallCamera() { return PinholeCamera(150, 150, 80, 60, 161, 121); }

Eigen::Isometry3d At(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

Texture Solid(float grey) {
  Texture t;
  t.color_a = Eigen::Vector3f::Constant(grey);
  t.detail = 0;
  return t;
}

// Inverse depth is affine in (u, v) on a plane, so bilinear interpolation of it is exact there.
// Returns false near depth edges or invalid pixels.
bool SampleInverseDepth(const cv::Mat& depth, double u, double v, double* z) {
  const int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
  if (u0 < 0 || v0 < 0 || u0 + 1 >= depth.cols || v0 + 1 >= depth.rows) return false;
  const double a = u - u0, b = v - v0;
  double lo = 1e300, hi = 0, inv = 0;
  for (int dv = 0; dv < 2; ++dv) {
    for (int du = 0; du < 2; ++du) {
      const double d = depth.at<float>(v0 + dv, u0 + du);
      if (!(d > 0)) return false;
      lo = std::min(lo, d), hi = std::max(hi, d);
      inv += (du ? a : 1 - a) * (dv ? b : 1 - b) / d;
    }
  }
  if (hi > lo * 1.05) return false;
  *z = 1.0 / inv;
  return true;
}

cv::Vec3f SampleColour(const cv::Mat& image, double u, double v) {
  const int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
  const float a = static_cast<float>(u - u0), b = static_cast<float>(v - v0);
  return image.at<cv::Vec3f>(v0, u0) * (1 - a) * (1 - b) +
         image.at<cv::Vec3f>(v0, u0 + 1) * a * (1 - b) +
         image.at<cv::Vec3f>(v0 + 1, u0) * (1 - a) * b +
         image.at<cv::Vec3f>(v0 + 1, u0 + 1) * a * b;
}

struct Consistency {
  int compared = 0;  // pixels of A that land inside B away from depth edges
  int agree = 0;     // ... whose depth matches B's within 1 %
  double median_relative_error = 0;
  double median_colour_error = 0;  // over agreeing pixels (mean abs over channels)
  double fraction() const { return compared ? static_cast<double>(agree) / compared : 0; }
};

// Back-projects view A's ground-truth depth, moves it into view B and compares it with B's
// ground-truth depth (and colour). `depth_scale` perturbs A's depth for the negative control.
Consistency Reproject(const PinholeCamera& cam, const Eigen::Isometry3d& T_world_a,
                      const RenderedView& a, const Eigen::Isometry3d& T_world_b,
                      const RenderedView& b, double depth_scale = 1.0) {
  const Eigen::Isometry3d T_b_a = RelativePose(T_world_b, T_world_a);
  std::vector<double> errors, colour_errors;
  Consistency c;
  for (int v = 0; v < cam.height(); ++v) {
    for (int u = 0; u < cam.width(); ++u) {
      const double d = a.depth.at<float>(v, u);
      if (!(d > 0)) continue;
      const Eigen::Vector3d p_b = T_b_a * cam.Backproject(u, v, d * depth_scale);
      if (p_b.z() <= 1e-6) continue;
      const Eigen::Vector2d uv = cam.Project(p_b);
      double z_b;
      if (!SampleInverseDepth(b.depth, uv.x(), uv.y(), &z_b)) continue;
      ++c.compared;
      const double rel = std::abs(z_b - p_b.z()) / p_b.z();
      errors.push_back(rel);
      if (rel < 0.01) {
        ++c.agree;
        const cv::Vec3f diff = SampleColour(b.image, uv.x(), uv.y()) - a.image.at<cv::Vec3f>(v, u);
        colour_errors.push_back((std::abs(diff[0]) + std::abs(diff[1]) + std::abs(diff[2])) / 3);
      }
    }
  }
  auto median = [](std::vector<double> x) {
    if (x.empty()) return 1e9;
    std::nth_element(x.begin(), x.begin() + x.size() / 2, x.end());
    return x[x.size() / 2];
  };
  c.median_relative_error = median(errors);
  c.median_colour_error = median(colour_errors);
  return c;
}

// --------------------------------------------------------------------------------------------
TEST(SceneRendererTest, FrontoParallelPlaneHasItsDistanceAsDepthEverywhere) {
  for (const double d : {0.7, 3.0, 25.0}) {
    // A camera looking along world +x at a plane x = d (the quad's normal along its local z).
    const Eigen::Isometry3d T_world_cam = LookAt({0, 0, 1}, {1, 0, 1}, Eigen::Vector3d::UnitZ());
    Eigen::Isometry3d T_plane = T_world_cam;
    T_plane.translation() = Eigen::Vector3d(d, 0, 1);
    Scene scene;
    scene.primitives.push_back(MakeQuad(T_plane, 100, 100, Solid(0.5f)));
    const SceneRenderer renderer(scene);
    const RenderedView view = renderer.Render(SmallCamera(), T_world_cam);
    double lo, hi;
    cv::minMaxLoc(view.depth, &lo, &hi);
    EXPECT_NEAR(lo, d, 1e-5 * d);
    EXPECT_NEAR(hi, d, 1e-5 * d);
  }
}

TEST(SceneRendererTest, AnalyticDepthOfSphereBoxCylinderAndRoom) {
  // The camera sits at the origin looking along +z; the centre pixel's ray is the z axis.
  const PinholeCamera cam = SmallCamera();
  auto centre_depth = [&](const Primitive& p) {
    Scene scene;
    scene.primitives.push_back(p);
    const RenderedView view = SceneRenderer(scene).Render(cam, Eigen::Isometry3d::Identity());
    return static_cast<double>(view.depth.at<float>(60, 80));
  };
  EXPECT_NEAR(centre_depth(MakeSphere({0, 0, 4}, 0.75, Solid(0.5f))), 3.25, 1e-6);
  EXPECT_NEAR(centre_depth(MakeBox(At({0, 0, 5}), {1, 1, 1}, Solid(0.5f))), 4.0, 1e-6);
  // A cylinder lying along the camera's x axis, 6 m away, radius 0.5.
  Eigen::Isometry3d T_cyl = At({0, 0, 6});
  T_cyl.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_NEAR(centre_depth(MakeCylinder(T_cyl, 0.5, 2, Solid(0.5f))), 5.5, 1e-6);
  // Seen end-on, the cap gives the depth.
  EXPECT_NEAR(centre_depth(MakeCylinder(At({0, 0, 6}), 0.5, 2, Solid(0.5f))), 4.0, 1e-6);
  // From inside a room 4 m deep along z, centred on the camera: the far wall at 2 m.
  EXPECT_NEAR(centre_depth(MakeRoom(At({0, 0, 0}), {3, 1.5, 2}, {})), 2.0, 1e-6);
}

TEST(SceneRendererTest, SphereDepthMatchesClosedFormAtEveryPixel) {
  const PinholeCamera cam = SmallCamera();
  const Eigen::Vector3d c(0.2, -0.1, 3.0);
  const double r = 0.8;
  Scene scene;
  scene.primitives.push_back(MakeSphere(c, r, Solid(0.5f)));
  const RenderedView view = SceneRenderer(scene).Render(cam, Eigen::Isometry3d::Identity());
  int hits = 0;
  double max_err = 0;
  for (int v = 0; v < cam.height(); ++v) {
    for (int u = 0; u < cam.width(); ++u) {
      const Eigen::Vector3d d((u - cam.cx()) / cam.fx(), (v - cam.cy()) / cam.fy(), 1);
      // |t d - c|^2 = r^2, smallest root.
      const double A = d.squaredNorm(), B = d.dot(c), C = c.squaredNorm() - r * r;
      const double disc = B * B - A * C;
      const float z = view.depth.at<float>(v, u);
      if (disc < 1e-6) {
        if (disc < -1e-6) EXPECT_EQ(z, 0.f) << u << "," << v;
        continue;
      }
      ++hits;
      max_err = std::max(max_err, std::abs(z - (B - std::sqrt(disc)) / A));
    }
  }
  EXPECT_GT(hits, 1000);
  EXPECT_LT(max_err, 1e-5);
}

TEST(SceneRendererTest, RaysThatHitNothingGetZeroDepthAndTheBackground) {
  Scene scene;
  scene.background = {0.2f, 0.4f, 0.6f};
  RenderOptions o;
  o.gamma = 1.0;
  const RenderedView view =
      SceneRenderer(scene).Render(SmallCamera(), Eigen::Isometry3d::Identity(), o);
  EXPECT_EQ(cv::countNonZero(view.depth), 0);
  const cv::Vec3f px = view.image.at<cv::Vec3f>(10, 10);
  EXPECT_NEAR(px[0], 0.2, 1e-6);
  EXPECT_NEAR(px[1], 0.4, 1e-6);
  EXPECT_NEAR(px[2], 0.6, 1e-6);
  EXPECT_EQ(view.image.type(), CV_32FC3);
  EXPECT_EQ(view.depth.type(), CV_32FC1);
}

// A camera looking straight down at a uniformly lit grey floor (light along the view axis).
struct FlatScene {
  Scene scene;
  Eigen::Isometry3d T_world_cam = LookAt({0, 0, 2}, {0, 0, 0}, Eigen::Vector3d::UnitY());
  FlatScene() {
    scene.primitives.push_back(MakeQuad(Eigen::Isometry3d::Identity(), 50, 50, Solid(0.5f)));
    scene.ambient = Eigen::Vector3f::Constant(0.1f);
    DirectionalLight sun;
    sun.direction_to_light = {0, 0, 1};
    sun.radiance = Eigen::Vector3f::Constant(0.7f);
    scene.directional_lights.push_back(sun);
  }
};

TEST(SceneRendererTest, ShadingFollowsLambertPlusAmbientAndTheCameraModel) {
  FlatScene f;
  const PinholeCamera cam = SmallCamera();
  RenderOptions o;
  o.gamma = 1.0;
  const SceneRenderer renderer(f.scene);
  const RenderedView plain = renderer.Render(cam, f.T_world_cam, o);
  // albedo 0.5 x (ambient 0.1 + 0.7 cos 0)
  EXPECT_NEAR(plain.image.at<cv::Vec3f>(60, 80)[1], 0.4, 1e-5);
  o.exposure = 2.0;
  EXPECT_NEAR(renderer.Render(cam, f.T_world_cam, o).image.at<cv::Vec3f>(60, 80)[1], 0.8, 1e-5);
  o.exposure = 1.0;
  o.vignetting = 0.5;
  o.gamma = 2.2;
  const RenderedView vig = renderer.Render(cam, f.T_world_cam, o);
  const double centre = vig.image.at<cv::Vec3f>(60, 80)[1];
  const double corner = vig.image.at<cv::Vec3f>(0, 0)[1];  // r = 1 at the corner
  EXPECT_NEAR(centre, std::pow(0.4, 1 / 2.2), 1e-4);
  EXPECT_NEAR(corner / centre, std::pow(0.5, 1 / 2.2), 1e-4);
}

TEST(SceneRendererTest, DirectionalAndPointLightsCastShadows) {
  // The camera looks straight down at the floor point P = (0.5, 0, 0); blockers sit on the
  // way from P to the light, off the camera ray.
  const PinholeCamera cam = SmallCamera();
  const Eigen::Isometry3d T = LookAt({0.5, 0, 2}, {0.5, 0, 0}, Eigen::Vector3d::UnitY());
  RenderOptions o;
  o.supersampling = 1;
  o.gamma = 1.0;
  const auto floor_value = [&](const Scene& s, bool shadows) {
    o.shadows = shadows;
    return SceneRenderer(s).Render(cam, T, o).image.at<cv::Vec3f>(60, 80)[1];
  };
  FlatScene f;
  f.scene.directional_lights[0].direction_to_light = Eigen::Vector3d(-1, 0, 1);  // 45 degrees
  f.scene.primitives.push_back(MakeBox(At({-0.1, 0, 0.6}), {0.1, 0.1, 0.05}, Solid(0.5f)));
  EXPECT_NEAR(floor_value(f.scene, false), 0.5 * (0.1 + 0.7 * std::sqrt(0.5)), 1e-4);
  EXPECT_NEAR(floor_value(f.scene, true), 0.5 * 0.1, 1e-4);  // ambient only

  Scene p;
  p.primitives.push_back(MakeQuad(Eigen::Isometry3d::Identity(), 50, 50, Solid(0.5f)));
  p.ambient = Eigen::Vector3f::Zero();
  PointLight lamp;
  lamp.position = {-0.5, 0, 1.0};  // sqrt(2) m from P at 45 degrees
  lamp.intensity = Eigen::Vector3f::Constant(1.0f);
  p.point_lights.push_back(lamp);
  EXPECT_NEAR(floor_value(p, true), 0.5 * std::sqrt(0.5) / 2.0, 1e-4);
  p.primitives.push_back(MakeBox(At({0, 0, 0.5}), {0.05, 0.05, 0.05}, Solid(0.5f)));
  EXPECT_NEAR(floor_value(p, true), 0.0, 1e-6);
  EXPECT_NEAR(floor_value(p, false), 0.5 * std::sqrt(0.5) / 2.0, 1e-4);
}

TEST(SceneRendererTest, DeterministicBySeedAndThreadCount) {
  SyntheticSequenceRequest r;
  r.domain = "low-light-noisy";
  r.width = 96;
  r.height = 72;
  r.num_views = 2;
  const SyntheticSequence s = BuildSyntheticSequence(r);
  RenderOptions o = s.render_options[0];
  ASSERT_GT(o.noise_sigma, 0);
  const SceneRenderer one(s.scene, {1}), three(s.scene, {3});
  const RenderedView a = one.Render(s.camera, s.T_world_cam[0], o);
  const RenderedView b = three.Render(s.camera, s.T_world_cam[0], o);
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.depth, b.depth, cv::NORM_INF), 0.0);
  o.noise_seed += 1;
  const RenderedView c = one.Render(s.camera, s.T_world_cam[0], o);
  EXPECT_GT(cv::norm(a.image, c.image, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.depth, c.depth, cv::NORM_INF), 0.0);
}

TEST(SceneRendererTest, SensorNoiseHasTheRequestedStandardDeviation) {
  FlatScene f;
  RenderOptions o;
  o.gamma = 1.0;
  o.noise_sigma = 0.05;
  o.noise_seed = 42;
  const SceneRenderer renderer(f.scene);
  RenderOptions clean_options = o;
  clean_options.noise_sigma = 0;
  const RenderedView clean = renderer.Render(SmallCamera(), f.T_world_cam, clean_options);
  const RenderedView noisy = renderer.Render(SmallCamera(), f.T_world_cam, o);
  cv::Mat diff = noisy.image - clean.image;
  cv::Scalar mean, stddev;
  cv::meanStdDev(diff.reshape(1), mean, stddev);
  EXPECT_NEAR(stddev[0], 0.05, 0.003);
  EXPECT_NEAR(mean[0], 0.0, 0.003);
}

TEST(SceneRendererTest, InvalidInputIsRejectedWithAMessage) {
  Scene scene;
  scene.primitives.push_back(MakeSphere({0, 0, 3}, -1, Solid(0.5f), "bad_ball"));
  try {
    SceneRenderer renderer(scene);
    FAIL() << "negative radius accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad_ball"), std::string::npos) << e.what();
  }
  scene.primitives[0] = MakeSphere({0, 0, 3}, 1, Solid(0.5f));
  const SceneRenderer renderer(scene);
  RenderOptions o;
  o.supersampling = 0;
  EXPECT_THROW(renderer.Render(SmallCamera(), Eigen::Isometry3d::Identity(), o), InputError);
  o = RenderOptions{};
  o.exposure = -1;
  EXPECT_THROW(renderer.Render(SmallCamera(), Eigen::Isometry3d::Identity(), o), InputError);
}

TEST(SceneTextureTest, NoiseIsBoundedDeterministicAndContinuous) {
  Rng rng(3);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p(rng.Uniform(-50, 50), rng.Uniform(-50, 50), rng.Uniform(-50, 50));
    for (bool gradient : {false, true}) {
      const double n = gradient ? GradientNoise(p, 7) : ValueNoise(p, 7);
      ASSERT_LE(std::abs(n), 1.0);
      EXPECT_EQ(n, gradient ? GradientNoise(p, 7) : ValueNoise(p, 7));
      const double n2 = gradient ? GradientNoise(p + Eigen::Vector3d::Constant(1e-6), 7)
                                 : ValueNoise(p + Eigen::Vector3d::Constant(1e-6), 7);
      EXPECT_LT(std::abs(n - n2), 1e-4);
    }
    EXPECT_LE(std::abs(Fbm(p, 5, 0.5, 1, true)), 1.0);
  }
  // Different seeds give different noise.
  EXPECT_NE(ValueNoise({0.3, 0.4, 0.5}, 1), ValueNoise({0.3, 0.4, 0.5}, 2));
}

TEST(SceneTextureTest, EveryTextureKindStaysInRangeAndVaries) {
  for (const TextureKind kind :
       {TextureKind::kSolid, TextureKind::kChecker, TextureKind::kStripes, TextureKind::kValueNoise,
        TextureKind::kGradientNoise, TextureKind::kBricks, TextureKind::kMarble,
        TextureKind::kWindows}) {
    Texture t;
    t.kind = kind;
    t.color_a = {0.9f, 0.8f, 0.7f};
    t.color_b = {0.1f, 0.2f, 0.3f};
    t.scale = 0.2;
    double lo = 1, hi = 0;
    for (int i = 0; i < 400; ++i) {
      const Eigen::Vector3d p(0.0123 * i, 0.0271 * i, 0);
      const Eigen::Vector3f c = EvaluateTexture(t, p, Eigen::Vector3d::UnitZ());
      ASSERT_TRUE(c.minCoeff() >= 0 && c.maxCoeff() <= 1);
      lo = std::min<double>(lo, c.x()), hi = std::max<double>(hi, c.x());
    }
    EXPECT_GT(hi - lo, 0.05) << "texture kind " << static_cast<int>(kind) << " is flat";
  }
}

// --------------------------------------------------------------------------------------------
// The ground-truth depth of one view, reprojected into another, matches that view's depth
// wherever the surface is visible in both, in every domain.
TEST(SceneRendererTest, GroundTruthDepthIsMultiViewConsistentInEveryDomain) {
  for (const auto& domain : SyntheticDomains()) {
    SyntheticSequenceRequest r;
    r.domain = domain.name;
    r.seed = 5;
    r.width = 160;
    r.height = 120;
    r.num_views = 4;
    r.frame_stride = 8;
    r.noise_sigma = 0;
    const SyntheticSequence s = BuildSyntheticSequence(r);
    const SceneRenderer renderer(s.scene);
    RenderOptions o = s.render_options[0];
    o.supersampling = 1;
    const RenderedView a = renderer.Render(s.camera, s.T_world_cam[0], o);
    const RenderedView b = renderer.Render(s.camera, s.T_world_cam[2], o);
    const Consistency c = Reproject(s.camera, s.T_world_cam[0], a, s.T_world_cam[2], b);
    std::printf(
        "[ figures  ] %-17s baseline %.3f m: %d pixels compared, %.1f %% agree "
        "(|dz|/z < 1 %%), median relative depth error %.2e\n",
        domain.name.c_str(), Baseline(s.T_world_cam[0], s.T_world_cam[2]), c.compared,
        100 * c.fraction(), c.median_relative_error);
    EXPECT_GT(c.compared, 2000) << domain.name;
    EXPECT_GT(c.fraction(), 0.85) << domain.name;
    EXPECT_LT(c.median_relative_error, 1e-4) << domain.name;
  }
}

// For Lambertian surfaces and a noise-free camera with fixed exposure, a surface point has the
// same colour in every view. Smooth textures keep the bilinear colour lookup exact enough.
TEST(SceneRendererTest, ReprojectedColourMatchesForLambertianSurfaces) {
  Scene scene;
  auto smooth = [](uint32_t seed, Eigen::Vector3f a, Eigen::Vector3f b) {
    Texture t;
    t.kind = TextureKind::kGradientNoise;
    t.color_a = a;
    t.color_b = b;
    t.scale = 0.6;
    t.octaves = 2;
    t.detail = 0;
    t.seed = seed;
    return t;
  };
  std::vector<Texture> faces;
  for (uint32_t i = 0; i < 6; ++i)
    faces.push_back(smooth(i, {0.9f, 0.7f, 0.5f}, {0.2f, 0.3f, 0.5f}));
  scene.primitives.push_back(MakeRoom(At({0, 0, 1.5}), {3, 2.5, 1.5}, faces));
  scene.primitives.push_back(MakeBox(At({1.5, 0.5, 0.5}), {0.4, 0.3, 0.5},
                                     smooth(10, {0.8f, 0.2f, 0.2f}, {0.2f, 0.8f, 0.2f})));
  scene.primitives.push_back(
      MakeSphere({1.8, -0.7, 0.6}, 0.4, smooth(11, {0.9f, 0.9f, 0.2f}, {0.1f, 0.1f, 0.6f})));
  scene.ambient = Eigen::Vector3f::Constant(0.2f);
  PointLight lamp;
  lamp.position = {0, 0, 2.7};
  lamp.intensity = Eigen::Vector3f::Constant(3.0f);
  scene.point_lights.push_back(lamp);
  const SceneRenderer renderer(scene);
  const PinholeCamera cam(130, 130, 79.5, 59.5, 160, 120);
  const Eigen::Isometry3d Ta = LookAt({-1, 0.3, 1.5}, {2, 0, 0.8}, Eigen::Vector3d::UnitZ());
  const Eigen::Isometry3d Tb = LookAt({-0.8, -0.2, 1.4}, {2, 0.1, 0.7}, Eigen::Vector3d::UnitZ());
  RenderOptions o;
  o.supersampling = 1;
  const RenderedView a = renderer.Render(cam, Ta, o), b = renderer.Render(cam, Tb, o);
  const Consistency c = Reproject(cam, Ta, a, Tb, b);
  const Consistency wrong = Reproject(cam, Ta, a, Tb, b, 1.05);
  std::printf(
      "[ figures  ] photometric: %.1f %% of %d pixels depth-consistent, median colour "
      "error %.4f (with depth x1.05: %.4f)\n",
      100 * c.fraction(), c.compared, c.median_colour_error,
      wrong.median_colour_error > 1e8 ? -1.0 : wrong.median_colour_error);
  EXPECT_GT(c.fraction(), 0.9);
  EXPECT_LT(c.median_colour_error, 0.004);
}

// The time is printed, not asserted: speed belongs to measurements (`amvs render` prints each
// view's time), and a shared or sanitizer-instrumented machine must not fail the suite.
TEST(SceneRendererTest, RendersAVgaViewOfTwentyPrimitives) {
  SyntheticSequenceRequest r;
  r.domain = "indoor-room";
  r.num_views = 1;
  const SyntheticSequence s = BuildSyntheticSequence(r);
  const SceneRenderer renderer(s.scene, {2});
  const auto start = std::chrono::steady_clock::now();
  const RenderedView view = renderer.Render(s.camera, s.T_world_cam[0], s.render_options[0]);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf(
      "[ figures  ] 640x480, %zu primitives, 2x2 supersampling, shadows, 2 threads: "
      "%.3f s\n",
      s.scene.primitives.size(), seconds);
  EXPECT_EQ(view.image.cols, 640);
  EXPECT_EQ(view.image.rows, 480);
  EXPECT_GE(s.scene.primitives.size(), 12u);
}

}  // namespace
}  // namespace adaptive_mvs
