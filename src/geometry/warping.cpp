#include "adaptive_mvs/geometry/warping.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

namespace adaptive_mvs {
namespace {

// Pixel-centre coordinates [3, H*W] (u, v, 1) of an HxW map.
at::Tensor PixelGrid(int64_t height, int64_t width, const at::TensorOptions& options) {
  const at::Tensor v = at::arange(height, options).view({height, 1}).expand({height, width});
  const at::Tensor u = at::arange(width, options).view({1, width}).expand({height, width});
  return at::stack({u.reshape(-1), v.reshape(-1), at::ones({height * width}, options)}, 0);
}

void CheckCameras(const at::Tensor& K_ref, const at::Tensor& K_src, const at::Tensor& T,
                  int64_t batch) {
  TORCH_CHECK(
      K_ref.dim() == 3 && K_ref.size(0) == batch && K_ref.size(1) == 3 && K_ref.size(2) == 3,
      "K_ref must be [B,3,3] with B=", batch, ", got ", K_ref.sizes());
  TORCH_CHECK(
      K_src.dim() == 3 && K_src.size(0) == batch && K_src.size(1) == 3 && K_src.size(2) == 3,
      "K_src must be [B,3,3] with B=", batch, ", got ", K_src.sizes());
  TORCH_CHECK(T.dim() == 3 && T.size(0) == batch && T.size(1) == 4 && T.size(2) == 4,
              "T_src_ref must be [B,4,4] with B=", batch, ", got ", T.sizes());
}

// Source pixel coordinates [B,3,N] -> normalised sampling grid [B,N,2] for align_corners=true
// and the mask of points in front of the camera and inside the image.
std::pair<at::Tensor, at::Tensor> ToSamplingGrid(const at::Tensor& p_src, int64_t src_height,
                                                 int64_t src_width) {
  constexpr double kMinDepth = 1e-6;
  const at::Tensor z = p_src.select(1, 2);
  const at::Tensor in_front = z > kMinDepth;
  // Points behind the camera are pushed far outside so that zero padding samples nothing;
  // clamping z keeps the division (and its gradient) finite.
  const at::Tensor z_safe = at::where(in_front, z, at::full_like(z, kMinDepth));
  const at::Tensor u = p_src.select(1, 0) / z_safe;
  const at::Tensor v = p_src.select(1, 1) / z_safe;
  const double half_w = std::max<double>(src_width - 1, 1) / 2.0;
  const double half_h = std::max<double>(src_height - 1, 1) / 2.0;
  at::Tensor gx = u / half_w - 1.0;
  at::Tensor gy = v / half_h - 1.0;
  const at::Tensor inside =
      in_front & (u >= 0) & (u <= src_width - 1) & (v >= 0) & (v <= src_height - 1);
  const at::Tensor far = at::full_like(gx, -4.0);
  gx = at::where(in_front, gx, far);
  gy = at::where(in_front, gy, far);
  return {at::stack({gx, gy}, -1), inside};
}

}  // namespace

at::Tensor PlaneSweepWarp(const at::Tensor& src_features, const at::Tensor& K_ref,
                          const at::Tensor& K_src, const at::Tensor& T_src_ref,
                          const at::Tensor& depths, int64_t ref_height, int64_t ref_width) {
  TORCH_CHECK(src_features.dim() == 4, "src_features must be [B,C,H,W], got ",
              src_features.sizes());
  const int64_t B = src_features.size(0), C = src_features.size(1);
  const int64_t Hs = src_features.size(2), Ws = src_features.size(3);
  CheckCameras(K_ref, K_src, T_src_ref, B);
  TORCH_CHECK((depths.dim() == 2 || depths.dim() == 4) && depths.size(0) == B,
              "depths must be [B,D] or [B,D,H,W], got ", depths.sizes());
  const int64_t D = depths.size(1);
  const int64_t H = ref_height, W = ref_width;
  if (depths.dim() == 4) {
    TORCH_CHECK(depths.size(2) == H && depths.size(3) == W, "per-pixel depths must be [B,D,", H,
                ",", W, "], got ", depths.sizes());
  }
  // Geometry in the cameras' precision (fp32 even when the features are fp16).
  const auto options = K_ref.options();
  // x_src ~ K_src (R K_ref^-1 p d + t) = d * (A p) + b with A = K_src R K_ref^-1, b = K_src t:
  // the rotated rays are computed once and only scaled per plane.
  const at::Tensor R = T_src_ref.slice(1, 0, 3).slice(2, 0, 3);
  const at::Tensor t = T_src_ref.slice(1, 0, 3).slice(2, 3, 4);                  // [B,3,1]
  const at::Tensor A = at::matmul(at::matmul(K_src, R), at::inverse(K_ref));     // [B,3,3]
  const at::Tensor b = at::matmul(K_src, t);                                     // [B,3,1]
  const at::Tensor rays = at::matmul(A, PixelGrid(H, W, options).unsqueeze(0));  // [B,3,HW]
  at::Tensor depth_view;
  if (depths.dim() == 2) {
    depth_view = depths.view({B, 1, D, 1});
  } else {
    depth_view = depths.reshape({B, 1, D, H * W});
  }
  const at::Tensor p_src =
      (rays.unsqueeze(2) * depth_view + b.unsqueeze(3)).view({B, 3, D * H * W});  // [B,3,DHW]
  const auto grid_inside = ToSamplingGrid(p_src, Hs, Ws);
  const at::Tensor grid = grid_inside.first.view({B, D * H, W, 2}).to(src_features.scalar_type());
  // grid_sampler(input, grid, interpolation=bilinear(0), padding=zeros(0), align_corners)
  const at::Tensor warped = at::grid_sampler(src_features, grid, 0, 0, true);  // [B,C,DH,W]
  return warped.view({B, C, D, H, W});
}

InverseWarpResult InverseWarp(const at::Tensor& src_image, const at::Tensor& depth_ref,
                              const at::Tensor& K_ref, const at::Tensor& K_src,
                              const at::Tensor& T_src_ref) {
  TORCH_CHECK(src_image.dim() == 4, "src_image must be [B,C,H,W], got ", src_image.sizes());
  TORCH_CHECK(
      depth_ref.dim() == 4 && depth_ref.size(1) == 1 && depth_ref.size(0) == src_image.size(0),
      "depth_ref must be [B,1,H,W] with the batch of src_image, got ", depth_ref.sizes());
  const int64_t B = src_image.size(0);
  const int64_t Hs = src_image.size(2), Ws = src_image.size(3);
  const int64_t H = depth_ref.size(2), W = depth_ref.size(3);
  CheckCameras(K_ref, K_src, T_src_ref, B);
  const auto options = K_ref.options();
  const at::Tensor R = T_src_ref.slice(1, 0, 3).slice(2, 0, 3);
  const at::Tensor t = T_src_ref.slice(1, 0, 3).slice(2, 3, 4);
  const at::Tensor A = at::matmul(at::matmul(K_src, R), at::inverse(K_ref));
  const at::Tensor b = at::matmul(K_src, t);
  const at::Tensor rays = at::matmul(A, PixelGrid(H, W, options).unsqueeze(0));  // [B,3,HW]
  const at::Tensor p_src =
      rays * depth_ref.view({B, 1, H * W}).to(options.dtype()) + b;  // [B,3,HW]
  const auto grid_inside = ToSamplingGrid(p_src, Hs, Ws);
  const at::Tensor grid = grid_inside.first.view({B, H, W, 2}).to(src_image.scalar_type());
  InverseWarpResult result;
  result.warped = at::grid_sampler(src_image, grid, 0, 0, true);  // [B,C,H,W]
  result.in_image = grid_inside.second.view({B, 1, H, W}).to(depth_ref.scalar_type());
  return result;
}

at::Tensor ScaledIntrinsics(const at::Tensor& K, double factor) {
  at::Tensor scaled = K.clone();
  scaled.narrow(-2, 0, 2).mul_(factor);
  return scaled;
}

at::Tensor IntrinsicsTensor(const PinholeCamera& camera, at::ScalarType dtype) {
  const Eigen::Matrix3d K = camera.K();
  at::Tensor t = at::empty({1, 3, 3}, at::TensorOptions().dtype(at::kDouble));
  auto a = t.accessor<double, 3>();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) a[0][r][c] = K(r, c);
  }
  return t.to(dtype);
}

at::Tensor PoseTensor(const Eigen::Isometry3d& T, at::ScalarType dtype) {
  const Eigen::Matrix4d M = T.matrix();
  at::Tensor t = at::empty({1, 4, 4}, at::TensorOptions().dtype(at::kDouble));
  auto a = t.accessor<double, 3>();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) a[0][r][c] = M(r, c);
  }
  return t.to(dtype);
}

at::Tensor DepthsTensor(const std::vector<double>& depths, at::ScalarType dtype) {
  at::Tensor t =
      at::empty({1, static_cast<int64_t>(depths.size())}, at::TensorOptions().dtype(at::kDouble));
  auto a = t.accessor<double, 2>();
  for (size_t i = 0; i < depths.size(); ++i) a[0][i] = depths[i];
  return t.to(dtype);
}

}  // namespace adaptive_mvs
