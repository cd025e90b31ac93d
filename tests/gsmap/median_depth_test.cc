#include "nslslam/gsmap/median_depth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "nslslam/core/error.h"

namespace nsl::gsmap {
namespace {

// The naive references' compositing: every Gaussian in global (depth, index) order, and for pixel
// (x, y) fn(id, alpha) for each one that reaches it with alpha >= min_alpha, until fn returns
// false. The transmittance rules are the caller's.
template <typename Fn>
void ForEachContribution(const std::vector<Projected>& pr, const RasterOptions& o, int x, int y,
                         const std::vector<int>& order, const Fn& fn) {
  for (int id : order) {
    const Projected& p = pr[id];
    if (x < p.x0 || x >= p.x1 || y < p.y0 || y >= p.y1) continue;
    const float dx = x - p.u, dy = y - p.v;
    const float power = -0.5f * (p.conic_a * dx * dx + p.conic_c * dy * dy) - p.conic_b * dx * dy;
    if (power > 0) continue;
    const float alpha = std::min(o.max_alpha, p.opacity * RasterExp(power));
    if (alpha < o.min_alpha) continue;
    if (!fn(id, alpha)) return;
  }
}

std::vector<int> NaiveOrder(const std::vector<Projected>& pr) {
  std::vector<int> order;
  for (size_t i = 0; i < pr.size(); ++i)
    if (pr[i].visible) order.push_back(static_cast<int>(i));
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return pr[a].z < pr[b].z || (pr[a].z == pr[b].z && a < b); });
  return order;
}

// Per pixel, all Gaussians in global (depth, index) order: the reference of the banded kernel.
ImageF32 NaiveMedianDepth(const std::vector<Projected>& pr, int W, int H, const RasterOptions& o) {
  const std::vector<int> order = NaiveOrder(pr);
  ImageF32 out(W, H, 0.0f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      float T = 1.0f;
      ForEachContribution(pr, o, x, y, order, [&](int id, float alpha) {
        const float next = T * (1.0f - alpha);
        if (next < o.min_transmittance) return false;
        if (next < 0.5f) {
          out(x, y) = pr[id].z;
          return false;
        }
        T = next;
        return true;
      });
    }
  return out;
}

// Two fronto-parallel layers of opaque disks: a front one at 1 m over the left half of the view
// and a back one at 3 m everywhere, plus random faint Gaussians in between.
GaussianParams Layers(uint32_t seed) {
  GaussianParams g;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  const Vec4f identity(1, 0, 0, 0);
  for (float x = -1.6f; x <= 1.6f; x += 0.05f)
    for (float y = -1.0f; y <= 1.0f; y += 0.05f)
      g.Append(Vec3f(x, y, 3.0f), Vec3f::Constant(std::log(0.04f)), identity, 3.0f,
               Vec3f(0.2f, 0.2f, 0.2f));
  for (float x = -0.6f; x <= -0.02f; x += 0.02f)
    for (float y = -0.4f; y <= 0.4f; y += 0.02f)
      g.Append(Vec3f(x, y, 1.0f), Vec3f::Constant(std::log(0.015f)), identity, 3.0f,
               Vec3f(0.9f, 0.9f, 0.9f));
  for (int i = 0; i < 300; ++i)
    g.Append(Vec3f(u(rng), 0.6f * u(rng), 2.0f + u(rng)), Vec3f::Constant(std::log(0.03f)),
             identity, -2.5f, Vec3f(0.5f, 0.5f, 0.5f));
  return g;
}

