#include "nslslam/gsmap/rasterizer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numeric>

#include "nslslam/core/error.h"

namespace nsl::gsmap {
namespace {

using Mat3f = Eigen::Matrix3f;
using Mat23f = Eigen::Matrix<float, 2, 3>;

// Layout of the per-Gaussian screen-space gradient accumulators.
enum G2 { kDu = 0, kDv, kDa, kDb, kDc, kDop, kDr, kDg, kDbl, kDz, kG2Size };

struct CameraTerms {
  Mat3f W;
  Vec3f t;
  float fx, fy, cx, cy, lim_x, lim_y;
};

CameraTerms Terms(const RenderView& view) {
  CameraTerms c;
  c.W = view.cam_from_world.Rotation().cast<float>();
  c.t = view.cam_from_world.Translation().cast<float>();
  const PinholeCamera& k = view.camera;
  c.fx = static_cast<float>(k.fx);
  c.fy = static_cast<float>(k.fy);
  c.cx = static_cast<float>(k.cx);
  c.cy = static_cast<float>(k.cy);
  // The 3DGS guard band: the Jacobian is evaluated no further than 1.3x the half field of view.
  c.lim_x = 1.3f * static_cast<float>(0.5 * k.width / k.fx);
  c.lim_y = 1.3f * static_cast<float>(0.5 * k.height / k.fy);
  return c;
}

// J (2x3) at p_c, with x/z and y/z clamped to the guard band.
Mat23f ProjectionJacobian(const CameraTerms& c, const Vec3f& p, bool* clamp_x, bool* clamp_y,
                          float* tx, float* ty) {
  const float z = p.z();
  const float rx = p.x() / z, ry = p.y() / z;
  *clamp_x = rx < -c.lim_x || rx > c.lim_x;
  *clamp_y = ry < -c.lim_y || ry > c.lim_y;
  *tx = std::clamp(rx, -c.lim_x, c.lim_x) * z;
  *ty = std::clamp(ry, -c.lim_y, c.lim_y) * z;
  Mat23f J;
  J << c.fx / z, 0, -c.fx * *tx / (z * z), 0, c.fy / z, -c.fy * *ty / (z * z);
  return J;
}

}  // namespace

void RasterOptions::Validate() const {
  Require(tile_size >= 4 && tile_size <= 64, "gsmap.raster.tile_size must be in [4, 64]");
  Require(near_plane > 0, "gsmap.raster.near_plane must be positive");
  Require(max_alpha > 0 && max_alpha < 1, "gsmap.raster.max_alpha must be in (0, 1)");
  Require(min_alpha >= 0 && min_alpha < max_alpha, "gsmap.raster.min_alpha must be in [0, max_alpha)");
  Require(min_transmittance >= 0 && min_transmittance < 1,
          "gsmap.raster.min_transmittance must be in [0, 1)");
  Require(dilation >= 0, "gsmap.raster.dilation must be non-negative");
  Require(radius_sigmas > 0, "gsmap.raster.radius_sigmas must be positive");
}

Rasterizer::Rasterizer(const RasterOptions& options) : options_(options) { options_.Validate(); }

void Rasterizer::Project(const GaussianParams& params, const RenderView& view, ThreadPool& pool) {
  const CameraTerms c = Terms(view);
  const int W = view.camera.width, H = view.camera.height;
  const size_t n = params.size();
  projected_.resize(n);
  pool.ParallelFor(
      n,
      [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i) {
          Projected& pr = projected_[i];
          pr.visible = false;
          const Vec3f p = c.W * params.means[i] + c.t;
          if (!(p.z() > options_.near_plane)) continue;
          bool cx_, cy_;
          float tx, ty;
          const Mat23f J = ProjectionJacobian(c, p, &cx_, &cy_, &tx, &ty);
          const Mat23f T = J * c.W;
          const Mat3f S3 = Covariance(params.rotations[i], params.log_scales[i]);
          Eigen::Matrix2f S2 = T * S3 * T.transpose();
          S2(0, 0) += options_.dilation;
          S2(1, 1) += options_.dilation;
          const float A = S2(0, 0), B = 0.5f * (S2(0, 1) + S2(1, 0)), C = S2(1, 1);
          const float det = A * C - B * B;
          if (!(det > 0)) continue;
          const float mid = 0.5f * (A + C);
          const float lambda = mid + std::sqrt(std::max(0.1f, mid * mid - det));
          const float r = options_.radius_sigmas * std::sqrt(lambda);
          const float u = c.fx * p.x() / p.z() + c.cx, v = c.fy * p.y() / p.z() + c.cy;
          if (!std::isfinite(u) || !std::isfinite(v)) continue;
          pr.x0 = std::max(0, static_cast<int>(std::ceil(u - r)));
          pr.x1 = std::min(W, static_cast<int>(std::floor(u + r)) + 1);
          pr.y0 = std::max(0, static_cast<int>(std::ceil(v - r)));
          pr.y1 = std::min(H, static_cast<int>(std::floor(v + r)) + 1);
          if (pr.x0 >= pr.x1 || pr.y0 >= pr.y1) continue;
          pr.u = u;
          pr.v = v;
          pr.z = p.z();
          pr.conic_a = C / det;
          pr.conic_b = -B / det;
          pr.conic_c = A / det;
          pr.opacity = Sigmoid(params.opacity_logits[i]);
          pr.visible = true;
        }
      },
      256);
}

