#include "nslslam/gsmap/median_depth.h"

#include <algorithm>

#include "nslslam/core/error.h"

namespace nsl::gsmap {

ImageF32 MedianDepth(const std::vector<Projected>& pr, int width, int height,
                     const RasterOptions& o, ThreadPool& pool) {
  Require(width > 0 && height > 0, "median depth: empty image ", width, "x", height);
  std::vector<int> order;
  for (size_t i = 0; i < pr.size(); ++i)
    if (pr[i].visible) order.push_back(static_cast<int>(i));
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return pr[a].z < pr[b].z || (pr[a].z == pr[b].z && a < b); });
  ImageF32 median(width, height, 0.0f);
  // Bands of rows: each visits the Gaussians overlapping it in depth order and keeps, per pixel,
  // the transmittance so far (negative once the pixel is decided).
  constexpr int kBand = 16;
  const int bands = (height + kBand - 1) / kBand;
  pool.ParallelFor(static_cast<size_t>(bands), [&](size_t b0, size_t b1) {
    std::vector<float> T;
    for (size_t b = b0; b < b1; ++b) {
      const int y_begin = static_cast<int>(b) * kBand;
      const int y_end = std::min(height, y_begin + kBand);
      T.assign(static_cast<size_t>((y_end - y_begin) * width), 1.0f);
      for (int id : order) {
        const Projected& p = pr[static_cast<size_t>(id)];
        const int ya = std::max(p.y0, y_begin), yb = std::min(p.y1, y_end);
        const int xa = std::max(p.x0, 0), xb = std::min(p.x1, width);
        for (int y = ya; y < yb; ++y) {
          float* t_row = &T[static_cast<size_t>((y - y_begin) * width)];
          for (int x = xa; x < xb; ++x) {
            float& t = t_row[x];
            if (t < 0) continue;
            const float dx = static_cast<float>(x) - p.u, dy = static_cast<float>(y) - p.v;
            const float power =
                -0.5f * (p.conic_a * dx * dx + p.conic_c * dy * dy) - p.conic_b * dx * dy;
            if (power > 0) continue;
            const float alpha = std::min(o.max_alpha, p.opacity * RasterExp(power));
            if (alpha < o.min_alpha) continue;
            const float next = t * (1.0f - alpha);
            if (next < o.min_transmittance) {
              t = -1;  // compositing stops here (before the median when next >= 0.5 never held)
            } else if (next < 0.5f) {
              median(x, y) = p.z;
              t = -1;
            } else {
              t = next;
            }
          }
        }
      }
    }
  });
  return median;
}

}  // namespace nsl::gsmap
