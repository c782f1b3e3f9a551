#include "adaptive_mvs/model/sample_tensors.h"

#include <opencv2/imgproc.hpp>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/warping.h"

namespace adaptive_mvs {

torch::Tensor ImageToTensor(const cv::Mat& image) {
  TORCH_CHECK(image.type() == CV_32FC3, "expected a CV_32FC3 image");
  cv::Mat contiguous = image.isContinuous() ? image : image.clone();
  return torch::from_blob(contiguous.data, {image.rows, image.cols, 3}, torch::kFloat)
      .permute({2, 0, 1})
      .clone();
}

cv::Mat MapTensorToMat(const torch::Tensor& map) {
  TORCH_CHECK(map.dim() == 2, "expected an [h,w] map");
  const torch::Tensor c = map.to(torch::kCPU, torch::kFloat).contiguous();
  return cv::Mat(static_cast<int>(c.size(0)), static_cast<int>(c.size(1)), CV_32FC1,
                 const_cast<float*>(c.data_ptr<float>()))
      .clone();
}

MvsInput SampleToInput(const MultiViewSample& sample, int num_sources,
                       const torch::Device& device) {
  const int available = sample.num_sources();
  const int n = num_sources < 0 ? available : num_sources;
  if (n < 1 || n > available) {
    throw InputError(sample.name, "needs " + std::to_string(n) + " source views, the sample has " +
                                      std::to_string(available));
  }
  if (sample.depth_hypotheses.size() < 2) {
    throw InputError(sample.name, "sample has no depth hypotheses");
  }
  const cv::Size size = sample.reference().image.size();
  std::vector<torch::Tensor> images, Ks, Ts;
  for (int v = 0; v <= n; ++v) {
    const ViewData& view = sample.views[v];
    if (view.image.size() != size) {
      throw InputError(view.image_path,
                       "view size differs from the reference's; resize the "
                       "sample (sample_transforms.h) first");
    }
    images.push_back(ImageToTensor(view.image));
    Ks.push_back(IntrinsicsTensor(view.camera, torch::kFloat).squeeze(0));
    Ts.push_back(PoseTensor(view.T_world_cam, torch::kFloat).squeeze(0));
  }
  MvsInput in;
  in.images = torch::stack(images).unsqueeze(0).to(device);
  in.intrinsics = torch::stack(Ks).unsqueeze(0).to(device);
  in.T_world_cam = torch::stack(Ts).unsqueeze(0).to(device);
  in.depth_values = DepthsTensor(sample.depth_hypotheses, torch::kFloat).to(device);
  return in;
}

MvsInput StackInputs(const std::vector<MvsInput>& inputs) {
  TORCH_CHECK(!inputs.empty(), "StackInputs needs at least one input");
  std::vector<torch::Tensor> images, Ks, Ts, Ds;
  for (const auto& in : inputs) {
    images.push_back(in.images);
    Ks.push_back(in.intrinsics);
    Ts.push_back(in.T_world_cam);
    Ds.push_back(in.depth_values);
    TORCH_CHECK(in.cost_volume_views == inputs.front().cost_volume_views,
                "StackInputs: inputs with different cost_volume_views");
  }
  MvsInput out;
  out.cost_volume_views = inputs.front().cost_volume_views;
  out.images = torch::cat(images);
  out.intrinsics = torch::cat(Ks);
  out.T_world_cam = torch::cat(Ts);
  out.depth_values = torch::cat(Ds);
  return out;
}

std::pair<torch::Tensor, torch::Tensor> GroundTruthOnDepthGrid(const MultiViewSample& sample,
                                                               int64_t h, int64_t w,
                                                               const torch::Device& device) {
  if (!sample.has_depth_gt()) return {};
  cv::Mat depth, mask;
  cv::resize(sample.depth_gt, depth, cv::Size(static_cast<int>(w), static_cast<int>(h)), 0, 0,
             cv::INTER_NEAREST);
  if (!sample.mask_gt.empty()) {
    cv::resize(sample.mask_gt, mask, depth.size(), 0, 0, cv::INTER_NEAREST);
  } else {
    mask = cv::Mat(depth.size(), CV_8UC1, cv::Scalar(255));
  }
  // Ground truth coarser than the grid (MVSNet's 1/4-size DTU depths on the refinement's 1/2
  // grid): a grid pixel without a GT sample at its own position would take its neighbour's
  // depth, half a GT pixel away and from the other side of an edge; those are left invalid.
  const int gw = sample.depth_gt.cols, gh = sample.depth_gt.rows;
  if (gw < w || gh < h) {
    mask = mask.clone();
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        if ((gw < w && (static_cast<int64_t>(x) * gw) % w != 0) ||
            (gh < h && (static_cast<int64_t>(y) * gh) % h != 0)) {
          mask.at<uint8_t>(y, x) = 0;
        }
      }
    }
  }
  cv::Mat valid = (depth > 0) & (mask > 0);
  cv::Mat valid_f;
  valid.convertTo(valid_f, CV_32F, 1.0 / 255.0);
  depth = depth.clone();
  torch::Tensor d = torch::from_blob(depth.data, {1, h, w}, torch::kFloat).clone();
  torch::Tensor m = torch::from_blob(valid_f.data, {1, h, w}, torch::kFloat).clone();
  return {d.to(device), m.to(device)};
}

}  // namespace adaptive_mvs