TEST(MedianDepth, EqualsTheNaiveReferenceAndIgnoresTheThreadCount) {
  const GaussianParams g = Layers(3);
  const RenderView view{PinholeCamera(60, 60, 39.5, 29.5, 80, 60), SE3()};
  Rasterizer raster;
  ThreadPool one(1), two(2);
  raster.Forward(g, view, two);
  const ImageF32 ref = NaiveMedianDepth(raster.projected(), 80, 60, raster.options());
  const ImageF32 a = MedianDepth(raster.projected(), 80, 60, raster.options(), one);
  const ImageF32 b = MedianDepth(raster.projected(), 80, 60, raster.options(), two);
  size_t set = 0;
  for (size_t k = 0; k < ref.size(); ++k) {
    ASSERT_EQ(a.data()[k], ref.data()[k]) << k;
    ASSERT_EQ(b.data()[k], ref.data()[k]) << k;
    set += ref.data()[k] > 0;
  }
  EXPECT_GT(set, ref.size() * 7 / 10);  // the back layer covers +-1.6 m of the +-2 m view
}

TEST(MedianDepth, KeepsTheBackgroundAtAForegroundEdge) {
  const GaussianParams g = Layers(5);
  const RenderView view{PinholeCamera(60, 60, 39.5, 29.5, 80, 60), SE3()};
  Rasterizer raster;
  ThreadPool pool(2);
  const RenderOutput& out = raster.Forward(g, view, pool);
  const ImageF32 median = MedianDepth(raster.projected(), 80, 60, raster.options(), pool);
  // The front layer ends at x = -0.02 m, z = 1 m: column 39.5 - 1.2 = 38.3. Two pixels to its
  // right the mean depth is pulled towards the front by the disks' tails; the median is not.
  const int y = 30;
  for (int x = 41; x < 44; ++x) {
    EXPECT_NEAR(median(x, y), 3.0f, 0.05f) << x;
  }
  EXPECT_LT(out.depth(40, y) / out.alpha(40, y), 2.9f) << "the scene should blend at the edge";
  for (int x = 20; x < 34; ++x) EXPECT_NEAR(median(x, y), 1.0f, 0.01f) << x;
}

// Flat Gaussians (thickness 2 mm) tiling the slanted plane z = 2 + 0.6 x, oriented with it.
GaussianParams SlantedPlane() {
  GaussianParams g;
  const Vec3f n = Vec3f(-0.6f, 0.0f, 1.0f).normalized();
  const Vec3f t1 = Vec3f(1.0f, 0.0f, 0.6f).normalized(), t2(0, 1, 0);
  Eigen::Matrix3f R;
  R.col(0) = t1;
  R.col(1) = t2;
  R.col(2) = n;
  const Eigen::Quaternionf q(R);
  for (float x = -2.0f; x <= 2.0f; x += 0.03f)
    for (float y = -1.5f; y <= 1.5f; y += 0.03f)
      g.Append(Vec3f(x, y, 2.0f + 0.6f * x),
               Vec3f(std::log(0.02f), std::log(0.02f), std::log(0.002f)),
               Vec4f(q.w(), q.x(), q.y(), q.z()), 1.0f, Vec3f(0.5f, 0.5f, 0.5f));
  return g;
}

TEST(MedianDepth, RaySurfaceDepthFollowsASlantedPlane) {
  const GaussianParams g = SlantedPlane();
  const PinholeCamera cam(60, 60, 39.5, 29.5, 80, 60);
  const RenderView view{cam, SE3()};
  Rasterizer raster;
  ThreadPool pool(2);
  raster.Forward(g, view, pool);
  const ImageF32 centre =
      MedianDepth(g, view, raster.projected(), raster.options(), pool, MedianDepthAt::kCentre);
  const ImageF32 ray = MedianDepth(g, view, raster.projected(), raster.options(), pool);
  const ImageF32 legacy = MedianDepth(raster.projected(), 80, 60, raster.options(), pool);
  double e_centre = 0, e_ray = 0, worst_ray = 0;
  int n = 0;
  for (int y = 5; y < 55; ++y)
    for (int x = 5; x < 75; ++x) {
      ASSERT_EQ(centre(x, y), legacy(x, y));
      ASSERT_GT(ray(x, y), 0.0f);
      // The plane along the ray (rx, ry, 1): z = 2 + 0.6 rx z.
      const double rx = (x - cam.cx) / cam.fx, z = 2.0 / (1.0 - 0.6 * rx);
      e_centre += std::abs(centre(x, y) - z);
      e_ray += std::abs(ray(x, y) - z);
      worst_ray = std::max(worst_ray, std::abs(ray(x, y) - z));
      ++n;
    }
  e_centre /= n;
  e_ray /= n;
  EXPECT_LT(e_ray, 0.002) << "ray-surface depth MAE " << e_ray << " m";
  EXPECT_LT(worst_ray, 0.01);
  EXPECT_GT(e_centre, 3.0 * e_ray) << "centre " << e_centre << " m, ray " << e_ray << " m";
}

