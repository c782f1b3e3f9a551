#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/data/frame_sequence_dataset.h"
#include "adaptive_mvs/data/tum_rgbd_dataset.h"
#include "adaptive_mvs/geometry/pose.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

// Stamps near those of the real benchmark (epoch seconds), where a float would lose the
// milliseconds.
constexpr double kT0 = 1305031102.0;
constexpr double kRate = 30;       // colour and depth frames per second
constexpr double kSpeed = 0.3;     // m/s along x: 1 cm per frame
constexpr double kYawRate = 0.05;  // rad/s about the camera's y axis

// Ground-truth motion: the camera looks along +z at a wall 2 m away while it moves and turns.
Eigen::Isometry3d TruePose(double t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(kYawRate * (t - kT0), Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(kSpeed * (t - kT0), 0.01 * std::sin(t - kT0), 0);
  return T;
}

std::string Stamp(double t) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(6) << t;
  return s.str();
}

std::string PoseText(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  std::ostringstream s;
  s << std::setprecision(10) << T.translation().x() << " " << T.translation().y() << " "
    << T.translation().z() << " " << q.x() << " " << q.y() << " " << q.z() << " " << q.w();
  return s.str();
}

double RgbStamp(int i) { return kT0 + i / kRate + 0.001 * (i % 3); }
double DepthStamp(int i) { return RgbStamp(i) + 0.004; }  // the depth comes a little later

class TumDatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = adaptive_mvs::test::MakeScratchDir("amvs_tum_test");
    seq_ = root_ + "/synthetic_sequence";
  }
  void TearDown() override { fs::remove_all(root_); }

  // `frames` 64x48 frames at 30 Hz with their images, rgb.txt listed out of order, comments,
  // a colour image with no depth near it and a pair after the end of the ground truth; 100 Hz
  // ground truth with its samples offset from the image stamps.
  void WriteSequence(int frames) {
    fs::create_directories(seq_ + "/rgb");
    fs::create_directories(seq_ + "/depth");
    std::ofstream rgb(seq_ + "/rgb.txt"), depth(seq_ + "/depth.txt");
    rgb << "# color images\n# file: 'synthetic.bag'\n# timestamp filename\n";
    depth << "# depth maps\n# timestamp filename\n\n";
    std::vector<std::string> rgb_lines;
    for (int i = 0; i < frames; ++i) {
      const std::string rgb_file = "rgb/" + Stamp(RgbStamp(i)) + ".png";
      const std::string depth_file = "depth/" + Stamp(DepthStamp(i)) + ".png";
      cv::imwrite(seq_ + "/" + rgb_file, cv::Mat(48, 64, CV_8UC3, cv::Scalar(20, 100 + i, 200)));
      cv::Mat d(48, 64, CV_16UC1, cv::Scalar(10000));  // 2 m at 5000 per metre
      d.col(0).setTo(0);                               // invalid
      d.at<uint16_t>(5, 5) = 12345;                    // 2.469 m
      cv::imwrite(seq_ + "/" + depth_file, d);
      rgb_lines.push_back(Stamp(RgbStamp(i)) + " " + rgb_file);
      depth << Stamp(DepthStamp(i)) << " " << depth_file << "\n";
      rgb_paths_.push_back(seq_ + "/" + rgb_file);
      depth_paths_.push_back(seq_ + "/" + depth_file);
    }
    std::swap(rgb_lines[3], rgb_lines[7]);  // unsorted
    for (const auto& l : rgb_lines) rgb << l << "\n";
    const double end = RgbStamp(frames - 1) + 0.02;
    rgb << Stamp(end + 5) << " rgb/lonely.png\n";  // no depth within 0.02 s
    rgb << Stamp(end + 9) << " rgb/late.png\n";    // after the ground truth
    depth << Stamp(end + 9.001) << " depth/late.png\n";
    std::ofstream gt(seq_ + "/groundtruth.txt");
    gt << "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n";
    for (double t = kT0 - 0.0973; t < end; t += 0.01) {
      gt << Stamp(t) << " " << PoseText(TruePose(t)) << "\n";
    }
  }

  DatasetConfig SmallConfig() const {
    DatasetConfig c;
    c.num_sources = 1;
    c.rgbd.reference_stride = 10;
    c.rgbd.color_fx = c.rgbd.color_fy = 50;
    c.rgbd.color_cx = 31.5;
    c.rgbd.color_cy = 23.5;
    return c;
  }

  std::string root_, seq_;
  std::vector<std::string> rgb_paths_, depth_paths_;
};

