#include "adaptive_mvs/pipeline/mapping_pipeline.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/pipeline/depth_upsampling.h"
#include "pipeline/pipeline_test_util.h"

namespace adaptive_mvs {
namespace {

namespace fs = std::filesystem;

Frame PosedFrame(double x, double yaw_deg = 0, double stamp = 0) {
  Frame f;
  f.stamp = stamp;
  f.image = cv::Mat(32, 32, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  f.camera = PinholeCamera(30, 30, 15.5, 15.5, 32, 32);
  f.T_world_cam = Eigen::Isometry3d::Identity();
  f.T_world_cam.translation() = Eigen::Vector3d(x, 0, 0);
  f.T_world_cam.linear() =
      Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return f;
}

TEST(KeyframeSelectorTest, TranslationRotationAndInterval) {
  KeyframeSelectorConfig c;
  c.min_translation = 0.05;
  c.min_rotation_deg = 5;
  KeyframeSelector s(c);
  int keyframes = 0;
  for (int i = 0; i <= 20; ++i) keyframes += s.Accept(PosedFrame(0.011 * i)) ? 1 : 0;
  EXPECT_EQ(keyframes, 5);  // every 5th: 0, 0.055, 0.11, 0.165, 0.22
  s.Reset();
  EXPECT_TRUE(s.Accept(PosedFrame(0, 0)));
  EXPECT_FALSE(s.Accept(PosedFrame(0, 4)));
  EXPECT_TRUE(s.Accept(PosedFrame(0, 6)));  // rotation alone
  c.min_interval = 1.0;
  KeyframeSelector t(c);
  EXPECT_TRUE(t.Accept(PosedFrame(0, 0, 0.0)));
  EXPECT_FALSE(t.Accept(PosedFrame(1, 0, 0.5)));  // moved, but too soon
  EXPECT_TRUE(t.Accept(PosedFrame(1, 0, 1.2)));
  c.min_translation = -1;
  EXPECT_THROW(KeyframeSelector{c}, InputError);
}

TEST(SelectNeighboursTest, BaselineLimitsAndOrder) {
  WindowConfig c;
  c.min_baseline = 0.03;
  c.max_baseline = 0.5;
  const PinholeCamera cam(100, 100, 63.5, 47.5, 128, 96);
  PosedView ref{0, cam, Eigen::Isometry3d::Identity()};
  std::vector<PosedView> candidates;
  for (double x : {0.01, 0.1, 0.2, 0.8}) {  // too close, good, good, too far
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation().x() = x;
    candidates.push_back({static_cast<int64_t>(candidates.size() + 1), cam, T});
  }
  const auto chosen = SelectNeighbours(ref, candidates, 4, 2.0, c);
  ASSERT_EQ(chosen.size(), 2u);
  // At 2 m, 0.2 m of baseline is closer to the 5 degree prior than 0.1 m.
  EXPECT_EQ(chosen[0].first, 2);
  EXPECT_EQ(chosen[1].first, 1);
  EXPECT_GT(chosen[0].second, chosen[1].second);
}

TEST(FrameTest, RejectsBadFramesWithReasons) {
  Frame f = PosedFrame(0);
  EXPECT_NO_THROW(f.Check("f"));
  Frame wrong_type = f;
  wrong_type.image = cv::Mat(32, 32, CV_8UC3);
  EXPECT_THROW(wrong_type.Check("f"), InputError);
  Frame wrong_size = f;
  wrong_size.camera = PinholeCamera(30, 30, 15.5, 15.5, 64, 32);
  try {
    wrong_size.Check("f");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("64x32"), std::string::npos) << e.what();
  }
  Frame bad_pose = f;
  bad_pose.T_world_cam.matrix()(0, 0) = 2;
  EXPECT_THROW(bad_pose.Check("f"), InputError);
  Frame nan_pose = f;
  nan_pose.T_world_cam.translation().x() = NAN;
  EXPECT_THROW(nan_pose.Check("f"), InputError);
}

TEST(DepthUpsamplingTest, BilinearOnTheStrideGridAndGuidedEdges) {
  cv::Mat low(4, 4, CV_32FC1);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) low.at<float>(y, x) = 1.0f + x;
  const cv::Mat up = UpsampleBilinear(low, 4);
  ASSERT_EQ(up.cols, 16);
  EXPECT_FLOAT_EQ(up.at<float>(0, 4), 2.0f);  // pixel 4 k is low pixel k
  EXPECT_FLOAT_EQ(up.at<float>(0, 6), 2.5f);
  // An invalid low pixel is left out, not averaged in as 0.
  low.at<float>(0, 2) = 0;
  EXPECT_FLOAT_EQ(UpsampleBilinear(low, 4).at<float>(0, 6), 2.0f);

