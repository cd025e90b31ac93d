#include "nslslam/core/camera.h"

#include <cmath>

#include "nslslam/core/error.h"

namespace nsl {

void PinholeCamera::Validate(const std::string& name) const {
  Require(std::isfinite(fx) && fx > 0, name, ".fx must be a positive number, got ", fx);
  Require(std::isfinite(fy) && fy > 0, name, ".fy must be a positive number, got ", fy);
  Require(width > 0 && width <= 65536, name, ".width must be in [1, 65536], got ", width);
  Require(height > 0 && height <= 65536, name, ".height must be in [1, 65536], got ", height);
  Require(static_cast<int64_t>(width) * height <= kMaxPixels, name, ": ", width, "x", height,
          " is more than ", kMaxPixels, " pixels");
  // A principal point beyond an image's width of the image, or a focal length of more than 100
  // image widths, is a unit or typing error, not a camera.
  Require(std::isfinite(cx) && cx >= -width && cx <= 2.0 * width, name, ".cx must be in [", -width,
          ", ", 2 * width, "], got ", cx);
  Require(std::isfinite(cy) && cy >= -height && cy <= 2.0 * height, name, ".cy must be in [",
          -height, ", ", 2 * height, "], got ", cy);
  Require(fx <= 100.0 * width, name, ".fx must be at most 100 image widths, got ", fx);
  Require(fy <= 100.0 * height, name, ".fy must be at most 100 image heights, got ", fy);
}

Mat3 PinholeCamera::K() const {
  Mat3 k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

PinholeCamera PinholeCamera::Scaled(int new_width, int new_height) const {
  Require(new_width > 0 && new_height > 0, "scaled camera size must be positive, got ", new_width,
          "x", new_height);
  const double sx = static_cast<double>(new_width) / width;
  const double sy = static_cast<double>(new_height) / height;
  return PinholeCamera(fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5, new_width,
                       new_height);
}

bool operator==(const PinholeCamera& a, const PinholeCamera& b) {
  return a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy && a.width == b.width &&
         a.height == b.height;
}

}  // namespace nsl