void ExpectInputError(const std::function<void()>& f, const std::vector<std::string>& parts) {
  try {
    f();
    FAIL() << "no InputError; expected one with " << parts.front();
  } catch (const InputError& e) {
    for (const auto& p : parts) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  }
}

TEST_F(TumDatasetTest, MatchesInterpolatesCountsAndScalesDepth) {
  WriteSequence(40);
  fs::remove(rgb_paths_[5]);
  fs::remove(rgb_paths_[6]);
  fs::remove(depth_paths_[9]);
  const auto ds = OpenDataset("auto", seq_, SmallConfig());
  EXPECT_EQ(ds->format(), "tum");
  EXPECT_NE(ds->detection().find("rgb.txt"), std::string::npos) << ds->detection();
  const auto& tum = dynamic_cast<const TumRgbdDataset&>(*ds);
  const TumRgbdDataset::IndexCounts& n = tum.counts();
  EXPECT_EQ(n.listed, 42u);
  EXPECT_EQ(n.no_depth, 1u);
  EXPECT_EQ(n.no_pose, 1u);
  EXPECT_EQ(n.numbered, 40u);
  EXPECT_EQ(n.files_missing, 3u);
  // Numbers follow time, missing files leave holes.
  std::vector<int> expected_ids;
  for (int i = 0; i < 40; ++i) {
    if (i != 5 && i != 6 && i != 9) expected_ids.push_back(i);
  }
  EXPECT_EQ(tum.frame_ids(), expected_ids);
  ASSERT_EQ(ds->skipped().size(), 3u);
  EXPECT_NE(ds->skipped()[0].find("1 of 42 listed colour images"), std::string::npos);
  EXPECT_NE(ds->skipped()[0].find("lonely.png"), std::string::npos) << ds->skipped()[0];
  EXPECT_NE(ds->skipped()[1].find("outside the ground truth"), std::string::npos)
      << ds->skipped()[1];
  EXPECT_NE(ds->skipped()[2].find("skipped 3 of 40 frames: image files missing"), std::string::npos)
      << ds->skipped()[2];
  EXPECT_NE(ds->Describe().find("3 of 40 frames: image files missing"), std::string::npos)
      << ds->Describe();
  EXPECT_NE(ds->Describe().find("matched by stamp"), std::string::npos);

  ASSERT_EQ(ds->size(), 4u);  // every 10th used frame: numbers 0, 13, 23, 33
  EXPECT_EQ(ds->SampleName(1), "synthetic_sequence/ref 13");
  const MultiViewSample s = ds->Load(1);
  ASSERT_EQ(s.num_sources(), 1);
  EXPECT_EQ(s.views[0].image_path, rgb_paths_[13]);
  EXPECT_LE(std::abs(s.views[1].id - 13), 40);
  // Poses at the colour stamps, between the 100 Hz samples: interpolated, not the nearest.
  for (const ViewData& v : s.views) {
    const Eigen::Isometry3d truth = TruePose(RgbStamp(v.id));
    EXPECT_LT((v.T_world_cam.translation() - truth.translation()).norm(), 2e-6) << v.id;
    EXPECT_LT(RotationAngle(RelativePose(truth, v.T_world_cam)), 1e-6) << v.id;
  }
  ASSERT_TRUE(s.has_depth_gt());
  EXPECT_EQ(s.depth_gt.size(), cv::Size(64, 48));
  EXPECT_FLOAT_EQ(s.depth_gt.at<float>(20, 20), 2.0f);
  EXPECT_FLOAT_EQ(s.depth_gt.at<float>(5, 5), 12345 / 5000.0f);
  EXPECT_EQ(s.depth_gt.at<float>(20, 0), 0.f);
  EXPECT_EQ(s.mask_gt.at<uint8_t>(20, 0), 0);
  EXPECT_LT(s.depth_min, 2.0);
  EXPECT_GT(s.depth_max, 2.0);
  EXPECT_LT(s.depth_max, 3.0);
  EXPECT_DOUBLE_EQ(s.views[0].camera.fx(), 50);
  EXPECT_NE(ds->Describe().find("as given"), std::string::npos);
}

