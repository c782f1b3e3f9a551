#include "adaptive_mvs/data/sample_transforms.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

// Reference + one source of w x h, GT depth at gt_w x gt_h whose value encodes its pixel.
MultiViewSample MakeSample(int w, int h, int gt_w, int gt_h, int src_w = 0, int src_h = 0) {
  MultiViewSample s;
  s.name = "test/ref 0";
  for (int v = 0; v < 2; ++v) {
    ViewData view;
    view.id = v;
    const int vw = v == 1 && src_w ? src_w : w, vh = v == 1 && src_h ? src_h : h;
    view.image = cv::Mat(vh, vw, CV_32FC3);
    cv::randu(view.image, 0, 1);
    view.camera = PinholeCamera(0.9 * vw, 0.9 * vw, (vw - 1) / 2.0, (vh - 1) / 2.0, vw, vh);
    s.views.push_back(view);
  }
  s.depth_gt = cv::Mat(gt_h, gt_w, CV_32FC1);
  for (int r = 0; r < gt_h; ++r) {
    for (int c = 0; c < gt_w; ++c) s.depth_gt.at<float>(r, c) = 1000.f * r + c + 1;
  }
  s.mask_gt = cv::Mat(gt_h, gt_w, CV_8UC1, cv::Scalar(255));
  s.depth_hypotheses = {1, 2, 3};
  s.depth_min = 1;
  s.depth_max = 3;
  return s;
}

TEST(ResizeNearestTest, SamplesPixelCentres) {
  cv::Mat m(1, 4, CV_32FC1);
  for (int i = 0; i < 4; ++i) m.at<float>(0, i) = i;
  const cv::Mat half = ResizeNearest(m, 2, 1);
  EXPECT_EQ(half.at<float>(0, 0), 1.f);
  EXPECT_EQ(half.at<float>(0, 1), 3.f);
  const cv::Mat twice = ResizeNearest(m, 8, 1);
  EXPECT_EQ(twice.at<float>(0, 1), 0.f);
  EXPECT_EQ(twice.at<float>(0, 2), 1.f);
  EXPECT_EQ(twice.at<float>(0, 7), 3.f);
}

TEST(SampleTransformsTest, ResizeKeepsProjectionsAndLowResGtRatio) {
  const MultiViewSample s = MakeSample(64, 48, 16, 12);
  const MultiViewSample r = ResizeSample(s, 32, 24);
  ASSERT_EQ(r.views[0].image.size(), cv::Size(32, 24));
  EXPECT_EQ(r.views[1].camera.width(), 32);
  EXPECT_EQ(r.depth_gt.size(), cv::Size(8, 6));
  EXPECT_EQ(r.mask_gt.size(), cv::Size(8, 6));
  // Nearest neighbour: values are copied, not blended.
  EXPECT_EQ(r.depth_gt.at<float>(1, 1), s.depth_gt.at<float>(3, 3));
  const Eigen::Vector3d p(0.3, -0.2, 2.0);
  const Eigen::Vector2d a = s.views[0].camera.Project(p), b = r.views[0].camera.Project(p);
  EXPECT_NEAR(b.x(), (a.x() + 0.5) * 0.5 - 0.5, 1e-9);
  EXPECT_NEAR(b.y(), (a.y() + 0.5) * 0.5 - 0.5, 1e-9);
  EXPECT_EQ(r.depth_hypotheses, s.depth_hypotheses);
  EXPECT_THROW(ResizeSample(s, 0, 10), InputError);
}

TEST(SampleTransformsTest, CropMovesPrincipalPointAndCutsGtOnItsGrid) {
  const MultiViewSample s = MakeSample(64, 48, 16, 12);
  const MultiViewSample c = CropSample(s, 8, 4, 32, 32);
  EXPECT_EQ(c.views[1].image.size(), cv::Size(32, 32));
  EXPECT_DOUBLE_EQ(c.views[0].camera.cx(), s.views[0].camera.cx() - 8);
  EXPECT_DOUBLE_EQ(c.views[0].camera.cy(), s.views[0].camera.cy() - 4);
  EXPECT_EQ(c.views[0].image.at<cv::Vec3f>(0, 0), s.views[0].image.at<cv::Vec3f>(4, 8));
  ASSERT_EQ(c.depth_gt.size(), cv::Size(8, 8));
  EXPECT_EQ(c.depth_gt.at<float>(0, 0), s.depth_gt.at<float>(1, 2));
  try {
    CropSample(s, 3, 4, 32, 32);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("pixel grid"), std::string::npos) << e.what();
  }
  EXPECT_THROW(CropSample(s, 40, 0, 32, 32), InputError);
}

TEST(SampleTransformsTest, NetworkCompatibleScalesThenCropsToMultiples) {
  // Full-resolution GT: just the crop.
  const MultiViewSample a = MakeNetworkCompatible(MakeSample(100, 70, 100, 70));
  EXPECT_EQ(a.views[0].image.size(), cv::Size(96, 64));
  EXPECT_EQ(a.depth_gt.size(), cv::Size(96, 64));
  EXPECT_DOUBLE_EQ(a.views[0].camera.cx(), 49.5 - 2);
  EXPECT_DOUBLE_EQ(a.views[0].camera.cy(), 34.5 - 3);

  // Quarter-resolution GT: offsets stay on its grid.
  const MultiViewSample s = MakeSample(648, 500, 162, 125);
  const MultiViewSample b = MakeNetworkCompatible(s);
  EXPECT_EQ(b.views[1].image.size(), cv::Size(640, 480));
  EXPECT_DOUBLE_EQ(b.views[0].camera.cx(), s.views[0].camera.cx() - 4);
  EXPECT_DOUBLE_EQ(b.views[0].camera.cy(), s.views[0].camera.cy() - 8);
  ASSERT_EQ(b.depth_gt.size(), cv::Size(160, 120));
  EXPECT_EQ(b.depth_gt.at<float>(0, 0), s.depth_gt.at<float>(2, 1));

  // DTU-training-like 640x512 with 160x128 GT, halved.
  NetworkSizeConfig half;
  half.max_width = 320;
  half.max_height = 320;
  const MultiViewSample c = MakeNetworkCompatible(MakeSample(640, 512, 160, 128), half);
  EXPECT_EQ(c.views[0].image.size(), cv::Size(320, 256));
  EXPECT_EQ(c.depth_gt.size(), cv::Size(80, 64));
  EXPECT_NEAR(c.views[0].camera.fx(), 0.9 * 640 * 0.5, 1e-9);

  // Sources of another size are brought to the reference's.
  const MultiViewSample d = MakeNetworkCompatible(MakeSample(128, 96, 128, 96, 200, 150));
  EXPECT_EQ(d.views[1].image.size(), cv::Size(128, 96));
  EXPECT_EQ(d.views[1].camera.width(), 128);
  EXPECT_NEAR(d.views[1].camera.fx(), 0.9 * 200 * 128 / 200.0, 1e-9);

  EXPECT_THROW(MakeNetworkCompatible(MakeSample(20, 20, 20, 20)), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
