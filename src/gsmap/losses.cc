#include "nslslam/gsmap/losses.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "nslslam/core/error.h"

namespace nsl::gsmap {
namespace {

constexpr int kRadius = 5;  // 11 taps
constexpr float kSigma = 1.5f;
constexpr float kC1 = 0.01f * 0.01f, kC2 = 0.03f * 0.03f;

struct Kernel {
  float w[2 * kRadius + 1];
  Kernel() {
    float sum = 0;
    for (int i = -kRadius; i <= kRadius; ++i) sum += w[i + kRadius] = std::exp(-0.5f * i * i / (kSigma * kSigma));
    for (float& v : w) v /= sum;
  }
};

// Separable Gaussian filter with zero padding (not normalised at the borders).
ImageF32 Filter(const ImageF32& in) {
  static const Kernel k;
  const int W = in.width(), H = in.height();
  ImageF32 tmp(W, H, 0.0f), out(W, H, 0.0f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      float s = 0;
      for (int i = -kRadius; i <= kRadius; ++i) {
        const int xx = x + i;
        if (xx >= 0 && xx < W) s += k.w[i + kRadius] * in(xx, y);
      }
      tmp(x, y) = s;
    }
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      float s = 0;
      for (int i = -kRadius; i <= kRadius; ++i) {
        const int yy = y + i;
        if (yy >= 0 && yy < H) s += k.w[i + kRadius] * tmp(x, yy);
      }
      out(x, y) = s;
    }
  return out;
}

ImageF32 Channel(const Image<Vec3f>& img, int c) {
  ImageF32 out(img.width(), img.height());
  for (size_t i = 0; i < img.size(); ++i) out.data()[i] = img.data()[i][c];
  return out;
}

}  // namespace

double L1Loss(const Image<Vec3f>& render, const Image<Vec3f>& target, Image<Vec3f>* grad,
              float weight) {
  Require(render.SameSize(target) && !render.empty(), "L1 loss: image sizes differ or are empty");
  Require(grad == nullptr || grad->SameSize(render), "L1 loss: gradient image has the wrong size");
  const double n = 3.0 * static_cast<double>(render.size());
  double sum = 0;
  const float g = static_cast<float>(weight / n);
  for (size_t i = 0; i < render.size(); ++i) {
    const Vec3f d = render.data()[i] - target.data()[i];
    sum += d.cwiseAbs().sum();
    if (grad) {
      for (int c = 0; c < 3; ++c) grad->data()[i][c] += d[c] > 0 ? g : (d[c] < 0 ? -g : 0.0f);
    }
  }
  return sum / n;
}

double SsimLoss(const Image<Vec3f>& render, const Image<Vec3f>& target, Image<Vec3f>* grad,
                float weight) {
  Require(render.SameSize(target) && !render.empty(), "SSIM loss: image sizes differ or are empty");
  Require(grad == nullptr || grad->SameSize(render), "SSIM loss: gradient image has the wrong size");
  const int W = render.width(), H = render.height();
  const size_t n = render.size();
  const ImageF32 z = Filter(ImageF32(W, H, 1.0f));  // border normaliser
  double ssim_sum = 0;
  const float dl_ds = -weight / static_cast<float>(3 * n);
  for (int c = 0; c < 3; ++c) {
    const ImageF32 x = Channel(render, c), y = Channel(target, c);
    ImageF32 xx(W, H), yy(W, H), xy(W, H);
    for (size_t i = 0; i < n; ++i) {
      xx.data()[i] = x.data()[i] * x.data()[i];
      yy.data()[i] = y.data()[i] * y.data()[i];
      xy.data()[i] = x.data()[i] * y.data()[i];
    }
    const ImageF32 fx = Filter(x), fy = Filter(y), fxx = Filter(xx), fyy = Filter(yy),
                   fxy = Filter(xy);
    ImageF32 h1(W, H), h2(W, H), h3(W, H);
    for (size_t i = 0; i < n; ++i) {
      const float zi = z.data()[i];
      const float mx = fx.data()[i] / zi, my = fy.data()[i] / zi;
      const float sxx = fxx.data()[i] / zi - mx * mx, syy = fyy.data()[i] / zi - my * my;
      const float sxy = fxy.data()[i] / zi - mx * my;
      const float a1 = 2 * mx * my + kC1, a2 = 2 * sxy + kC2;
      const float b1 = mx * mx + my * my + kC1, b2 = sxx + syy + kC2;
      const float s = a1 * a2 / (b1 * b2);
      ssim_sum += s;
      if (!grad) continue;
      const float inv = 1.0f / (b1 * b2);
      const float ds_dmx = a2 * inv * 2 * my - a1 * inv * 2 * my - s / b1 * 2 * mx + s / b2 * 2 * mx;
      const float ds_dmxx = -s / b2;
      const float ds_dmxy = 2 * a1 * inv;
      // Divided by the normaliser: the transpose of the normalised filter.
      h1.data()[i] = dl_ds * ds_dmx / zi;
      h2.data()[i] = dl_ds * ds_dmxx / zi;
      h3.data()[i] = dl_ds * ds_dmxy / zi;
    }
    if (!grad) continue;
    const ImageF32 g1 = Filter(h1), g2 = Filter(h2), g3 = Filter(h3);
    for (size_t i = 0; i < n; ++i) {
      grad->data()[i][c] += g1.data()[i] + 2 * x.data()[i] * g2.data()[i] + y.data()[i] * g3.data()[i];
    }
  }
  return 1.0 - ssim_sum / (3.0 * static_cast<double>(n));
}

double DepthL1Loss(const ImageF32& depth_sum, const ImageF32& alpha, const DepthImage& target,
                   ImageF32* grad_depth, ImageF32* grad_alpha, float weight, float alpha_min) {
  Require(depth_sum.SameSize(alpha) && depth_sum.SameSize(target),
          "depth loss: image sizes differ");
  Require((grad_depth == nullptr || grad_depth->SameSize(target)) &&
              (grad_alpha == nullptr || grad_alpha->SameSize(target)),
          "depth loss: gradient images have the wrong size");
  size_t count = 0;
  for (size_t i = 0; i < target.size(); ++i) {
    count += target.data()[i] > 0 && alpha.data()[i] > alpha_min;
  }
  if (count == 0) return 0.0;
  double sum = 0;
  const float g = weight / static_cast<float>(count);
  for (size_t i = 0; i < target.size(); ++i) {
    const float t = target.data()[i], a = alpha.data()[i];
    if (!(t > 0 && a > alpha_min)) continue;
    const float r = depth_sum.data()[i] / a;
    const float d = r - t;
    sum += std::abs(d);
    const float sgn = d > 0 ? 1.0f : (d < 0 ? -1.0f : 0.0f);
    if (grad_depth) grad_depth->data()[i] += g * sgn / a;
    if (grad_alpha) grad_alpha->data()[i] += -g * sgn * r / a;
  }
  return sum / static_cast<double>(count);
}

double Psnr(const Image<Vec3f>& render, const Image<Vec3f>& target) {
  Require(render.SameSize(target) && render.size() > 0, "psnr: image sizes differ or are empty");
  double se = 0;
  for (size_t k = 0; k < render.size(); ++k)
    se += (render.data()[k].cwiseMax(0.0f).cwiseMin(1.0f) - target.data()[k]).squaredNorm();
  const double mse = se / (3.0 * static_cast<double>(render.size()));
  return 10.0 * std::log10(1.0 / std::max(mse, 1e-12));
}

}  // namespace nsl::gsmap