TEST_F(TumDatasetTest, FrameRangeAndTolerances) {
  WriteSequence(30);
  DatasetConfig c = SmallConfig();
  c.rgbd.first_frame = 4;
  c.rgbd.last_frame = 20;
  c.rgbd.frame_stride = 2;
  c.rgbd.reference_stride = 3;
  TumRgbdDataset ds(seq_, c);
  EXPECT_EQ(ds.frame_ids(), (std::vector<int>{4, 6, 8, 10, 12, 14, 16, 18, 20}));
  EXPECT_EQ(ds.size(), 3u);  // 4, 10, 16
  EXPECT_EQ(ds.Load(1).views[0].id, 10);
  // Depth 4 ms after the colour: a 3 ms tolerance pairs nothing.
  c.tum.max_depth_gap = 0.003;
  ExpectInputError([&] { TumRgbdDataset d(seq_, c); },
                   {seq_, "no usable frame", "31 of 32 listed colour images"});
  // Samples 10 ms apart are at most 5 ms from a stamp: 4 ms refuses about a fifth of them.
  c = SmallConfig();
  c.tum.max_pose_gap = 0.004;
  TumRgbdDataset strict(seq_, c);
  EXPECT_GT(strict.counts().no_pose, 2u);
  EXPECT_LT(strict.counts().no_pose, 15u);
  EXPECT_NE(strict.skipped()[1].find("nearest ground-truth sample"), std::string::npos)
      << strict.skipped()[1];
}

TEST_F(TumDatasetTest, AssociatedFileAndItsPoses) {
  WriteSequence(24);
  fs::remove(depth_paths_[2]);
  // Pairs frame i's colour with frame i's depth for every second frame only; its poses are
  // those of ground-truth samples 3 ms away, which groundtruth.txt then refines.
  std::ofstream assoc(seq_ + "/associated.txt");
  for (int i = 0; i < 24; i += 2) {
    const double t_gt = RgbStamp(i) + 0.003;
    assoc << Stamp(t_gt) << " " << PoseText(TruePose(t_gt)) << " " << Stamp(RgbStamp(i)) << " rgb/"
          << Stamp(RgbStamp(i)) << ".png " << Stamp(DepthStamp(i)) << " depth/"
          << Stamp(DepthStamp(i)) << ".png\n";
  }
  assoc.close();
  DatasetConfig c = SmallConfig();
  c.rgbd.reference_stride = 4;
  {
    TumRgbdDataset ds(seq_, c);
    EXPECT_EQ(ds.counts().listed, 12u);
    EXPECT_EQ(ds.counts().files_missing, 1u);
    ASSERT_EQ(ds.frame_ids().size(), 11u);
    EXPECT_EQ(ds.frame_ids().front(), 0);  // numbers count pairs of associated.txt
    EXPECT_EQ(ds.frame_ids()[1], 2);       // pair 1 (frame 2) lost its depth image
    const MultiViewSample s = ds.Load(1);  // references: pairs 0, 5, 9
    EXPECT_EQ(s.views[0].image_path, rgb_paths_[10]);
    const Eigen::Isometry3d truth = TruePose(RgbStamp(10));
    EXPECT_LT((s.views[0].T_world_cam.translation() - truth.translation()).norm(), 2e-6);
    EXPECT_NE(ds.Describe().find("associated.txt"), std::string::npos);
    EXPECT_NE(ds.Describe().find("interpolated"), std::string::npos);
  }
  // Without groundtruth.txt the associated poses are taken as they are.
  fs::remove(seq_ + "/groundtruth.txt");
  fs::remove(seq_ + "/rgb.txt");
  const auto ds = OpenDataset("auto", seq_, c);
  EXPECT_EQ(ds->format(), "tum");
  const MultiViewSample s = ds->Load(1);
  const Eigen::Isometry3d given = TruePose(RgbStamp(10) + 0.003);
  EXPECT_LT((s.views[0].T_world_cam.translation() - given.translation()).norm(), 1e-8);
  EXPECT_NE(ds->Describe().find("as they are"), std::string::npos);
}