void Rasterizer::Bin(int width, int height, ThreadPool& pool) {
  const int ts = options_.tile_size;
  tiles_x_ = (width + ts - 1) / ts;
  tiles_y_ = (height + ts - 1) / ts;
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  tile_begin_.assign(num_tiles + 1, 0);
  const size_t n = projected_.size();
  for (size_t i = 0; i < n; ++i) {
    const Projected& p = projected_[i];
    if (!p.visible) continue;
    for (int ty = p.y0 / ts; ty <= (p.y1 - 1) / ts; ++ty)
      for (int tx = p.x0 / ts; tx <= (p.x1 - 1) / ts; ++tx) ++tile_begin_[ty * tiles_x_ + tx + 1];
  }
  std::partial_sum(tile_begin_.begin(), tile_begin_.end(), tile_begin_.begin());
  tile_ids_.resize(tile_begin_.back());
  std::vector<uint32_t> fill(tile_begin_.begin(), tile_begin_.end() - 1);
  for (size_t i = 0; i < n; ++i) {
    const Projected& p = projected_[i];
    if (!p.visible) continue;
    for (int ty = p.y0 / ts; ty <= (p.y1 - 1) / ts; ++ty)
      for (int tx = p.x0 / ts; tx <= (p.x1 - 1) / ts; ++tx) {
        tile_ids_[fill[ty * tiles_x_ + tx]++] = static_cast<int32_t>(i);
      }
  }
  pool.ParallelFor(num_tiles, [&](size_t b, size_t e) {
    for (size_t t = b; t < e; ++t) {
      std::sort(tile_ids_.begin() + tile_begin_[t], tile_ids_.begin() + tile_begin_[t + 1],
                [&](int32_t a, int32_t c) {
                  const float za = projected_[a].z, zc = projected_[c].z;
                  return za < zc || (za == zc && a < c);
                });
    }
  });
}

