#include "nslslam/gsmap/median_depth.h"

#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"

namespace nsl::gsmap {
namespace {

// What a pixel's ray needs to find a Gaussian's densest point: b = S^-1 mu and the six distinct
// entries of S^-1 (camera frame), and the clamp range of the result.
struct RaySurface {
  float bx = 0, by = 0, bz = 0;
  float a00 = 0, a01 = 0, a02 = 0, a11 = 0, a12 = 0, a22 = 0;
  float z_min = 0, z_max = 0;
};

std::vector<RaySurface> RaySurfaces(const GaussianParams& g, const RenderView& view,
                                    const std::vector<Projected>& pr, float near_plane,
                                    ThreadPool& pool) {
  std::vector<RaySurface> s(pr.size());
  const Eigen::Matrix3f R_cw = view.cam_from_world.Rotation().cast<float>();
  const Vec3f t_cw = view.cam_from_world.Translation().cast<float>();
  pool.ParallelFor(
      pr.size(),
      [&](size_t begin, size_t end) {
        for (size_t i = begin; i < end; ++i) {
          if (!pr[i].visible) continue;
          const Eigen::Matrix3f R = R_cw * QuatToRotation(g.rotations[i]);
          const Vec3f inv_var = (-2.0f * g.log_scales[i]).array().exp();
          const Eigen::Matrix3f A = R * inv_var.asDiagonal() * R.transpose();
          const Vec3f mu = R_cw * g.means[i] + t_cw;
          const Vec3f b = A * mu;
          RaySurface& r = s[i];
          r.bx = b.x();
          r.by = b.y();
          r.bz = b.z();
          r.a00 = A(0, 0);
          r.a01 = A(0, 1);
          r.a02 = A(0, 2);
          r.a11 = A(1, 1);
          r.a12 = A(1, 2);
          r.a22 = A(2, 2);
          const float reach = 3.0f * std::exp(g.log_scales[i].maxCoeff());
          r.z_min = std::max(near_plane, mu.z() - reach);
          r.z_max = mu.z() + reach;
        }
      },
      1024);
  return s;
}

// Gaussian ids visible in the pass, by (depth, id): the compositing order.
std::vector<int> DepthOrder(const std::vector<Projected>& pr) {
  std::vector<int> order;
  for (size_t i = 0; i < pr.size(); ++i)
    if (pr[i].visible) order.push_back(static_cast<int>(i));
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return pr[a].z < pr[b].z || (pr[a].z == pr[b].z && a < b); });
  return order;
}

// Front-to-back compositing per pixel, in bands of rows (each band visits the Gaussians overlapping
// it in depth order), with the forward pass's rules. Per pixel a State with a member t (the
// transmittance; negative once the pixel is done). For each contribution that the compositing
// makes, visit(state, id, x, y, alpha) updates the state (and t); stop(state) is called where the
// compositing stops (the next transmittance would fall below min_transmittance); finish(state, x,
// y) at the end of each band.
template <typename State, typename Visit, typename Stop, typename Finish>
void Walk(const std::vector<Projected>& pr, int width, int height, const RasterOptions& o,
          ThreadPool& pool, const Visit& visit, const Stop& stop, const Finish& finish) {
  const std::vector<int> order = DepthOrder(pr);
  constexpr int kBand = 16;
  const int bands = (height + kBand - 1) / kBand;
  pool.ParallelFor(static_cast<size_t>(bands), [&](size_t b0, size_t b1) {
    std::vector<State> px;
    for (size_t b = b0; b < b1; ++b) {
      const int y_begin = static_cast<int>(b) * kBand;
      const int y_end = std::min(height, y_begin + kBand);
      px.assign(static_cast<size_t>((y_end - y_begin) * width), State{});
      for (int id : order) {
        const Projected& p = pr[static_cast<size_t>(id)];
        const int ya = std::max(p.y0, y_begin), yb = std::min(p.y1, y_end);
        const int xa = std::max(p.x0, 0), xb = std::min(p.x1, width);
        for (int y = ya; y < yb; ++y) {
          State* row = &px[static_cast<size_t>((y - y_begin) * width)];
          for (int x = xa; x < xb; ++x) {
            State& q = row[x];
            if (q.t < 0) continue;
            const float dx = static_cast<float>(x) - p.u, dy = static_cast<float>(y) - p.v;
            const float power =
                -0.5f * (p.conic_a * dx * dx + p.conic_c * dy * dy) - p.conic_b * dx * dy;
            if (power > 0) continue;
            const float alpha = std::min(o.max_alpha, p.opacity * RasterExp(power));
            if (alpha < o.min_alpha) continue;
            if (q.t * (1.0f - alpha) < o.min_transmittance) {
              stop(q);
              q.t = -1;
              continue;
            }
            visit(q, id, x, y, alpha);
          }
        }
      }
      for (int y = y_begin; y < y_end; ++y)
        for (int x = 0; x < width; ++x)
          finish(px[static_cast<size_t>((y - y_begin) * width + x)], x, y);
    }
  });
}

