#pragma once
// Pinhole camera. Pixel centres are at integer coordinates: pixel (0,0) covers [-0.5, 0.5]^2 and
// the image spans [-0.5, width-0.5] x [-0.5, height-0.5]. Sizes are width x height everywhere.

#include <string>

#include "nslslam/core/se3.h"

namespace nsl {

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;

  PinholeCamera() = default;
  PinholeCamera(double fx_, double fy_, double cx_, double cy_, int w, int h)
      : fx(fx_), fy(fy_), cx(cx_), cy(cy_), width(w), height(h) {}

  // Throws nsl::Error naming the bad field (prefixed with `name`, e.g. "rgb.fx"): sizes up to
  // 65536 and kMaxPixels, cx and cy within an image size of the image, fx and fy positive and at
  // most 100 image sizes.
  void Validate(const std::string& name = "camera") const;
  static constexpr int64_t kMaxPixels = int64_t{1} << 27;

  Mat3 K() const;
  // Pixel of a point in this camera's frame (requires p.z() > 0 to be meaningful).
  Vec2 Project(const Vec3& p) const {
    return Vec2(fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy);
  }
  // Point at depth z (along the optical axis, not along the ray) for pixel (u, v).
  Vec3 Backproject(double u, double v, double z) const {
    return Vec3((u - cx) / fx * z, (v - cy) / fy * z, z);
  }
  bool InImage(const Vec2& uv) const {
    return uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < width - 0.5 && uv.y() < height - 0.5;
  }
  // The same optics sampled at another resolution (covers the same field of view); honours the
  // pixel-centre convention: c' = (c + 0.5) * s - 0.5.
  PinholeCamera Scaled(int new_width, int new_height) const;
};

bool operator==(const PinholeCamera& a, const PinholeCamera& b);

}  // namespace nsl
