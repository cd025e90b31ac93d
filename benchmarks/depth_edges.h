#pragma once
// The benchmarks' definition of a pixel near a depth edge: within 2 px (Chebyshev) of a pixel
// whose depth is invalid or differs by more than 5 % from this one's.

#include <cmath>

#include "nslslam/core/image.h"

namespace nsl::bench {

inline bool NearDepthEdge(const DepthImage& depth, int x, int y) {
  const float t = depth(x, y);
  for (int dy = -2; dy <= 2; ++dy)
    for (int dx = -2; dx <= 2; ++dx) {
      const int xx = x + dx, yy = y + dy;
      if (xx < 0 || yy < 0 || xx >= depth.width() || yy >= depth.height()) continue;
      const float q = depth(xx, yy);
      if (!(q > 0) || std::abs(q - t) > 0.05f * t) return true;
    }
  return false;
}

}  // namespace nsl::bench