// Per pixel, all Gaussians in (depth, index) order, ray depths in double: the reference of the
// banded SurfaceDepth.
ImageF32 NaiveSurfaceDepth(const GaussianParams& g, const RenderView& view,
                           const std::vector<Projected>& pr, const RasterOptions& o, double tol,
                           double min_weight) {
  const std::vector<int> order = NaiveOrder(pr);
  const PinholeCamera& cam = view.camera;
  const Eigen::Matrix3d R_cw = view.cam_from_world.Rotation();
  const Eigen::Vector3d t_cw = view.cam_from_world.Translation();
  ImageF32 out(cam.width, cam.height, 0.0f);
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const Eigen::Vector3d r((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1.0);
      double T = 1, w = 0, wz = 0, best_w = 0, best_z = 0;
      auto close = [&] {
        if (w > best_w) {
          best_w = w;
          best_z = wz / w;
        }
        w = wz = 0;
      };
      ForEachContribution(pr, o, x, y, order, [&](int id, float alpha) {
        if (T * (1.0 - alpha) < o.min_transmittance) return false;
        const Eigen::Matrix3d Rg = R_cw * QuatToRotation(g.rotations[id]).cast<double>();
        const Eigen::Vector3d iv = (-2.0 * g.log_scales[id].cast<double>()).array().exp();
        const Eigen::Matrix3d A = Rg * iv.asDiagonal() * Rg.transpose();
        const Eigen::Vector3d mu = R_cw * g.means[id].cast<double>() + t_cw;
        const double reach = 3.0 * std::exp(static_cast<double>(g.log_scales[id].maxCoeff()));
        const double z = std::clamp(r.dot(A * mu) / r.dot(A * r),
                                    std::max<double>(o.near_plane, mu.z() - reach), mu.z() + reach);
        if (w > 0 && std::abs(z - wz / w) > tol * z) close();
        w += T * alpha;
        wz += T * alpha * z;
        T *= 1.0 - alpha;
        return true;
      });
      close();
      if (best_w >= min_weight) out(x, y) = static_cast<float>(best_z);
    }
  return out;
}

TEST(SurfaceDepth, EqualsTheNaiveReferenceAndIgnoresTheThreadCount) {
  const GaussianParams g = Layers(3);
  const RenderView view{PinholeCamera(60, 60, 39.5, 29.5, 80, 60), SE3()};
  Rasterizer raster;
  ThreadPool one(1), two(2);
  raster.Forward(g, view, two);
  const ImageF32 ref = NaiveSurfaceDepth(g, view, raster.projected(), raster.options(), 0.03, 0.3);
  const ImageF32 a = SurfaceDepth(g, view, raster.projected(), raster.options(), one, 0.03f);
  const ImageF32 b = SurfaceDepth(g, view, raster.projected(), raster.options(), two, 0.03f);
  size_t agree = 0, set = 0;
  for (size_t k = 0; k < ref.size(); ++k) {
    ASSERT_EQ(a.data()[k], b.data()[k]) << k;
    agree += std::abs(a.data()[k] - ref.data()[k]) < 1e-4f;
    set += ref.data()[k] > 0;
  }
  // Float vs double ray depths may flip a surface decision on a rare pixel.
  EXPECT_GE(agree, ref.size() * 995 / 1000);
  EXPECT_GT(set, ref.size() * 7 / 10);
}