TEST_F(TumDatasetTest, IntrinsicsFromTheCameraName) {
  EXPECT_EQ(TumCameraNumber("rgbd_dataset_freiburg3_teddy"), 3);
  EXPECT_EQ(TumCameraNumber("tum-fr3-teddy"), 3);
  EXPECT_EQ(TumCameraNumber("FR1"), 1);
  EXPECT_EQ(TumCameraNumber("freiburg2_pioneer_360"), 2);
  EXPECT_EQ(TumCameraNumber("# file: 'rgbd_dataset_freiburg1_xyz.bag'"), 1);
  EXPECT_EQ(TumCameraNumber("frame3"), 0);
  EXPECT_EQ(TumCameraNumber("fr12"), 0);
  EXPECT_EQ(TumCameraNumber("fr1_vs_fr2"), 0);  // two cameras: no guess
  EXPECT_EQ(TumColorIntrinsics(2), Eigen::Vector4d(520.9, 521.0, 325.1, 249.7));

  WriteSequence(12);
  DatasetConfig c = SmallConfig();
  c.rgbd.color_fx = c.rgbd.color_fy = c.rgbd.color_cx = c.rgbd.color_cy = 0;
  // Nothing names the camera.
  ExpectInputError([&] { TumRgbdDataset d(seq_, c); }, {"freiburg1, 2 or 3", "--color-intrinsics"});
  // The folder name does, but the images are not the benchmark's 640x480.
  const std::string fr2 = root_ + "/rgbd_dataset_freiburg2_desk";
  fs::rename(seq_, fr2);
  ExpectInputError([&] { TumRgbdDataset d(fr2, c); }, {"64x48", "640x480"});
  // At 640x480 it is used, and Describe() says which and why.
  std::ifstream list(fr2 + "/rgb.txt");
  for (std::string line; std::getline(list, line);) {
    if (line.empty() || line[0] == '#') continue;
    const std::string file = fr2 + "/" + line.substr(line.find(' ') + 1);
    if (fs::exists(file)) cv::imwrite(file, cv::Mat(480, 640, CV_8UC3, cv::Scalar(9, 9, 9)));
  }
  c.rgbd.reference_stride = 6;
  c.depth_min = 0.5;  // depth 64x48 would not match the colour: no GT loaded here
  c.depth_max = 4;
  c.rgbd.scene_depth = 2;
  c.load_depth_gt = false;
  TumRgbdDataset ds(fr2, c);
  EXPECT_DOUBLE_EQ(ds.color_camera().fx(), 520.9);
  EXPECT_DOUBLE_EQ(ds.color_camera().cy(), 249.7);
  EXPECT_NE(ds.Describe().find("freiburg2, from the folder name"), std::string::npos)
      << ds.Describe();
  EXPECT_NE(ds.Describe().find("lens distortion not corrected"), std::string::npos);
}

TEST_F(TumDatasetTest, MalformedLinesNameFileAndLine) {
  WriteSequence(12);
  const std::string gt = seq_ + "/groundtruth.txt";
  const std::string rgb = seq_ + "/rgb.txt";
  const DatasetConfig c = SmallConfig();
  auto append = [](const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::app) << text;
  };
  auto lines = [](const std::string& path) {
    std::ifstream in(path);
    int n = 0;
    for (std::string l; std::getline(in, l);) ++n;
    return n;
  };
  const std::string gt_text = [&] {
    std::ifstream in(gt);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }();
  // Appends `line` to groundtruth.txt, expects an error naming that line and `parts`, restores.
  auto expect_gt_error = [&](const std::string& line, std::vector<std::string> parts) {
    append(gt, line + "\n");
    parts.push_back(gt + ":" + std::to_string(lines(gt)));
    ExpectInputError([&] { TumRgbdDataset d(seq_, c); }, parts);
    std::ofstream(gt) << gt_text;
  };
  expect_gt_error(Stamp(kT0 + 50) + " 1 2 3 0 0 0", {"8 numbers"});
  expect_gt_error(Stamp(kT0 + 50) + " 1 2 nan 0 0 0 1", {"tz", "'nan'"});
  expect_gt_error(Stamp(kT0 + 50) + " 1 2 3 0 0 0.2 0.9", {"norm 0.92"});
  expect_gt_error("1305031x03.5 1 2 3 0 0 0 1", {"timestamp", "'1305031x03.5'"});
  append(rgb, Stamp(kT0 + 60) + " rgb/a.png rgb/b.png\n");
  ExpectInputError([&] { TumRgbdDataset d(seq_, c); },
                   {rgb + ":" + std::to_string(lines(rgb)), "'timestamp filename'"});
  const std::string assoc = seq_ + "/associated.txt";
  std::ofstream(assoc) << "# comment\n" << Stamp(kT0) << " rgb/x.png " << Stamp(kT0) << "\n";
  ExpectInputError([&] { TumRgbdDataset d(seq_, c); }, {assoc + ":2", "found 3 fields"});
  fs::remove(seq_ + "/depth.txt");
  fs::remove(assoc);
  ExpectInputError([&] { TumRgbdDataset d(seq_, c); }, {seq_, "rgb.txt and depth.txt"});
}