  // A depth step aligned with a colour edge stays a step with the guide, a ramp without.
  cv::Mat step(8, 8, CV_32FC1), guide(32, 32, CV_32FC3);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) step.at<float>(y, x) = x < 4 ? 1.0f : 3.0f;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x)
      guide.at<cv::Vec3f>(y, x) = x < 14 ? cv::Vec3f(0.1f, 0.1f, 0.1f) : cv::Vec3f(0.9f, 0.9f, 0.9f);
  const cv::Mat guided = UpsampleGuided(step, guide, 4);
  const cv::Mat plain = UpsampleBilinear(step, 4);
  // Output pixel 13 (input pixel 13, dark side) lies between low pixels 3 and 4.
  EXPECT_NEAR(guided.at<float>(4, 13), 1.0f, 0.05f);
  EXPECT_NEAR(plain.at<float>(4, 13), 1.5f, 1e-5f);
  // Output pixel 15 (bright side) between the same two: 2.5 when blurred, 3 when guided.
  EXPECT_NEAR(guided.at<float>(4, 15), 3.0f, 0.05f);
  EXPECT_NEAR(plain.at<float>(4, 15), 2.5f, 1e-5f);
  EXPECT_THROW(UpsampleBilinear(step, 3), InputError);
}

TEST(MappingPipelineConfigTest, ValidationAndYaml) {
  MappingPipelineConfig c;
  c.model_path = "x.pt";
  EXPECT_NO_THROW(c.Validate());
  auto expect_error = [](MappingPipelineConfig bad, const std::string& field) {
    try {
      bad.Validate();
      FAIL() << "no error for " << field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  MappingPipelineConfig b = c;
  b.num_depths = 20;
  expect_error(b, "num_depths");
  b = c;
  b.queue_policy = "lossless";
  expect_error(b, "queue_policy");
  b = c;
  b.adaptation.lr = -1;
  expect_error(b, "adaptation_lr");
  b = c;
  b.output.upsample_factor = 3;
  expect_error(b, "depth_upsample_factor");
  b = c;
  b.model_path.clear();
  expect_error(b, "model_path");

  const fs::path dir = fs::temp_directory_path() / ("amvs_pcfg_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string good = (dir / "good.yaml").string();
  std::ofstream(good) << "adaptation_lr: 2.5e-5\nmax_input_width: 160\nworld_frame: map\n"
                         "depth_upsample: guided\n";
  MappingPipelineConfig y;
  LoadMappingPipelineConfigYaml(good, &y, {"world_frame"});
  EXPECT_DOUBLE_EQ(y.adaptation.lr, 2.5e-5);
  EXPECT_EQ(y.max_input_width, 160);
  EXPECT_EQ(y.output.upsample, "guided");
  try {
    LoadMappingPipelineConfigYaml(good, &y);  // world_frame is not the pipeline's
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("world_frame"), std::string::npos);
  }
  const std::string bad = (dir / "bad.yaml").string();
  std::ofstream(bad) << "inference_neighbours: many\n";
  try {
    LoadMappingPipelineConfigYaml(bad, &y);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("inference_neighbours"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("many"), std::string::npos) << e.what();
  }
  // Every field reads back what it wrote.
  for (const auto& f : MappingPipelineConfigFields()) {
    MappingPipelineConfig d;
    EXPECT_NO_THROW(f.set(d, f.get(d))) << f.name;
  }
  fs::remove_all(dir);
}

TEST(MappingPipelineTest, MissingAndCorruptModelsAreNamed) {
  MappingPipelineConfig c;
  c.model_path = "/nonexistent/weights.pt";
  try {
    MappingPipeline p(c);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/weights.pt"), std::string::npos);
  }
  const fs::path corrupt = fs::temp_directory_path() / ("amvs_corrupt_" + std::to_string(::getpid()) + ".pt");
  std::ofstream(corrupt) << "not a checkpoint";
  c.model_path = corrupt.string();
  try {
    MappingPipeline p(c);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(corrupt.string()), std::string::npos) << e.what();
  }
  fs::remove(corrupt);
}

class PipelineRunTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    frames_ = new std::vector<Frame>(test::RenderFrames("indoor-room", 14, 160, 128));
  }
  static void TearDownTestSuite() { delete frames_; }

  static MappingPipelineConfig Config() {
    MappingPipelineConfig c;
    c.model_path = test::DefaultModelFile();
    c.device = "cpu";
    c.inference_threads = 2;
    c.adaptation.threads = 1;
    c.max_input_width = 160;
    c.max_input_height = 128;
    c.queue_policy = "block";
    c.keyframes.min_translation = 0.03;
    c.keyframes.min_rotation_deg = 3;
    c.inference_queue_size = 2;
    return c;
  }
  static std::vector<Frame>* frames_;
};
std::vector<Frame>* PipelineRunTest::frames_ = nullptr;