TEST(SurfaceDepth, KeepsTheBackgroundBehindFaintEdgeTailsAndAveragesLayers) {
  // The Layers scene: front disks at 1 m over the left half, the back layer at 3 m.
  const GaussianParams g = Layers(5);
  const RenderView view{PinholeCamera(60, 60, 39.5, 29.5, 80, 60), SE3()};
  Rasterizer raster;
  ThreadPool pool(2);
  raster.Forward(g, view, pool);
  const ImageF32 surf = SurfaceDepth(g, view, raster.projected(), raster.options(), pool, 0.03f);
  const int y = 30;
  for (int x = 41; x < 44; ++x) EXPECT_NEAR(surf(x, y), 3.0f, 0.05f) << x;
  for (int x = 20; x < 34; ++x) EXPECT_NEAR(surf(x, y), 1.0f, 0.01f) << x;

  // Two half-transparent layers of one fronto-parallel surface, 1 cm apart: the surface depth is
  // their weighted mean (nearer the front layer, which has the larger weight T alpha); the median
  // reports one layer.
  GaussianParams two;
  const Vec4f identity(1, 0, 0, 0);
  for (float z : {2.0f, 2.01f})
    for (float x = -2.0f; x <= 2.0f; x += 0.03f)
      for (float yy = -1.5f; yy <= 1.5f; yy += 0.03f)
        two.Append(Vec3f(x, yy, z), Vec3f(std::log(0.02f), std::log(0.02f), std::log(0.002f)),
                   identity, -2.0f, Vec3f(0.5f, 0.5f, 0.5f));
  raster.Forward(two, view, pool);
  const ImageF32 s2 = SurfaceDepth(two, view, raster.projected(), raster.options(), pool, 0.03f);
  const ImageF32 m2 = MedianDepth(two, view, raster.projected(), raster.options(), pool);
  EXPECT_GT(s2(40, 30), 2.001f);
  EXPECT_LT(s2(40, 30), 2.008f);
  EXPECT_TRUE(std::abs(m2(40, 30) - 2.0f) < 1e-3f || std::abs(m2(40, 30) - 2.01f) < 1e-3f)
      << m2(40, 30);
  // A faint surface (total weight below min_weight) reports nothing.
  GaussianParams faint;
  for (float x = -2.0f; x <= 2.0f; x += 0.1f)
    for (float yy = -1.5f; yy <= 1.5f; yy += 0.1f)
      faint.Append(Vec3f(x, yy, 2.0f), Vec3f::Constant(std::log(0.02f)), identity, -3.0f,
                   Vec3f(0.5f, 0.5f, 0.5f));
  raster.Forward(faint, view, pool);
  const ImageF32 s3 = SurfaceDepth(faint, view, raster.projected(), raster.options(), pool, 0.03f);
  for (float v : s3.pixels()) EXPECT_EQ(v, 0.0f);
}

TEST(MedianDepth, NeedsTheParametersOfTheForwardPass) {
  const GaussianParams g = SlantedPlane();
  const RenderView view{PinholeCamera(60, 60, 39.5, 29.5, 80, 60), SE3()};
  Rasterizer raster;
  ThreadPool pool(1);
  raster.Forward(g, view, pool);
  GaussianParams fewer = g;
  fewer.Resize(10);
  EXPECT_THROW(MedianDepth(fewer, view, raster.projected(), raster.options(), pool), Error);
  EXPECT_THROW(SurfaceDepth(fewer, view, raster.projected(), raster.options(), pool, 0.03f), Error);
  EXPECT_THROW(SurfaceDepth(g, view, raster.projected(), raster.options(), pool, 0.0f), Error);
}

}  // namespace
}  // namespace nsl::gsmap
