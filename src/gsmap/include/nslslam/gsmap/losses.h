#pragma once
// Photometric and geometric losses of the mapper, each with its gradient with respect to the
// rendered image: L1, 1 - SSIM (11x11 Gaussian window, sigma 1.5, as 3DGS) and masked depth L1.
// Losses are means over the pixels (and channels) that count.

#include "nslslam/core/image.h"
#include "nslslam/gsmap/gaussians.h"

namespace nsl::gsmap {

// mean |render - target| over pixels and channels; grad (may be null) += d loss / d render.
double L1Loss(const Image<Vec3f>& render, const Image<Vec3f>& target, Image<Vec3f>* grad,
              float weight = 1.0f);
// 1 - mean SSIM over pixels and channels (borders use the valid part of the window, i.e. the
// filter is normalised where it leaves the image); grad (may be null) += weight * d/d render.
double SsimLoss(const Image<Vec3f>& render, const Image<Vec3f>& target, Image<Vec3f>* grad,
                float weight = 1.0f);
// Mean over the pixels with target depth > 0 and rendered alpha A > alpha_min of
// |D / A - target|, where D is the rasterizer's alpha-weighted depth sum (so D / A is the mean
// rendered depth). grad_depth / grad_alpha (may be null) receive weight * d loss / dD and / dA.
double DepthL1Loss(const ImageF32& depth_sum, const ImageF32& alpha, const DepthImage& target,
                   ImageF32* grad_depth, ImageF32* grad_alpha, float weight = 1.0f,
                   float alpha_min = 0.05f);

// PSNR (dB) of a rendering against its target, both in [0, 1]: the rendering is clamped to [0, 1]
// first, and the mean squared error over pixels and channels is floored at 1e-12 (120 dB).
double Psnr(const Image<Vec3f>& render, const Image<Vec3f>& target);

}  // namespace nsl::gsmap
