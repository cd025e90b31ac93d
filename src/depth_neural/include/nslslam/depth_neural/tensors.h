#pragma once
// Images <-> tensors for the neural decoder, and the resampling both inference and training use,
// so that the network sees in training exactly what it sees at inference.

#include <torch/torch.h>

#include "nslslam/core/image.h"
#include "nslslam/depth/neural_options.h"
#include "nslslam/depth/stereo_geometry.h"

namespace nsl::neural {

// [1,1,H,W] float: grey levels / 255, or the values as they are.
torch::Tensor ToTensor(const ImageU8& image);
torch::Tensor ToTensor(const ImageF32& image);
// [1,1,H,W] (or [H,W]) -> an image of its size.
void FromTensor(const torch::Tensor& t, ImageF32* image);

// The side `n` scaled by `scale`, rounded, at least 1.
int64_t ScaledSide(int64_t n, double scale);
// Area-averaged image at `scale` (the identity at 1).
torch::Tensor ScaleImage(const torch::Tensor& image, double scale);
// A disparity map of the full image -> at `scale`: each low-resolution pixel takes the nearest
// full-resolution sample (0 stays invalid) and the values scale with the pixels.
torch::Tensor ScaleDisparity(const torch::Tensor& disparity, double scale);
// Pads the right and bottom by replicating the edge, to sides that are multiples of `multiple`.
torch::Tensor PadToMultiple(const torch::Tensor& image, int multiple);
// Bilinear resampling of [B,C,h,w] to [B,C,height,width] (pixel centres aligned: align_corners
// false); the identity when the size is already that.
torch::Tensor ResizeBilinear(const torch::Tensor& x, int64_t height, int64_t width);

// Left pixel x matches the right image at x - d, so the first d columns have no match at all;
// training leaves them out, so neither the disparity nor the confidence means anything there, and
// the network answers with d <= x (too far). Their true disparity is that of the pixels just to
// their right: a pixel is kept when x - max(d over [x, x + kBorderWindow]) >= 0.
inline constexpr int kBorderWindow = 32;
torch::Tensor MatchInsideRightImage(const torch::Tensor& disparity);
// The pixels whose 3x3 neighbourhood spans at most `step` px of disparity (all when step is 0).
torch::Tensor AwayFromEdges(const torch::Tensor& disparity, double step);

// The pixels the decoder keeps: confident (>= options.min_confidence), a disparity other than the
// invalid 0, a depth within [options.min_depth, options.max_depth] under `geometry`, a match
// inside the right image (MatchInsideRightImage) and no depth edge within 3x3 (AwayFromEdges).
torch::Tensor KeptPixels(const torch::Tensor& disparity, const torch::Tensor& confidence,
                         const depth::StereoGeometry& geometry,
                         const depth::NeuralOptions& options);

}  // namespace nsl::neural