const RenderOutput& Rasterizer::Forward(const GaussianParams& params, const RenderView& view,
                                        ThreadPool& pool) {
  view.camera.Validate("render camera");
  Require(view.cam_from_world.AllFinite(), "render: camera pose is not finite");
  const int W = view.camera.width, H = view.camera.height;
  Project(params, view, pool);
  Bin(W, H, pool);
  out_.color.Reset(W, H, Vec3f::Zero());
  out_.depth.Reset(W, H, 0.0f);
  out_.alpha.Reset(W, H, 0.0f);
  final_t_.Reset(W, H, 1.0f);
  n_processed_.Reset(W, H, 0);
  const int ts = options_.tile_size;
  std::atomic<uint64_t> evaluations{0};
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  // Gaussian-outer within a tile: each Gaussian touches only the pixels of its rectangle, and
  // every pixel still composites its Gaussians in list order with the same arithmetic.
  pool.ParallelFor(num_tiles, [&](size_t b, size_t e) {
    uint64_t evals = 0;
    const size_t tile_px = static_cast<size_t>(ts) * ts;
    std::vector<float> T(tile_px), D(tile_px), A(tile_px);
    std::vector<Vec3f> C(tile_px);
    std::vector<int32_t> processed(tile_px);
    std::vector<uint8_t> done(tile_px);
    for (size_t t = b; t < e; ++t) {
      const int tx = static_cast<int>(t) % tiles_x_, ty = static_cast<int>(t) / tiles_x_;
      const int bx = tx * ts, by = ty * ts;
      const int ex = std::min(W, bx + ts), ey = std::min(H, by + ts);
      const int tw = ex - bx;
      std::fill(T.begin(), T.end(), 1.0f);
      std::fill(D.begin(), D.end(), 0.0f);
      std::fill(A.begin(), A.end(), 0.0f);
      std::fill(C.begin(), C.end(), Vec3f::Zero());
      std::fill(processed.begin(), processed.end(), 0);
      std::fill(done.begin(), done.end(), 0);
      int active = tw * (ey - by);
      const uint32_t lb = tile_begin_[t], le = tile_begin_[t + 1];
      for (uint32_t k = lb; k < le && active > 0; ++k) {
        const int32_t id = tile_ids_[k];
        const Projected& p = projected_[id];
        const Vec3f& col = params.colors[id];
        const int x0 = std::max(bx, p.x0), x1 = std::min(ex, p.x1);
        const int y0 = std::max(by, p.y0), y1 = std::min(ey, p.y1);
        for (int y = y0; y < y1; ++y) {
          for (int x = x0; x < x1; ++x) {
            const int l = (y - by) * tw + (x - bx);
            if (done[l]) continue;
            ++evals;
            const float dx = x - p.u, dy = y - p.v;
            const float power = -0.5f * (p.conic_a * dx * dx + p.conic_c * dy * dy) -
                                p.conic_b * dx * dy;
            if (power > 0) continue;
            const float alpha = std::min(options_.max_alpha, p.opacity * std::exp(power));
            if (alpha < options_.min_alpha) continue;
            const float test_t = T[l] * (1.0f - alpha);
            if (test_t < options_.min_transmittance) {
              done[l] = 1;
              --active;
              continue;
            }
            const float w = alpha * T[l];
            C[l] += w * col;
            D[l] += w * p.z;
            A[l] += w;
            T[l] = test_t;
            processed[l] = static_cast<int32_t>(k - lb) + 1;
          }
        }
      }
      for (int y = by; y < ey; ++y)
        for (int x = bx; x < ex; ++x) {
          const int l = (y - by) * tw + (x - bx);
          out_.color(x, y) = C[l];
          out_.depth(x, y) = D[l];
          out_.alpha(x, y) = A[l];
          final_t_(x, y) = T[l];
          n_processed_(x, y) = processed[l];
        }
    }
    evaluations += evals;
  });
  evaluations_ = evaluations.load();
  return out_;
}