TEST_F(PipelineRunTest, InfersPublishesAndGrowsTheMap) {
  MappingPipelineConfig c = Config();
  c.adaptation.enabled = false;
  c.output.upsample_factor = 2;
  MappingPipeline p(c);
  std::mutex m;
  std::vector<KeyframeOutput> outputs;
  p.SetOutputCallback([&](const KeyframeOutput& o) {
    std::lock_guard<std::mutex> lock(m);
    outputs.push_back(o);
  });
  p.Start();
  int keyframes = 0;
  for (const Frame& f : *frames_) keyframes += p.AddFrame(f) ? 1 : 0;
  p.Flush();
  const PipelineStats s = p.stats();
  p.Stop();
  EXPECT_EQ(s.frames_received, static_cast<int64_t>(frames_->size()));
  EXPECT_EQ(s.keyframes, keyframes);
  ASSERT_GE(keyframes, 6);
  // The first keyframe has no neighbour; with "block" nothing is dropped.
  EXPECT_EQ(s.keyframes_dropped, 0);
  EXPECT_EQ(s.inferences + s.keyframes_without_neighbours, keyframes);
  ASSERT_EQ(static_cast<int64_t>(outputs.size()), s.inferences);
  double abs_rel = 0;
  int64_t n = 0;
  for (const auto& o : outputs) {
    EXPECT_EQ(o.depth.cols, 80);  // 160 / 4 * 2
    EXPECT_EQ(o.depth.rows, 64);
    EXPECT_EQ(o.depth.type(), CV_32FC1);
    EXPECT_EQ(o.confidence.size(), o.depth.size());
    EXPECT_EQ(o.camera.width(), 80);
    EXPECT_EQ(o.frame_id, "camera_optical");
    EXPECT_FALSE(o.cloud.empty());
    EXPECT_FALSE(o.neighbour_ids.empty());
    bool stamp_found = false;
    for (const Frame& f : *frames_) stamp_found |= f.stamp == o.stamp;
    EXPECT_TRUE(stamp_found);
    ASSERT_EQ(o.depth_gt.size(), o.depth.size());
    for (int y = 0; y < o.depth.rows; ++y) {
      for (int x = 0; x < o.depth.cols; ++x) {
        const float g = o.depth_gt.at<float>(y, x), d = o.depth.at<float>(y, x);
        if (g > 0 && d > 0) {
          abs_rel += std::fabs(d - g) / g;
          ++n;
        }
      }
    }
    // Cloud points are in the camera frame: in front of it.
    for (const auto& pt : o.cloud.points) ASSERT_GT(pt.z(), 0.f);
  }
  ASSERT_GT(n, 1000);
  abs_rel /= static_cast<double>(n);
  std::cout << "pipeline AbsRel over " << outputs.size() << " keyframes: " << abs_rel << "\n";
  EXPECT_LT(abs_rel, 0.3);
  EXPECT_GT(s.map.voxels, 100u);
  const fs::path ply = fs::temp_directory_path() / ("amvs_map_" + std::to_string(::getpid()) + ".ply");
  p.SaveMap(ply.string());
  EXPECT_GT(fs::file_size(ply), 1000u);
  fs::remove(ply);
  p.ClearMap();
  EXPECT_EQ(p.stats().map.voxels, 0u);
}

