#include "nslslam/depth_neural/tensors.h"

#include <cmath>
#include <cstring>

#include "nslslam/core/error.h"

namespace nsl::neural {

namespace F = torch::nn::functional;

torch::Tensor ToTensor(const ImageU8& image) {
  Require(!image.empty(), "neural: empty image");
  torch::Tensor t = torch::from_blob(const_cast<uint8_t*>(image.data()),
                                     {1, 1, image.height(), image.width()}, torch::kUInt8);
  return t.to(torch::kFloat32) / 255.0;
}

torch::Tensor ToTensor(const ImageF32& image) {
  Require(!image.empty(), "neural: empty image");
  return torch::from_blob(const_cast<float*>(image.data()), {1, 1, image.height(), image.width()},
                          torch::kFloat32)
      .clone();
}

void FromTensor(const torch::Tensor& t, ImageF32* image) {
  const torch::Tensor c = t.to(torch::kFloat32).contiguous();
  const int64_t h = c.size(c.dim() - 2), w = c.size(c.dim() - 1);
  Require(c.numel() == h * w, "neural: a tensor of ", c.numel(), " values is not one image");
  image->Reset(static_cast<int>(w), static_cast<int>(h));
  std::memcpy(image->data(), c.data_ptr<float>(), sizeof(float) * static_cast<size_t>(h * w));
}

int64_t ScaledSide(int64_t n, double scale) {
  return std::max<int64_t>(1, std::llround(static_cast<double>(n) * scale));
}

torch::Tensor ScaleImage(const torch::Tensor& image, double scale) {
  if (scale == 1.0) return image;
  const std::vector<int64_t> size = {ScaledSide(image.size(2), scale),
                                     ScaledSide(image.size(3), scale)};
  return F::interpolate(image, F::InterpolateFuncOptions().size(size).mode(torch::kArea));
}

torch::Tensor ScaleDisparity(const torch::Tensor& disparity, double scale) {
  if (scale == 1.0) return disparity;
  const std::vector<int64_t> size = {ScaledSide(disparity.size(2), scale),
                                     ScaledSide(disparity.size(3), scale)};
  return F::interpolate(disparity, F::InterpolateFuncOptions().size(size).mode(torch::kNearest)) *
         scale;
}

torch::Tensor PadToMultiple(const torch::Tensor& image, int multiple) {
  const int64_t h = image.size(2), w = image.size(3);
  const int64_t ph = (multiple - h % multiple) % multiple,
                pw = (multiple - w % multiple) % multiple;
  if (ph == 0 && pw == 0) return image;
  return F::pad(image, F::PadFuncOptions({0, pw, 0, ph}).mode(torch::kReplicate));
}

torch::Tensor ResizeBilinear(const torch::Tensor& x, int64_t height, int64_t width) {
  if (x.size(2) == height && x.size(3) == width) return x;
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{height, width})
                               .mode(torch::kBilinear)
                               .align_corners(false));
}

torch::Tensor KeptPixels(const torch::Tensor& disparity, const torch::Tensor& confidence,
                         const depth::StereoGeometry& geometry,
                         const depth::NeuralOptions& options) {
  // The depth range as a disparity range.
  const double d_min = geometry.Disparity(options.max_depth);
  const double d_max = geometry.Disparity(options.min_depth);
  return (confidence >= options.min_confidence) & (disparity >= d_min) & (disparity <= d_max) &
         (disparity != 0) & MatchInsideRightImage(disparity) &
         AwayFromEdges(disparity, options.edge_step);
}

torch::Tensor AwayFromEdges(const torch::Tensor& disparity, double step) {
  if (step <= 0) return torch::ones_like(disparity, torch::kBool);
  const auto pool = F::MaxPool2dFuncOptions(3).stride(1).padding(1);
  const torch::Tensor range = F::max_pool2d(disparity, pool) + F::max_pool2d(-disparity, pool);
  return range <= step;
}

torch::Tensor MatchInsideRightImage(const torch::Tensor& disparity) {
  // The largest disparity over [x, x + kBorderWindow] of each row (zeros beyond the right edge).
  const torch::Tensor padded = F::pad(disparity, F::PadFuncOptions({0, kBorderWindow, 0, 0}));
  const torch::Tensor right_max =
      F::max_pool2d(padded, F::MaxPool2dFuncOptions({1, kBorderWindow + 1}).stride(1));
  const torch::Tensor x = torch::arange(disparity.size(3), disparity.options()).view({1, 1, 1, -1});
  return x - right_max >= 0;
}

}  // namespace nsl::neural
