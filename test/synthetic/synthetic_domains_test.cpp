#include "adaptive_mvs/synthetic/synthetic_domains.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <set>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/synthetic/camera_paths.h"
#include "adaptive_mvs/synthetic/scene_renderer.h"

namespace adaptive_mvs {
namespace {

SyntheticSequenceRequest Small(const std::string& domain, uint64_t seed = 0, int views = 6) {
  SyntheticSequenceRequest r;
  r.domain = domain;
  r.seed = seed;
  r.num_views = views;
  r.width = 160;
  r.height = 120;
  return r;
}

std::string ErrorOf(const SyntheticSequenceRequest& r) {
  try {
    BuildSyntheticSequence(r);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

TEST(SyntheticDomainsTest, ListsTheFourRequiredDomainsWithDescriptions) {
  std::set<std::string> names;
  for (const auto& d : SyntheticDomains()) {
    EXPECT_FALSE(d.description.empty()) << d.name;
    EXPECT_EQ(d.description.find('\n'), std::string::npos) << "one line: " << d.name;
    names.insert(d.name);
  }
  for (const char* required :
       {"object-turntable", "indoor-room", "outdoor-facades", "low-light-noisy"}) {
    EXPECT_TRUE(names.count(required)) << required;
  }
}

TEST(SyntheticDomainsTest, EveryDomainRendersWithAPlausibleValidDepthFraction) {
  struct Expect {
    const char* name;
    double min_valid, max_valid;
  };
  for (const Expect& e :
       {Expect{"object-turntable", 0.5, 1.0}, Expect{"indoor-room", 0.999, 1.0},
        Expect{"outdoor-facades", 0.4, 0.995}, Expect{"low-light-noisy", 0.999, 1.0}}) {
    const SyntheticSequence s = BuildSyntheticSequence(Small(e.name, 1));
    ASSERT_EQ(s.T_world_cam.size(), 6u) << e.name;
    ASSERT_EQ(s.render_options.size(), 6u) << e.name;
    EXPECT_EQ(s.name, std::string(e.name) + "_1");
    EXPECT_EQ(s.camera.width(), 160);
    EXPECT_GT(s.depth_min, 0) << e.name;
    EXPECT_GT(s.depth_max, s.depth_min) << e.name;
    const SceneRenderer renderer(s.scene);
    for (const int i : {0, 5}) {
      const RenderedView view = renderer.Render(s.camera, s.T_world_cam[i], s.render_options[i]);
      const double valid = cv::countNonZero(view.depth) / static_cast<double>(view.depth.total());
      int in_range = 0;
      for (int v = 0; v < view.depth.rows; ++v) {
        for (int u = 0; u < view.depth.cols; ++u) {
          const float d = view.depth.at<float>(v, u);
          in_range += d > 0 && d >= s.depth_min && d <= s.depth_max;
        }
      }
      const double mean = cv::mean(view.image)[0];
      std::printf(
          "[ figures  ] %-17s view %d: valid depth %.1f %%, %.1f %% of it inside the "
          "estimated range [%.2f, %.2f] m, mean red %.2f, %zu primitives\n",
          e.name, i, 100 * valid, 100.0 * in_range / std::max(1, cv::countNonZero(view.depth)),
          s.depth_min, s.depth_max, mean, s.scene.primitives.size());
      EXPECT_GE(valid, e.min_valid) << e.name << " view " << i;
      EXPECT_LE(valid, e.max_valid) << e.name << " view " << i;
      EXPECT_GT(in_range, 0.98 * cv::countNonZero(view.depth)) << e.name;
      EXPECT_GT(mean, 0.03) << e.name << " is black";
      EXPECT_LT(mean, 0.97) << e.name << " is saturated";
    }
  }
}

TEST(SyntheticDomainsTest, SameSeedGivesTheSameSequenceOtherSeedsOtherLayouts) {
  for (const auto& d : SyntheticDomains()) {
    const SyntheticSequence a = BuildSyntheticSequence(Small(d.name, 3));
    const SyntheticSequence b = BuildSyntheticSequence(Small(d.name, 3));
    const SyntheticSequence c = BuildSyntheticSequence(Small(d.name, 4));
    ASSERT_EQ(a.scene.primitives.size(), b.scene.primitives.size());
    for (size_t i = 0; i < a.T_world_cam.size(); ++i) {
      EXPECT_TRUE(a.T_world_cam[i].isApprox(b.T_world_cam[i], 0)) << d.name;
      EXPECT_EQ(a.render_options[i].noise_seed, b.render_options[i].noise_seed);
    }
    const SceneRenderer ra(a.scene), rb(b.scene), rc(c.scene);
    const RenderedView va = ra.Render(a.camera, a.T_world_cam[1], a.render_options[1]);
    const RenderedView vb = rb.Render(b.camera, b.T_world_cam[1], b.render_options[1]);
    const RenderedView vc = rc.Render(c.camera, c.T_world_cam[1], c.render_options[1]);
    EXPECT_EQ(cv::norm(va.image, vb.image, cv::NORM_INF), 0.0) << d.name;
    EXPECT_EQ(cv::norm(va.depth, vb.depth, cv::NORM_INF), 0.0) << d.name;
    // Another seed: another layout (different depth maps, primitive count or poses).
    EXPECT_GT(cv::norm(va.depth, vc.depth, cv::NORM_L1) / va.depth.total(), 0.01) << d.name;
  }
}

TEST(SyntheticDomainsTest, PathsHaveTheDocumentedMotion) {
  // Handheld room path at 30 Hz: a few cm between frames, smooth rotation.
  {
    SyntheticSequenceRequest r = Small("indoor-room", 2, 120);
    const SyntheticSequence s = BuildSyntheticSequence(r);
    std::vector<double> steps, turns;
    for (size_t i = 1; i < s.T_world_cam.size(); ++i) {
      steps.push_back(Baseline(s.T_world_cam[i - 1], s.T_world_cam[i]));
      turns.push_back(RotationAngle(RelativePose(s.T_world_cam[i - 1], s.T_world_cam[i])));
    }
    std::printf(
        "[ figures  ] indoor-room handheld: median step %.1f mm, max %.1f mm, median "
        "turn %.2f deg/frame\n",
        1000 * Median(steps), 1000 * *std::max_element(steps.begin(), steps.end()),
        Median(turns) * 180 / M_PI);
    EXPECT_GT(Median(steps), 0.01);
    EXPECT_LT(*std::max_element(steps.begin(), steps.end()), 0.05);
    EXPECT_LT(*std::max_element(turns.begin(), turns.end()), 4 * M_PI / 180);
    r.frame_stride = 5;
    const SyntheticSequence strided = BuildSyntheticSequence(r);
    EXPECT_TRUE(strided.T_world_cam[1].isApprox(
        BuildSyntheticSequence(Small("indoor-room", 2, 6 * 5)).T_world_cam[5]));
  }
  // Robot paths: fixed camera height, slight pitch, forward motion.
  for (const char* name : {"outdoor-facades", "low-light-noisy"}) {
    const SyntheticSequence s = BuildSyntheticSequence(Small(name, 2, 90));
    const double z0 = s.T_world_cam[0].translation().z();
    for (size_t i = 0; i < s.T_world_cam.size(); ++i) {
      EXPECT_NEAR(s.T_world_cam[i].translation().z(), z0, 1e-9) << name;
      const Eigen::Vector3d axis = OpticalAxis(s.T_world_cam[i]);
      EXPECT_LT(std::abs(axis.z()), std::sin(6 * M_PI / 180)) << name << " frame " << i;
      if (i > 0) {
        const Eigen::Vector3d motion =
            s.T_world_cam[i].translation() - s.T_world_cam[i - 1].translation();
        EXPECT_GT(motion.dot(axis), 0) << name << ": moves forward";
      }
    }
  }
  // Orbit: every camera looks at the object centre from the same distance.
  {
    const SyntheticSequence s = BuildSyntheticSequence(Small("object-turntable", 2, 49));
    ASSERT_EQ(s.T_world_cam.size(), 49u);
    const Eigen::Vector3d target(0, 0, 0.08);
    const double radius = (s.T_world_cam[0].translation() - target).norm();
    for (const auto& T : s.T_world_cam) {
      const Eigen::Vector3d to_target = target - T.translation();
      EXPECT_NEAR(to_target.norm(), radius, 1e-9);
      EXPECT_NEAR(to_target.normalized().dot(OpticalAxis(T)), 1.0, 1e-9);
      EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-9);
    }
  }
}

TEST(SyntheticDomainsTest, LowLightDomainHasNoiseVignettingAndExposureChanges) {
  const SyntheticSequence s = BuildSyntheticSequence(Small("low-light-noisy", 0, 40));
  double lo = 1e9, hi = 0;
  for (const RenderOptions& o : s.render_options) {
    EXPECT_GT(o.noise_sigma, 0.01);
    EXPECT_GT(o.vignetting, 0.2);
    lo = std::min(lo, o.exposure), hi = std::max(hi, o.exposure);
  }
  EXPECT_GT(hi / lo, 1.1);
  SyntheticSequenceRequest clean = Small("low-light-noisy", 0, 3);
  clean.noise_sigma = 0;
  for (const RenderOptions& o : BuildSyntheticSequence(clean).render_options) {
    EXPECT_EQ(o.noise_sigma, 0);
    EXPECT_EQ(o.shot_noise, 0);
  }
}

TEST(SyntheticDomainsTest, BadRequestsAreInputErrorsThatSayWhatToDo) {
  const std::string unknown = ErrorOf(Small("underwater"));
  EXPECT_NE(unknown.find("underwater"), std::string::npos) << unknown;
  for (const auto& d : SyntheticDomains()) {
    EXPECT_NE(unknown.find(d.name), std::string::npos) << "lists " << d.name << ": " << unknown;
  }
  SyntheticSequenceRequest r = Small("indoor-room");
  r.width = 0;
  EXPECT_NE(ErrorOf(r).find("width"), std::string::npos) << ErrorOf(r);
  r = Small("indoor-room");
  r.height = 100000;
  EXPECT_NE(ErrorOf(r).find("height"), std::string::npos) << ErrorOf(r);
  r = Small("indoor-room");
  r.num_views = 0;
  EXPECT_NE(ErrorOf(r).find("views"), std::string::npos) << ErrorOf(r);
  r = Small("indoor-room");
  r.frame_stride = 0;
  EXPECT_NE(ErrorOf(r).find("stride"), std::string::npos) << ErrorOf(r);
  EXPECT_THROW(OrbitPath(OrbitPathConfig{{0, 0, 0}, -1.0}), InputError);
  EXPECT_THROW(RobotPath(RobotPathConfig{}), InputError);  // no waypoints
}

}  // namespace
}  // namespace adaptive_mvs