// ICL-NUIM's TUM-format copy: associations.txt lists depth first, the ground truth is
// traj0.gt.freiburg with frame numbers as stamps, and its fy is negative.
TEST_F(TumDatasetTest, IclNuimLayoutFlipsTheMirroredAxis) {
  const std::string icl = root_ + "/office_traj0";
  fs::create_directories(icl + "/rgb");
  fs::create_directories(icl + "/depth");
  std::ofstream assoc(icl + "/associations.txt"), gt(icl + "/traj0.gt.freiburg");
  std::vector<Eigen::Isometry3d> truth;
  for (int i = 1; i <= 30; ++i) {
    cv::imwrite(icl + "/rgb/" + std::to_string(i) + ".png",
                cv::Mat(480, 640, CV_8UC3, cv::Scalar(10, 20 + i, 30)));
    cv::imwrite(icl + "/depth/" + std::to_string(i) + ".png",
                cv::Mat(480, 640, CV_16UC1, cv::Scalar(10000)));
    assoc << i << " depth/" << i << ".png " << i << " rgb/" << i << ".png\n";
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        Eigen::AngleAxisd(0.01 * i, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.02 * i, 0.3 + 0.01 * i, -2.5);
    truth.push_back(T);
    if (i > 1) gt << i << " " << PoseText(T) << "\n";  // frame 1 has no pose, as in the data
  }
  assoc.close();
  gt.close();
  DatasetConfig c;
  c.num_sources = 1;
  c.rgbd.reference_stride = 5;
  const auto ds = OpenDataset("auto", icl, c);
  EXPECT_EQ(ds->format(), "tum");
  EXPECT_NE(ds->Describe().find("ICL-NUIM"), std::string::npos) << ds->Describe();
  EXPECT_NE(ds->Describe().find("traj0.gt.freiburg"), std::string::npos);
  const MultiViewSample s = ds->Load(0);
  const ViewData& ref = s.views[0];
  EXPECT_EQ(ref.image_path, icl + "/rgb/2.png");  // frame 1: no pose
  EXPECT_DOUBLE_EQ(ref.camera.fx(), 481.2);
  EXPECT_DOUBLE_EQ(ref.camera.fy(), 480.0);
  // Every world point projects where the given camera (fy < 0) puts it, once the world is
  // flipped with the camera.
  const Eigen::Isometry3d& given = truth[1];
  const Eigen::Vector3d S(1, -1, 1);
  EXPECT_NEAR(ref.T_world_cam.linear().determinant(), 1.0, 1e-9);
  for (const Eigen::Vector3d& X : {Eigen::Vector3d(0.4, -0.2, 1.0), Eigen::Vector3d(-1, 0.7, 3)}) {
    const Eigen::Vector3d q = given.inverse() * X;
    const double u = 481.2 * q.x() / q.z() + 319.5, v = -480.0 * q.y() / q.z() + 239.5;
    const Eigen::Vector3d q2 = ref.T_world_cam.inverse() * Eigen::Vector3d(S.cwiseProduct(X));
    EXPECT_NEAR(ref.camera.fx() * q2.x() / q2.z() + ref.camera.cx(), u, 1e-6);
    EXPECT_NEAR(ref.camera.fy() * q2.y() / q2.z() + ref.camera.cy(), v, 1e-6);
    EXPECT_NEAR(q2.z(), q.z(), 1e-9);  // depth unchanged
  }
  // Named explicitly, and with fy < 0 given as colour intrinsics: the same camera.
  DatasetConfig named = c;
  named.tum.camera = "icl-nuim";
  EXPECT_TRUE(
      OpenDataset("tum", icl, named)->Load(0).views[0].T_world_cam.isApprox(ref.T_world_cam));
  DatasetConfig given_k = c;
  given_k.rgbd.color_fx = 481.2;
  given_k.rgbd.color_fy = -480;
  given_k.rgbd.color_cx = 319.5;
  given_k.rgbd.color_cy = 239.5;
  EXPECT_TRUE(
      OpenDataset("tum", icl, given_k)->Load(0).views[0].T_world_cam.isApprox(ref.T_world_cam));
  // Its images are not distorted: undistort is refused, saying why.
  DatasetConfig undistort = c;
  undistort.tum.undistort = true;
  ExpectInputError([&] { OpenDataset("tum", icl, undistort); }, {"undistort", "not known"});
  DatasetConfig unknown = c;
  unknown.tum.camera = "kinect";
  ExpectInputError([&] { OpenDataset("tum", icl, unknown); }, {"kinect", "icl-nuim"});
}

