#include "adaptive_mvs/fusion/incremental_map.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <map>
#include <thread>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

// Keyframe k: a 20 x 20 grid of points at x = 10 k (its own voxels), coloured k.
PointCloud Keyframe(int k) {
  PointCloud c;
  for (int i = 0; i < 20; ++i) {
    for (int j = 0; j < 20; ++j) {
      c.points.emplace_back(10.f * k + 0.05f * i + 0.025f, 0.05f * j + 0.025f, 0.025f);
      c.colors.push_back({static_cast<uint8_t>(k), 0, 0});
      c.confidence.push_back(1.f);
    }
  }
  return c;
}

IncrementalMapConfig SmallVoxels() {
  IncrementalMapConfig config;
  config.voxel_size = 0.05;
  return config;
}

TEST(IncrementalMapTest, AveragesWithinAVoxel) {
  IncrementalMap map(SmallVoxels());
  PointCloud c;
  c.points = {Eigen::Vector3f(0.01f, 0.01f, 0.01f), Eigen::Vector3f(0.03f, 0.03f, 0.03f)};
  c.colors = {Rgb8{0, 100, 200}, Rgb8{100, 200, 0}};
  c.confidence = {0.5f, 1.f};
  map.IntegratePoints(c, Eigen::Vector3d::Zero());
  const PointCloud s = map.SnapshotPoints();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_NEAR(s.points[0].x(), 0.02f, 1e-6);
  EXPECT_EQ(s.colors[0], (Rgb8{50, 150, 100}));
  EXPECT_FLOAT_EQ(s.confidence[0], 0.75f);
  EXPECT_EQ(s.num_views[0], 2);
  const auto pcl_cloud = map.Snapshot();
  ASSERT_EQ(pcl_cloud->size(), 1u);
  EXPECT_EQ((*pcl_cloud)[0].g, 150);
}

TEST(IncrementalMapTest, RespectsMaxVoxelsAndRadius) {
  IncrementalMapConfig config = SmallVoxels();
  config.max_voxels = 1000;
  IncrementalMap map(config);
  for (int k = 0; k < 10; ++k) {
    map.IntegratePoints(Keyframe(k), Eigen::Vector3d(10.0 * k, 0, 0));
    EXPECT_LE(map.stats().voxels, 1000u);
  }
  const IncrementalMapStats s = map.stats();
  EXPECT_EQ(s.points_integrated, 4000);
  EXPECT_EQ(s.evicted_by_count, 4000 - static_cast<long long>(s.voxels));
  // The oldest keyframes went first: the newest one is complete.
  std::map<int, int> per_keyframe;
  for (const Rgb8& c : map.SnapshotPoints().colors) ++per_keyframe[c[0]];
  EXPECT_EQ(per_keyframe[9], 400);
  EXPECT_EQ(per_keyframe.count(0), 0u);

  IncrementalMapConfig radius = SmallVoxels();
  radius.max_radius = 15;
  IncrementalMap local(radius);
  for (int k = 0; k < 5; ++k) local.IntegratePoints(Keyframe(k), Eigen::Vector3d(10.0 * k, 0, 0));
  for (const auto& p : local.SnapshotPoints().points) {
    EXPECT_LE((p - Eigen::Vector3f(40, 0, 0)).norm(), 15.f);
  }
  EXPECT_GT(local.stats().evicted_by_radius, 0);
}

TEST(IncrementalMapTest, SnapshotsAreConsistentWhileAnotherThreadIntegrates) {
  IncrementalMap map(SmallVoxels());
  constexpr int kKeyframes = 200;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (int k = 0; k < kKeyframes; ++k) map.IntegratePoints(Keyframe(k % 250), {10.0 * k, 0, 0});
    done = true;
  });
  int snapshots = 0;
  size_t last = 0;
  while (!done || snapshots < 3) {
    const PointCloud s = map.SnapshotPoints();
    std::map<int, int> per_keyframe;
    for (const Rgb8& c : s.colors) ++per_keyframe[c[0]];
    // Whole keyframes only, and a prefix of them.
    for (const auto& [k, n] : per_keyframe) EXPECT_EQ(n, 400) << "keyframe " << k << " torn";
    if (!per_keyframe.empty())
      EXPECT_EQ(per_keyframe.rbegin()->first + 1, static_cast<int>(per_keyframe.size()));
    EXPECT_GE(s.size(), last);
    last = s.size();
    ++snapshots;
  }
  writer.join();
  EXPECT_EQ(map.stats().voxels, 200u * 400u);
}

TEST(IncrementalMapTest, IntegratesDepthViewsAndSavesPly) {
  // Two views of a fronto-parallel plane at z = 2 seen from cameras 0.1 apart.
  DepthView a, b;
  a.camera = b.camera = PinholeCamera(50, 50, 31.5, 23.5, 64, 48);
  a.depth = cv::Mat(48, 64, CV_32FC1, cv::Scalar(2.f));
  b.depth = a.depth.clone();
  b.T_world_cam.translation() = Eigen::Vector3d(0.1, 0, 0);
  b.id = 1;
  IncrementalMap map;
  const IntegrationResult r = map.Integrate(a, {&b});
  EXPECT_EQ(r.valid_pixels, 64 * 48);
  EXPECT_GT(r.kept_pixels, 64 * 48 / 2);  // the part b also sees
  EXPECT_LT(r.kept_pixels, 64 * 48);
  const PointCloud s = map.SnapshotPoints();
  ASSERT_GT(s.size(), 0u);
  for (const auto& p : s.points) EXPECT_NEAR(p.z(), 2.f, 0.011f);

  const fs::path dir = test::TestScratchDir("map");
  map.SavePly((dir / "map.ply").string());
  EXPECT_EQ(ReadPly((dir / "map.ply").string()).size(), s.size());
  fs::remove_all(dir);

  // Mismatched sizes are rejected before the map changes.
  DepthView bad = a;
  bad.confidence = cv::Mat(10, 10, CV_32FC1, cv::Scalar(1.f));
  EXPECT_THROW(map.Integrate(bad, {&b}), InputError);
  EXPECT_EQ(map.stats().voxels, s.size());
}

TEST(IncrementalMapTest, ConfigValidation) {
  IncrementalMapConfig c;
  c.voxel_size = 0;
  EXPECT_THROW(IncrementalMap{c}, InputError);
  c = {};
  c.max_radius = -1;
  EXPECT_THROW(IncrementalMap{c}, InputError);
  c = {};
  c.consistency.max_relative_depth = 0;
  EXPECT_THROW(c.Validate(), InputError);
  EXPECT_NO_THROW(IncrementalMapConfig{}.Validate());
  // Each error names the field as the pipeline's table (config/default.yaml) calls it.
  const auto message = [](const IncrementalMapConfig& config) -> std::string {
    try {
      config.Validate();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_EQ(message(c).rfind("map_max_relative_depth: must be > 0", 0), 0) << message(c);
  c = {};
  c.voxel_size = -1;
  EXPECT_EQ(message(c).rfind("map_voxel_size: must be > 0", 0), 0) << message(c);
  c = {};
  c.consistency.num_threads = -1;  // not a map_* field: its own table's name
  EXPECT_EQ(message(c).rfind("num_threads: must be >= 0", 0), 0) << message(c);
}

}  // namespace
}  // namespace adaptive_mvs