// The median; depth_of(id, x, y) is the depth a decided pixel reports.
template <typename DepthOf>
ImageF32 Median(const std::vector<Projected>& pr, int width, int height, const RasterOptions& o,
                ThreadPool& pool, const DepthOf& depth_of) {
  Require(width > 0 && height > 0, "median depth: empty image ", width, "x", height);
  ImageF32 median(width, height, 0.0f);
  struct State {
    float t = 1, z = 0;
  };
  Walk<State>(
      pr, width, height, o, pool,
      [&](State& q, int id, int x, int y, float alpha) {
        q.t *= 1.0f - alpha;
        if (q.t < 0.5f) {
          q.z = depth_of(id, x, y);
          q.t = -1;
        }
      },
      [](State&) {}, [&](const State& q, int x, int y) { median(x, y) = q.z; });
  return median;
}

// The depth along pixel (x, y)'s ray of Gaussian id's densest point (see the header).
class RayDepth {
 public:
  RayDepth(const GaussianParams& params, const RenderView& view, const std::vector<Projected>& pr,
           float near_plane, ThreadPool& pool)
      : pr_(pr),
        s_(RaySurfaces(params, view, pr, near_plane, pool)),
        ifx_(static_cast<float>(1.0 / view.camera.fx)),
        ify_(static_cast<float>(1.0 / view.camera.fy)),
        cx_(static_cast<float>(view.camera.cx)),
        cy_(static_cast<float>(view.camera.cy)) {}
  float operator()(int id, int x, int y) const {
    const RaySurface& r = s_[static_cast<size_t>(id)];
    const float rx = (static_cast<float>(x) - cx_) * ifx_;
    const float ry = (static_cast<float>(y) - cy_) * ify_;
    const float num = rx * r.bx + ry * r.by + r.bz;
    const float den =
        rx * (r.a00 * rx + 2.0f * (r.a01 * ry + r.a02)) + ry * (r.a11 * ry + 2.0f * r.a12) + r.a22;
    const float z = den > 0 ? num / den : pr_[static_cast<size_t>(id)].z;
    return std::min(r.z_max, std::max(r.z_min, z));
  }

 private:
  const std::vector<Projected>& pr_;
  std::vector<RaySurface> s_;
  float ifx_, ify_, cx_, cy_;
};

void RequireSamePass(const GaussianParams& params, const std::vector<Projected>& pr) {
  Require(params.size() == pr.size(), "rendered depth: ", params.size(), " Gaussians but ",
          pr.size(), " projected (not the same Forward pass)");
}

}  // namespace

ImageF32 MedianDepth(const std::vector<Projected>& pr, int width, int height,
                     const RasterOptions& o, ThreadPool& pool) {
  return Median(pr, width, height, o, pool,
                [&](int id, int, int) { return pr[static_cast<size_t>(id)].z; });
}

ImageF32 MedianDepth(const GaussianParams& params, const RenderView& view,
                     const std::vector<Projected>& pr, const RasterOptions& o, ThreadPool& pool,
                     MedianDepthAt at) {
  RequireSamePass(params, pr);
  const PinholeCamera& cam = view.camera;
  if (at == MedianDepthAt::kCentre) return MedianDepth(pr, cam.width, cam.height, o, pool);
  const RayDepth depth_of(params, view, pr, o.near_plane, pool);
  return Median(pr, cam.width, cam.height, o, pool, depth_of);
}

ImageF32 SurfaceDepth(const GaussianParams& params, const RenderView& view,
                      const std::vector<Projected>& pr, const RasterOptions& o, ThreadPool& pool,
                      float tolerance, float min_weight) {
  RequireSamePass(params, pr);
  Require(tolerance > 0 && min_weight >= 0 && min_weight <= 1,
          "surface depth: tolerance must be positive and min_weight in [0, 1]");
  const int width = view.camera.width, height = view.camera.height;
  Require(width > 0 && height > 0, "surface depth: empty image ", width, "x", height);
  const RayDepth depth_of(params, view, pr, o.near_plane, pool);
  ImageF32 out(width, height, 0.0f);
  // Per pixel: transmittance, the open surface's summed weight and weighted depth sum, and the
  // best closed surface's weight and depth.
  struct State {
    float t = 1, w = 0, wz = 0, best_w = 0, best_z = 0;
  };
  auto close = [](State& q) {
    if (q.w > q.best_w) {
      q.best_w = q.w;
      q.best_z = q.wz / q.w;
    }
    q.w = q.wz = 0;
  };
  Walk<State>(
      pr, width, height, o, pool,
      [&](State& q, int id, int x, int y, float alpha) {
        const float z = depth_of(id, x, y), w = q.t * alpha;
        if (q.w > 0 && std::abs(z - q.wz / q.w) > tolerance * z) close(q);
        q.w += w;
        q.wz += w * z;
        q.t *= 1.0f - alpha;
        if (q.best_w >= q.w + q.t) q.t = -1;  // no later surface can outweigh the best one
      },
      close,
      [&](State& q, int x, int y) {
        close(q);
        if (q.best_w >= min_weight) out(x, y) = q.best_z;
      });
  return out;
}

}  // namespace nsl::gsmap
