#include "adaptive_mvs/eval/plane_sweep_stereo.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core/utility.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/depth_hypotheses.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

// Mean |d - g| / g over pixels with both, and the fraction of GT pixels that got a depth.
std::pair<double, double> AbsRel(const cv::Mat& depth, const cv::Mat& gt) {
  double sum = 0;
  long long n = 0, total = 0;
  for (int y = 0; y < gt.rows; ++y) {
    for (int x = 0; x < gt.cols; ++x) {
      const float g = gt.at<float>(y, x), d = depth.at<float>(y, x);
      if (!(g > 0)) continue;
      ++total;
      if (!(d > 0)) continue;
      sum += std::fabs(d - g) / g;
      ++n;
    }
  }
  return {n ? sum / n : 1e9, total ? static_cast<double>(n) / total : 0};
}

TEST(PlaneSweepStereoTest, ZnccAndSadRecoverRenderedDepthFarBetterThanAConstant) {
  const std::vector<Frame> frames = test::RenderFrames("indoor-room", 7, 160, 128);
  MultiViewSample s;
  s.name = "indoor";
  for (int i : {3, 1, 5, 0, 6}) {
    ViewData v;
    v.image = frames[i].image;
    v.camera = frames[i].camera;
    v.T_world_cam = frames[i].T_world_cam;
    s.views.push_back(v);
  }
  s.depth_hypotheses = SampleDepthHypotheses(0.3, 20, 128, DepthSampling::kUniformInverseDepth);
  const cv::Mat& gt = frames[3].depth_gt;
  ASSERT_FALSE(gt.empty());
  // A constant guess at the true median depth: what "no stereo at all" scores.
  std::vector<float> g;
  for (auto it = gt.begin<float>(); it != gt.end<float>(); ++it)
    if (*it > 0) g.push_back(*it);
  std::nth_element(g.begin(), g.begin() + g.size() / 2, g.end());
  const cv::Mat constant(gt.size(), CV_32FC1, cv::Scalar(g[g.size() / 2]));
  const double floor = AbsRel(constant, gt).first;

  PlaneSweepConfig c;
  // The thread count it runs with is its own: OpenCV's process-wide setting is given back.
  const int threads_before = cv::getNumThreads();
  c.num_threads = threads_before == 1 ? 2 : 1;
  const PlaneSweepResult zncc = PlaneSweepStereo(s, c);
  EXPECT_EQ(cv::getNumThreads(), threads_before);
  ASSERT_EQ(zncc.depth.size(), gt.size());
  const auto [zncc_err, zncc_cover] = AbsRel(zncc.depth, gt);
  c.cost = MatchingCost::kSad;
  const PlaneSweepResult sad = PlaneSweepStereo(s, c);
  const auto [sad_err, sad_cover] = AbsRel(sad.depth, gt);
  std::cout << "AbsRel: zncc " << zncc_err << " (" << zncc_cover * 100 << " % covered), sad "
            << sad_err << " (" << sad_cover * 100 << " %), constant median " << floor << "\n";
  EXPECT_LT(zncc_err, 0.5 * floor);
  EXPECT_LT(sad_err, 0.7 * floor);
  EXPECT_GT(zncc_cover, 0.5);
  for (auto it = zncc.confidence.begin<float>(); it != zncc.confidence.end<float>(); ++it) {
    ASSERT_TRUE(*it >= 0 && *it <= 1);
  }

  PlaneSweepConfig bad;
  bad.window = 4;
  EXPECT_THROW(PlaneSweepStereo(s, bad), InputError);
  bad.window = 201;  // larger than the 160x128 image: no pixel could be matched
  try {
    PlaneSweepStereo(s, bad);
    FAIL() << "a window larger than the image gave depth";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("too large for the 160x128 image"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ParseMatchingCost("census", "--method"), InputError);
  MultiViewSample alone = s;
  alone.views.resize(1);
  EXPECT_THROW(PlaneSweepStereo(alone, PlaneSweepConfig{}), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