TEST_F(PipelineRunTest, BurstIsBoundedAndCountedWhenDropping) {
  MappingPipelineConfig c = Config();
  c.adaptation.enabled = false;
  c.queue_policy = "drop_oldest";
  c.inference_queue_size = 1;
  c.keyframes.min_translation = 0;  // every frame is a keyframe
  c.keyframes.min_rotation_deg = 0;
  MappingPipeline p(c);
  p.Start();
  int max_queued = 0;
  for (int round = 0; round < 2; ++round) {
    for (const Frame& f : *frames_) {
      Frame g = f;
      g.stamp += round * 10.0;
      p.AddFrame(g);  // never waits for the network
      max_queued = std::max(max_queued, p.stats().queued);
    }
  }
  p.Flush();
  const PipelineStats s = p.stats();
  p.Stop();
  EXPECT_LE(max_queued, 1);
  EXPECT_EQ(s.keyframes, 2 * static_cast<int64_t>(frames_->size()));
  EXPECT_GT(s.keyframes_dropped, 0);
  EXPECT_EQ(s.inferences + s.keyframes_dropped + s.keyframes_without_neighbours, s.keyframes);
}

TEST_F(PipelineRunTest, AdaptationChangesTheServedWeightsAndSavesThem) {
  MappingPipelineConfig c = Config();
  c.adaptation.guard = false;  // accept every check: the swap path is what is tested here
  c.adaptation.validate_every = 2;
  c.adaptation.steps_per_keyframe = 2;
  c.adaptation.lr = 1e-4;
  MappingPipeline p(c);
  std::mutex m;
  std::vector<int64_t> versions;
  std::atomic<int> published{0};
  p.SetOutputCallback([&](const KeyframeOutput& o) {
    std::lock_guard<std::mutex> lock(m);
    versions.push_back(o.weights_version);
  });
  p.SetWeightsCallback([&](std::shared_ptr<const WeightSet>) { ++published; });
  p.Start();
  for (size_t i = 0; i < 8; ++i) p.AddFrame(frames_->at(i));
  p.Flush();
  const PipelineStats s = p.stats();
  EXPECT_GE(s.adaptation.steps, 6);
  EXPECT_GT(s.adaptation.accepted_updates, 0);
  EXPECT_EQ(s.adaptation.weights_version, published.load());
  EXPECT_TRUE(std::is_sorted(versions.begin(), versions.end()));
  EXPECT_GT(versions.back(), 0) << "later keyframes are inferred with adapted weights";
  const fs::path out = fs::temp_directory_path() / ("amvs_adapted_" + std::to_string(::getpid()) + ".pt");
  p.SaveWeights(out.string());
  EXPECT_TRUE(fs::exists(out));
  p.SetAdaptationEnabled(false);
  EXPECT_EQ(p.stats().adaptation.state, "paused");
  p.ResetAdaptation();
  EXPECT_EQ(p.stats().adaptation.steps, 0);
  p.Stop();
  fs::remove(out);
}

}  // namespace
}  // namespace adaptive_mvs