void Rasterizer::Backward(const GaussianParams& params, const RenderView& view,
                          const Image<Vec3f>& d_color, const ImageF32& d_depth,
                          const ImageF32& d_alpha, GaussianGrads* grads, ThreadPool& pool) {
  const int W = view.camera.width, H = view.camera.height;
  Require(out_.color.SameSize(W, H) && projected_.size() == params.size(),
          "Rasterizer::Backward must follow Forward with the same Gaussians and view");
  Require(d_color.empty() || d_color.SameSize(W, H), "Backward: colour gradient has the wrong size");
  Require(d_depth.empty() || d_depth.SameSize(W, H), "Backward: depth gradient has the wrong size");
  Require(d_alpha.empty() || d_alpha.SameSize(W, H), "Backward: alpha gradient has the wrong size");
  const size_t n = params.size();
  const int groups = pool.size();
  grad2d_.resize(static_cast<size_t>(groups));
  const int ts = options_.tile_size;
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;

  // 1. Back to front, Gaussian-outer within a tile (each pixel sees its Gaussians in reverse
  //    list order): screen-space gradients, summed per Gaussian and tile, accumulated per group.
  pool.ParallelFor(static_cast<size_t>(groups), [&](size_t gb, size_t ge) {
    const size_t tile_px = static_cast<size_t>(ts) * ts;
    std::vector<float> T(tile_px), acc_d(tile_px), acc_a(tile_px), dD(tile_px), dA(tile_px);
    std::vector<Vec3f> acc_c(tile_px), dC(tile_px);
    std::vector<int32_t> n_proc(tile_px);
    for (size_t g = gb; g < ge; ++g) {
      std::vector<float>& acc = grad2d_[g];
      acc.assign(n * kG2Size, 0.0f);
      for (size_t t = g; t < num_tiles; t += static_cast<size_t>(groups)) {
        const int tx = static_cast<int>(t) % tiles_x_, ty = static_cast<int>(t) / tiles_x_;
        const int bx = tx * ts, by = ty * ts;
        const int ex = std::min(W, bx + ts), ey = std::min(H, by + ts);
        const int tw = ex - bx;
        int32_t max_proc = 0;
        for (int y = by; y < ey; ++y)
          for (int x = bx; x < ex; ++x) {
            const int l = (y - by) * tw + (x - bx);
            dC[l] = d_color.empty() ? Vec3f::Zero() : d_color(x, y);
            dD[l] = d_depth.empty() ? 0.0f : d_depth(x, y);
            dA[l] = d_alpha.empty() ? 0.0f : d_alpha(x, y);
            T[l] = final_t_(x, y);
            acc_c[l] = Vec3f::Zero();
            acc_d[l] = acc_a[l] = 0.0f;
            n_proc[l] = n_processed_(x, y);
            max_proc = std::max(max_proc, n_proc[l]);
          }
        const uint32_t lb = tile_begin_[t];
        for (int32_t k = max_proc - 1; k >= 0; --k) {
          const int32_t id = tile_ids_[lb + static_cast<uint32_t>(k)];
          const Projected& p = projected_[id];
          const Vec3f& col = params.colors[id];
          const int x0 = std::max(bx, p.x0), x1 = std::min(ex, p.x1);
          const int y0 = std::max(by, p.y0), y1 = std::min(ey, p.y1);
          float sum[kG2Size] = {};
          bool touched = false;
          for (int y = y0; y < y1; ++y) {
            for (int x = x0; x < x1; ++x) {
              const int l = (y - by) * tw + (x - bx);
              if (k >= n_proc[l]) continue;
              const float dx = x - p.u, dy = y - p.v;
              const float power = -0.5f * (p.conic_a * dx * dx + p.conic_c * dy * dy) -
                                  p.conic_b * dx * dy;
              if (power > 0) continue;
              const float gauss = std::exp(power);
              const float raw = p.opacity * gauss;
              const float alpha = std::min(options_.max_alpha, raw);
              if (alpha < options_.min_alpha) continue;
              T[l] = T[l] / (1.0f - alpha);  // transmittance in front of this Gaussian
              const float w = alpha * T[l];
              touched = true;
              sum[kDr] += w * dC[l].x();
              sum[kDg] += w * dC[l].y();
              sum[kDbl] += w * dC[l].z();
              sum[kDz] += w * dD[l];
              const float d_alpha_px = T[l] * ((col - acc_c[l]).dot(dC[l]) +
                                               (p.z - acc_d[l]) * dD[l] +
                                               (1.0f - acc_a[l]) * dA[l]);
              acc_c[l] = alpha * col + (1.0f - alpha) * acc_c[l];
              acc_d[l] = alpha * p.z + (1.0f - alpha) * acc_d[l];
              acc_a[l] = alpha + (1.0f - alpha) * acc_a[l];
              if (raw > options_.max_alpha) continue;  // clamped: no gradient through alpha
              sum[kDop] += d_alpha_px * gauss;
              const float d_power = d_alpha_px * raw;
              sum[kDu] += d_power * (p.conic_a * dx + p.conic_b * dy);
              sum[kDv] += d_power * (p.conic_b * dx + p.conic_c * dy);
              sum[kDa] += d_power * (-0.5f * dx * dx);
              sum[kDc] += d_power * (-0.5f * dy * dy);
              sum[kDb] += d_power * (-dx * dy);
            }
          }
          if (!touched) continue;
          float* a = &acc[static_cast<size_t>(id) * kG2Size];
          for (int q = 0; q < kG2Size; ++q) a[q] += sum[q];
        }
      }
    }
  }, 1);

  // 2. Per Gaussian: through the projection to the raw parameters.
  grads->Reset(n);
  const CameraTerms c = Terms(view);
  pool.ParallelFor(
      n,
      [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i) {
          const Projected& pr = projected_[i];
          if (!pr.visible) continue;
          float g2[kG2Size] = {};
          for (int g = 0; g < groups; ++g) {
            const float* a = &grad2d_[static_cast<size_t>(g)][i * kG2Size];
            for (int k = 0; k < kG2Size; ++k) g2[k] += a[k];
          }
          grads->colors[i] = Vec3f(g2[kDr], g2[kDg], g2[kDbl]);
          grads->opacity_logits[i] = g2[kDop] * pr.opacity * (1.0f - pr.opacity);

          const Vec3f p = c.W * params.means[i] + c.t;
          const float x = p.x(), y = p.y(), z = p.z();
          bool clamp_x, clamp_y;
          float tx, ty;
          const Mat23f J = ProjectionJacobian(c, p, &clamp_x, &clamp_y, &tx, &ty);
          const Mat23f T = J * c.W;
          const Vec4f& q_raw = params.rotations[i];
          const float qn = q_raw.norm();
          const Vec4f q = q_raw / qn;
          const Mat3f R = QuatToRotation(q_raw);
          const Vec3f s = params.log_scales[i].array().exp();
          const Mat3f M = R * s.asDiagonal();
          const Mat3f S3 = M * M.transpose();

          // Conic -> 2D covariance: dSigma2 = -Conic dConic Conic (symmetric).
          Eigen::Matrix2f conic;
          conic << pr.conic_a, pr.conic_b, pr.conic_b, pr.conic_c;
          Eigen::Matrix2f d_conic;
          d_conic << g2[kDa], 0.5f * g2[kDb], 0.5f * g2[kDb], g2[kDc];
          const Eigen::Matrix2f d_s2 = -conic * d_conic * conic;
          // Sigma2 = T Sigma3 T^T + dilation I.
          const Mat3f d_s3 = T.transpose() * d_s2 * T;
          const Mat23f d_T = 2.0f * d_s2 * T * S3;
          const Mat23f d_J = d_T * c.W.transpose();
          Vec3f dp = Vec3f::Zero();
          const float z2 = z * z, z3 = z2 * z;
          dp.z() += d_J(0, 0) * (-c.fx / z2) + d_J(1, 1) * (-c.fy / z2);
          if (clamp_x) {
            dp.z() += d_J(0, 2) * (c.fx * tx / z3);  // J02 = -fx L / z with tx = L z
          } else {
            dp.x() += d_J(0, 2) * (-c.fx / z2);
            dp.z() += d_J(0, 2) * (2.0f * c.fx * x / z3);
          }
          if (clamp_y) {
            dp.z() += d_J(1, 2) * (c.fy * ty / z3);
          } else {
            dp.y() += d_J(1, 2) * (-c.fy / z2);
            dp.z() += d_J(1, 2) * (2.0f * c.fy * y / z3);
          }
          // 2D mean and the depth channel.
          dp.x() += g2[kDu] * c.fx / z;
          dp.y() += g2[kDv] * c.fy / z;
          dp.z() += g2[kDu] * (-c.fx * x / z2) + g2[kDv] * (-c.fy * y / z2) + g2[kDz];
          grads->means[i] = c.W.transpose() * dp;

          // Sigma3 = M M^T with M = R S.
          const Mat3f d_M = 2.0f * d_s3 * M;
          const Mat3f Rt_dM = R.transpose() * d_M;
          for (int k = 0; k < 3; ++k) grads->log_scales[i][k] = Rt_dM(k, k) * s[k];
          const Mat3f d_R = d_M * s.asDiagonal();
          const float w = q[0], qx = q[1], qy = q[2], qz = q[3];
          Vec4f dq;
          dq[0] = 2 * (-qz * d_R(0, 1) + qy * d_R(0, 2) + qz * d_R(1, 0) - qx * d_R(1, 2) -
                       qy * d_R(2, 0) + qx * d_R(2, 1));
          dq[1] = 2 * (qy * d_R(0, 1) + qz * d_R(0, 2) + qy * d_R(1, 0) - 2 * qx * d_R(1, 1) -
                       w * d_R(1, 2) + qz * d_R(2, 0) + w * d_R(2, 1) - 2 * qx * d_R(2, 2));
          dq[2] = 2 * (-2 * qy * d_R(0, 0) + qx * d_R(0, 1) + w * d_R(0, 2) + qx * d_R(1, 0) +
                       qz * d_R(1, 2) - w * d_R(2, 0) + qz * d_R(2, 1) - 2 * qy * d_R(2, 2));
          dq[3] = 2 * (-2 * qz * d_R(0, 0) - w * d_R(0, 1) + qx * d_R(0, 2) + w * d_R(1, 0) -
                       2 * qz * d_R(1, 1) + qy * d_R(1, 2) + qx * d_R(2, 0) + qy * d_R(2, 1));
          grads->rotations[i] = (dq - q * q.dot(dq)) / qn;
        }
      },
      256);
}

}  // namespace nsl::gsmap