TEST(TumUndistortTest, MapsFollowTheLensModel) {
  const PinholeCamera camera(517.3, 516.5, 318.6, 255.3, 640, 480);
  cv::Mat mx, my;
  MakeUndistortMaps(camera, Eigen::Matrix<double, 5, 1>::Zero(), &mx, &my);
  EXPECT_FLOAT_EQ(mx.at<float>(100, 200), 200.f);  // no distortion: the identity
  EXPECT_FLOAT_EQ(my.at<float>(100, 200), 100.f);
  MakeUndistortMaps(camera, TumColorDistortion(1), &mx, &my);
  // fr1's k1 > 0: the lens pushes pixels outwards, most at the corners, none at the centre.
  EXPECT_NEAR(mx.at<float>(255, 319), 319.0, 0.05);
  EXPECT_GT(std::abs(mx.at<float>(0, 0) - 0.0), 5.0);
  EXPECT_LT(mx.at<float>(0, 0), 0.f);
  EXPECT_GT(mx.at<float>(470, 630), 630.f);
  // A point of the undistorted image, pushed through OpenCV-style distortion by hand.
  const double x = (600 - 318.6) / 517.3, y = (50 - 255.3) / 516.5, r2 = x * x + y * y;
  const auto d = TumColorDistortion(1);
  const double radial = 1 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
  EXPECT_NEAR(mx.at<float>(50, 600),
              517.3 * (x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x)) + 318.6, 1e-3);
}

