#include "nslslam/core/depth_warp.h"

#include <cmath>

#include "nslslam/core/error.h"

namespace nsl {

void WarpDepth(const DepthImage& depth, const PinholeCamera& from, const SE3& to_from_from,
               const PinholeCamera& to, DepthImage* out) {
  Require(depth.SameSize(from.width, from.height), "depth warp: the depth map is ", depth.width(),
          "x", depth.height(), ", its camera ", from.width, "x", from.height);
  out->Reset(to.width, to.height, 0.0f);
  const Mat3 R = to_from_from.Rotation();
  const Vec3 t = to_from_from.Translation();
  for (int v = 0; v < depth.height(); ++v) {
    const float* zr = depth.row(v);
    for (int u = 0; u < depth.width(); ++u) {
      if (!(zr[u] > 0.0f)) continue;
      const Vec3 p = R * from.Backproject(u, v, zr[u]) + t;
      if (p.z() <= 0) continue;
      const Vec2 uv = to.Project(p);
      if (!to.InImage(uv)) continue;  // also keeps the rounding below in range
      const long x = std::lround(uv.x()), y = std::lround(uv.y());
      if (x < 0 || y < 0 || x >= to.width || y >= to.height) continue;
      float& dst = (*out)(static_cast<int>(x), static_cast<int>(y));
      const float z = static_cast<float>(p.z());
      if (dst == 0.0f || z < dst) dst = z;
    }
  }
}

}  // namespace nsl
