// MultiViewSample (OpenCV images, Eigen poses) -> network input tensors.
#pragma once

#include <torch/types.h>

#include "adaptive_mvs/data/multi_view_sample.h"
#include "adaptive_mvs/model/mvs_net.h"

namespace adaptive_mvs {

// [1,V,...] tensors of the reference and its first `num_sources` sources (all when < 0) on
// `device`. Throws InputError if the sample has fewer sources, no depth hypotheses, or views
// of different sizes.
MvsInput SampleToInput(const MultiViewSample& sample, int num_sources, const torch::Device& device);

// Concatenates inputs of equal shape along the batch dimension.
MvsInput StackInputs(const std::vector<MvsInput>& inputs);

// CV_32FC3 [H,W,3] -> [3,H,W] float tensor (copied).
torch::Tensor ImageToTensor(const cv::Mat& image);
// [h,w] tensor (any device, floating type) -> CV_32FC1 (copied): depth and confidence maps.
cv::Mat MapTensorToMat(const torch::Tensor& map);

// Ground truth of the sample resampled (nearest) to the depth grid h x w: depth [1,h,w] and
// mask [1,h,w] (1 = valid). Undefined tensors when the sample has no ground truth. Nearest, not
// averaged, so that no depth is made up between a foreground and a background; where the GT is
// coarser than the grid, only grid pixels on a GT sample are valid.
std::pair<torch::Tensor, torch::Tensor> GroundTruthOnDepthGrid(const MultiViewSample& sample,
                                                               int64_t h, int64_t w,
                                                               const torch::Device& device);

}  // namespace adaptive_mvs