TEST_F(TumDatasetTest, UndistortRemapsColourAndDepthTogether) {
  const std::string fr1 = root_ + "/rgbd_dataset_freiburg1_test";
  fs::create_directories(fr1 + "/rgb");
  fs::create_directories(fr1 + "/depth");
  std::ofstream rgb(fr1 + "/rgb.txt"), depth(fr1 + "/depth.txt"), gt(fr1 + "/groundtruth.txt");
  for (int i = 0; i < 12; ++i) {
    cv::Mat image(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
    cv::rectangle(image, cv::Rect(500, 60, 40, 40), cv::Scalar(255, 255, 255), cv::FILLED);
    cv::Mat d(480, 640, CV_16UC1, cv::Scalar(10000));
    d(cv::Rect(500, 60, 40, 40)).setTo(5000);  // the square is 1 m away, the rest 2 m
    cv::imwrite(fr1 + "/rgb/" + Stamp(RgbStamp(i)) + ".png", image);
    cv::imwrite(fr1 + "/depth/" + Stamp(RgbStamp(i)) + ".png", d);
    rgb << Stamp(RgbStamp(i)) << " rgb/" << Stamp(RgbStamp(i)) << ".png\n";
    depth << Stamp(RgbStamp(i)) << " depth/" << Stamp(RgbStamp(i)) << ".png\n";
  }
  for (double t = kT0 - 0.05; t < RgbStamp(11) + 0.05; t += 0.01) {
    gt << Stamp(t) << " " << PoseText(TruePose(t)) << "\n";
  }
  rgb.close();
  depth.close();
  gt.close();
  DatasetConfig c;
  c.num_sources = 1;
  c.rgbd.reference_stride = 4;
  c.tum.undistort = true;
  TumRgbdDataset ds(fr1, c);
  EXPECT_NE(ds.intrinsics_source().find("undistorted"), std::string::npos);
  const MultiViewSample s = ds.Load(0);
  // The square moved towards the centre (the lens had pushed it out), colour and depth alike.
  const cv::Mat& image = s.views[0].image;
  const cv::Mat& gt_depth = s.depth_gt;
  int moved = 0, agree = 0, inside = 0;
  for (int v = 0; v < 480; v += 2) {
    for (int u = 0; u < 640; u += 2) {
      const bool white = image.at<cv::Vec3f>(v, u)[0] > 0.5f;
      const bool near = std::abs(gt_depth.at<float>(v, u) - 1.f) < 1e-3f;
      const bool was = u >= 500 && u < 540 && v >= 60 && v < 100;
      inside += white;
      agree += white == near;
      moved += white != was;
    }
  }
  EXPECT_GT(inside, 50);
  EXPECT_GT(agree, 240 * 320 - 20);  // edges: bilinear colour beside nearest depth
  EXPECT_GT(moved, 40);
  // Without undistort the published K is used and the distortion named as ignored.
  c.tum.undistort = false;
  TumRgbdDataset raw(fr1, c);
  EXPECT_NE(raw.intrinsics_source().find("not corrected"), std::string::npos);
  EXPECT_TRUE(cv::norm(raw.Load(0).depth_gt(cv::Rect(500, 60, 40, 40)) - 1.0f) < 1e-3);
  c.tum.camera = "ros-default";
  EXPECT_DOUBLE_EQ(TumRgbdDataset(fr1, c).color_camera().fx(), 525.0);
}

TEST_F(TumDatasetTest, ParallaxWindowChoosesNeighbours) {
  WriteSequence(60);  // 1 cm per frame at 2 m: 0.29 degrees per frame
  DatasetConfig c = SmallConfig();
  c.rgbd.max_frame_gap = 59;
  c.rgbd.reference_stride = 20;
  c.rgbd.min_parallax_deg = 5;
  c.rgbd.max_parallax_deg = 10;
  TumRgbdDataset ds(seq_, c);
  ASSERT_GT(ds.size(), 0u);
  for (size_t i = 0; i < ds.size(); ++i) {
    const MultiViewSample s = ds.Load(i);
    const Eigen::Vector3d point = s.views[0].T_world_cam * Eigen::Vector3d(0, 0, 2);
    const Eigen::Vector3d a = s.views[0].T_world_cam.translation() - point;
    const Eigen::Vector3d b = s.views[1].T_world_cam.translation() - point;
    const double angle = std::acos(a.dot(b) / (a.norm() * b.norm())) * 180 / M_PI;
    EXPECT_GE(angle, 5.0) << s.name;
    EXPECT_LE(angle, 10.0) << s.name;
  }
  EXPECT_NE(ds.Describe().find("parallax of 5..10 degrees"), std::string::npos);
  // A window nothing reaches: every reference is skipped, and the error says why.
  c.rgbd.min_parallax_deg = 60;
  c.rgbd.max_parallax_deg = 70;
  ExpectInputError([&] { TumRgbdDataset(seq_, c); }, {"parallax of 60..70"});
  c.rgbd.max_parallax_deg = 50;
  ExpectInputError([&] { c.Validate(); }, {"parallax"});
}

TEST(DepthEdgesTest, EdgePixelsAndTheirNeighboursGoInvalid) {
  cv::Mat depth(20, 20, CV_32FC1, cv::Scalar(2.f));
  depth(cv::Rect(10, 0, 10, 20)).setTo(4.f);  // a step between columns 9 and 10
  depth.at<float>(15, 3) = 2.05f;             // a 2.5 % bump: not an edge
  cv::Mat kept = depth.clone();
  InvalidateDepthEdges(kept, 0);
  EXPECT_EQ(cv::norm(kept - depth), 0);
  InvalidateDepthEdges(kept, 0.05);
  for (int r = 0; r < 20; ++r) {
    for (int c2 = 0; c2 < 20; ++c2) {
      const bool gone = c2 >= 8 && c2 <= 11;
      EXPECT_EQ(kept.at<float>(r, c2) == 0.f, gone) << r << "," << c2;
    }
  }
  EXPECT_FLOAT_EQ(kept.at<float>(15, 3), 2.05f);
}

TEST(TumInterpolationTest, HalfwayBetweenTwoSamplesAndGaps) {
  Eigen::Isometry3d a = Eigen::Isometry3d::Identity(), b = Eigen::Isometry3d::Identity();
  a.translation() = Eigen::Vector3d(1, 2, 3);
  b.translation() = Eigen::Vector3d(2, 2, 5);
  b.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const std::vector<TumPoseSample> traj = {{10.00, a}, {10.02, b}, {11.00, b}};
  Eigen::Isometry3d T;
  std::string why;
  ASSERT_TRUE(InterpolateTumPose(traj, 10.01, 0.05, &T, &why)) << why;
  EXPECT_LT((T.translation() - Eigen::Vector3d(1.5, 2, 4)).norm(), 1e-9);
  EXPECT_NEAR(RotationAngle(T), 0.2, 1e-9);
  EXPECT_NEAR(RotationAngle(RelativePose(T, b)), 0.2, 1e-9);     // about the same axis
  ASSERT_TRUE(InterpolateTumPose(traj, 10.00, 0.05, &T, &why));  // on a sample
  EXPECT_LT((T.translation() - a.translation()).norm(), 1e-12);
  ASSERT_TRUE(InterpolateTumPose(traj, 11.00, 0.05, &T, &why));  // the last one
  EXPECT_FALSE(InterpolateTumPose(traj, 10.5, 0.05, &T, &why));  // 0.48 s from any sample
  EXPECT_NE(why.find("0.48"), std::string::npos) << why;
  EXPECT_FALSE(InterpolateTumPose(traj, 9.999, 0.05, &T, &why));  // before the span
  EXPECT_NE(why.find("outside"), std::string::npos) << why;
  EXPECT_FALSE(InterpolateTumPose(traj, 11.001, 0.05, &T, &why));  // after it
  EXPECT_FALSE(InterpolateTumPose({}, 10, 0.05, &T, &why));
}

// ../shared/data/tum-fr3-teddy, when present: an excerpt whose lists name the whole sequence.
TEST(TumSharedDataTest, TeddyExcerptSkipsTheMissingFrames) {
  const char* env = std::getenv("AMVS_SHARED_DATA");
  const std::string dir = env ? std::string(env) + "/tum-fr3-teddy" : "";
  if (dir.empty() || !fs::is_directory(dir)) {
    GTEST_SKIP() << "TUM excerpt not found (AMVS_SHARED_DATA=" << (env ? env : "<unset>")
                 << "); skipping the real-data checks";
  }
  DatasetConfig config;
  config.num_sources = 2;
  config.rgbd.reference_stride = 40;
  const auto ds = OpenDataset("auto", dir, config);
  EXPECT_EQ(ds->format(), "tum");
  const auto& tum = dynamic_cast<const TumRgbdDataset&>(*ds);
  EXPECT_EQ(tum.counts().listed, 2323u);  // lines of associated.txt
  EXPECT_EQ(tum.counts().no_pose, 1u);    // the first colour stamp precedes the ground truth
  EXPECT_EQ(tum.counts().files_missing, 2134u);
  EXPECT_EQ(tum.frame_ids().size(), 188u);
  EXPECT_NE(ds->Describe().find("2134 of 2322 frames: image files missing"), std::string::npos)
      << ds->Describe();
  EXPECT_NE(ds->Describe().find("freiburg3"), std::string::npos);
  EXPECT_DOUBLE_EQ(tum.color_camera().fx(), 535.4);
  EXPECT_DOUBLE_EQ(tum.color_camera().cy(), 247.6);
  ASSERT_EQ(ds->size(), 5u);  // references 0, 40, 80, 120, 160
  const MultiViewSample s = ds->Load(2);
  ASSERT_EQ(s.num_sources(), 2);
  EXPECT_EQ(s.reference().image.size(), cv::Size(640, 480));
  ASSERT_EQ(s.depth_gt.size(), cv::Size(640, 480));
  double lo = 0, hi = 0;
  cv::minMaxLoc(s.depth_gt, &lo, &hi, nullptr, nullptr, s.mask_gt);
  EXPECT_GT(lo, 0.3);   // a table top seen from about a metre
  EXPECT_LT(hi, 10.0);  // values / 5000, not / 1000
  EXPECT_GT(cv::countNonZero(s.mask_gt), 0.5 * 640 * 480);
  EXPECT_GT(s.depth_min, 0.2);
  EXPECT_LT(s.depth_min, lo * 1.2);
  EXPECT_GT(s.depth_max, hi * 0.7);  // the 99th percentile of the far wall, +10 %
  EXPECT_LT(s.depth_max, 10.0);
  for (int k = 1; k <= 2; ++k) {
    const double baseline = Baseline(s.views[0].T_world_cam, s.views[k].T_world_cam);
    EXPECT_GT(baseline, 0.03) << s.views[k].id;  // neighbours with parallax, not the next frame
    EXPECT_LT(baseline, 0.6) << s.views[k].id;
  }
}

}  // namespace
}  // namespace adaptive_mvs
