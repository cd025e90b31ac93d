#include "nslslam/gsmap/rasterizer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>

#include "nslslam/core/error.h"

#include "raster_kernels.h"
#include "raster_simd.h"

namespace nsl::gsmap {
namespace {

using Mat3f = Eigen::Matrix3f;

// Layout of the per-pair screen-space gradient sums.
enum G2 { kDu = 0, kDv, kDa, kDb, kDc, kDop, kDr, kDg, kDbl, kDz, kG2Size };  // in Sum4 order

// Gaussians are projected in blocks of this many; each block lists its own (tile, Gaussian) pairs.
constexpr size_t kBlock = 2048;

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

// Smallest a dx^2 + 2 b dx dy + c dy^2 (positive definite) over the box [X0, X1] x [Y0, Y1].
float BoxMinQuadratic(float a, float b, float c, float X0, float X1, float Y0, float Y1) {
  if (X0 <= 0 && X1 >= 0 && Y0 <= 0 && Y1 >= 0) return 0;
  // The minimum lies on the boundary: minimise along each edge.
  const auto q = [&](float dx, float dy) { return a * dx * dx + 2 * b * dx * dy + c * dy * dy; };
  float best = std::numeric_limits<float>::infinity();
  for (const float X : {X0, X1}) best = std::min(best, q(X, std::clamp(-b * X / c, Y0, Y1)));
  for (const float Y : {Y0, Y1}) best = std::min(best, q(std::clamp(-b * Y / a, X0, X1), Y));
  return best;
}

// Projection terms of four Gaussians at once (lanes), shared by the forward and backward
// passes: camera-frame mean, T = J W with the Jacobian at x/z and y/z clamped to the guard band,
// the rotation of the normalised quaternion, the scales and TM = T R S (Sigma2 = TM TM^T +
// dilation I).
struct Geo4 {
  F4 pc[3], inv_z, rx, ry, crx, cry;
  F4 T[2][3];
  F4 q[4], q_norm;
  F4 R[3][3];
  F4 s[3];
  F4 TM[2][3];
};

inline void Project4(const CameraTerms& c, const GaussianParams& params, const size_t idx[4],
                     Geo4* g) {
  const auto gather = [&](auto get) {
    return Make4(get(idx[0]), get(idx[1]), get(idx[2]), get(idx[3]));
  };
  F4 mean[3], ls[3], qr[4];
  for (int k = 0; k < 3; ++k) {
    mean[k] = gather([&](size_t i) { return params.means[i][k]; });
    ls[k] = gather([&](size_t i) { return params.log_scales[i][k]; });
  }
  for (int k = 0; k < 4; ++k) qr[k] = gather([&](size_t i) { return params.rotations[i][k]; });
  for (int r = 0; r < 3; ++r) {
    g->pc[r] = Set1(c.W(r, 0)) * mean[0] + Set1(c.W(r, 1)) * mean[1] + Set1(c.W(r, 2)) * mean[2] +
               Set1(c.t[r]);
  }
  const F4 one = Set1(1.0f), two = Set1(2.0f), zero = Set1(0.0f);
  g->inv_z = one / g->pc[2];
  g->rx = g->pc[0] * g->inv_z;
  g->ry = g->pc[1] * g->inv_z;
  g->crx = Min(Max(g->rx, Set1(-c.lim_x)), Set1(c.lim_x));
  g->cry = Min(Max(g->ry, Set1(-c.lim_y)), Set1(c.lim_y));
  const F4 fx = Set1(c.fx), fy = Set1(c.fy);
  const F4 j00 = fx * g->inv_z, j02 = (zero - fx) * g->crx * g->inv_z;
  const F4 j11 = fy * g->inv_z, j12 = (zero - fy) * g->cry * g->inv_z;
  for (int k = 0; k < 3; ++k) {
    g->T[0][k] = j00 * Set1(c.W(0, k)) + j02 * Set1(c.W(2, k));
    g->T[1][k] = j11 * Set1(c.W(1, k)) + j12 * Set1(c.W(2, k));
  }
  g->q_norm = Sqrt(qr[0] * qr[0] + qr[1] * qr[1] + qr[2] * qr[2] + qr[3] * qr[3]);
  const F4 inv_n = one / g->q_norm;
  for (int k = 0; k < 4; ++k) g->q[k] = qr[k] * inv_n;
  const F4 qw = g->q[0], qx = g->q[1], qy = g->q[2], qz = g->q[3];
  F4(&R)[3][3] = g->R;
  R[0][0] = one - two * (qy * qy + qz * qz);
  R[0][1] = two * (qx * qy - qw * qz);
  R[0][2] = two * (qx * qz + qw * qy);
  R[1][0] = two * (qx * qy + qw * qz);
  R[1][1] = one - two * (qx * qx + qz * qz);
  R[1][2] = two * (qy * qz - qw * qx);
  R[2][0] = two * (qx * qz - qw * qy);
  R[2][1] = two * (qy * qz + qw * qx);
  R[2][2] = one - two * (qx * qx + qy * qy);
  for (int k = 0; k < 3; ++k) {
    g->s[k] = Exp4(ls[k]);
    for (int r = 0; r < 2; ++r) {
      g->TM[r][k] = (g->T[r][0] * R[0][k] + g->T[r][1] * R[1][k] + g->T[r][2] * R[2][k]) * g->s[k];
    }
  }
}

}  // namespace

float RasterExp(float x) {
  float l[4];
  Store(l, Exp4(Set1(x)));
  return l[0];
}

void RasterOptions::Validate() const {
  Require(tile_size >= 4 && tile_size <= 64, "gsmap.raster.tile_size must be in [4, 64]");
  Require(near_plane > 0, "gsmap.raster.near_plane must be positive");
  Require(max_alpha > 0 && max_alpha < 1, "gsmap.raster.max_alpha must be in (0, 1)");
  Require(min_alpha >= 0 && min_alpha < max_alpha,
          "gsmap.raster.min_alpha must be in [0, max_alpha)");
  Require(min_transmittance >= 0 && min_transmittance < 1,
          "gsmap.raster.min_transmittance must be in [0, 1)");
  Require(dilation >= 0, "gsmap.raster.dilation must be non-negative");
  Require(radius_sigmas > 0, "gsmap.raster.radius_sigmas must be positive");
}

std::string RasterKernelName() {
#if defined(__x86_64__) || defined(__i386__)
  if (kernels::Avx2Kernels() != nullptr && __builtin_cpu_supports("avx2")) return "avx2";
#endif
  return kernels::Sse2Kernels().name;
}

namespace {
const kernels::Kernels& PickKernels(const std::string& name) {
  const std::string best = RasterKernelName();
  if (name == "avx2") {
    Require(best == "avx2", "rasterizer: the avx2 kernels are not available on this CPU/build");
    return *kernels::Avx2Kernels();
  }
  if (name == kernels::Sse2Kernels().name) return kernels::Sse2Kernels();
  Require(name == "auto", "rasterizer: unknown kernel '", name, "' (auto, avx2, sse2)");
  if (best == "avx2") return *kernels::Avx2Kernels();
  return kernels::Sse2Kernels();
}
}  // namespace

Rasterizer::Rasterizer(const RasterOptions& options, const std::string& kernel)
    : options_(options) {
  options_.Validate();
  kernels_ = &PickKernels(kernel);
}

const char* Rasterizer::kernel() const { return kernels_->name; }

kernels::TileArgs Rasterizer::TileArgsOf(const GaussianParams& params, size_t t, int W, int H,
                                         int stride) const {
  const int ts = options_.tile_size;
  const int tx = static_cast<int>(t) % tiles_x_, ty = static_cast<int>(t) / tiles_x_;
  kernels::TileArgs a;
  a.bx = tx * ts;
  a.by = ty * ts;
  a.ex = std::min(W, a.bx + ts);
  a.ey = std::min(H, a.by + ts);
  a.tile_size = ts;
  a.stride = stride;
  a.image_width = W;
  a.ids = tile_ids_.data() + tile_begin_[t];
  a.pairs = tile_pairs_.data() + tile_begin_[t];
  a.count = tile_begin_[t + 1] - tile_begin_[t];
  a.projected = projected_.data();
  a.limit = limit_.data();
  a.colors = reinterpret_cast<const float*>(params.colors.data());
  a.max_alpha = options_.max_alpha;
  a.min_alpha = options_.min_alpha;
  a.min_transmittance = options_.min_transmittance;
  return a;
}

void Rasterizer::Project(const GaussianParams& params, const RenderView& view, ThreadPool& pool) {
  const CameraTerms c = Terms(view);
  const int W = view.camera.width, H = view.camera.height;
  const int ts = options_.tile_size;
  tiles_x_ = (W + ts - 1) / ts;
  tiles_y_ = (H + ts - 1) / ts;
  const size_t n = params.size();
  projected_.resize(n);
  pair_begin_.resize(n);
  pair_count_.resize(n);
  limit_.resize(n);
  const size_t num_blocks = (n + kBlock - 1) / kBlock;
  block_tiles_.resize(num_blocks);
  const float min_alpha = options_.min_alpha;
  pool.ParallelFor(
      num_blocks,
      [&](size_t bb, size_t be) {
        for (size_t blk = bb; blk < be; ++blk) {
          std::vector<uint32_t>& tiles = block_tiles_[blk];
          tiles.clear();
          const size_t ib = blk * kBlock, ie = std::min(n, ib + kBlock);
          // Four Gaussians at a time up to the 2D covariance, then per Gaussian.
          for (size_t i4 = ib; i4 < ie; i4 += 4) {
            size_t idx[4];
            for (size_t j = 0; j < 4; ++j) idx[j] = std::min(i4 + j, ie - 1);
            Geo4 g;
            Project4(c, params, idx, &g);
            const F4 logit = Make4(params.opacity_logits[idx[0]], params.opacity_logits[idx[1]],
                                   params.opacity_logits[idx[2]], params.opacity_logits[idx[3]]);
            const F4(&TM)[2][3] = g.TM;
            const F4(&pc)[3] = g.pc;
            const F4 inv_z = g.inv_z, fx = Set1(c.fx), fy = Set1(c.fy);
            const F4 one4 = Set1(1.0f), zero4 = Set1(0.0f);
            const F4 dil = Set1(options_.dilation);
            const F4 A4 = TM[0][0] * TM[0][0] + TM[0][1] * TM[0][1] + TM[0][2] * TM[0][2] + dil;
            const F4 B4 = TM[0][0] * TM[1][0] + TM[0][1] * TM[1][1] + TM[0][2] * TM[1][2];
            const F4 C4 = TM[1][0] * TM[1][0] + TM[1][1] * TM[1][1] + TM[1][2] * TM[1][2] + dil;
            const F4 det4 = A4 * C4 - B4 * B4;
            const F4 mid = Set1(0.5f) * (A4 + C4);
            const F4 lambda = mid + Sqrt(Max(Set1(0.1f), mid * mid - det4));
            const F4 r4 = Set1(options_.radius_sigmas) * Sqrt(lambda);
            const F4 u4 = fx * pc[0] * inv_z + Set1(c.cx), v4 = fy * pc[1] * inv_z + Set1(c.cy);
            const F4 inv_det4 = one4 / det4;
            const F4 opacity4 = one4 / (one4 + Exp4(zero4 - logit));
            float lz[4], lu[4], lv[4], la[4], lb[4], lc[4], ldet[4], lr[4], linv[4], lop[4];
            Store(lz, pc[2]);
            Store(lu, u4);
            Store(lv, v4);
            Store(la, A4);
            Store(lb, B4);
            Store(lc, C4);
            Store(ldet, det4);
            Store(lr, r4);
            Store(linv, inv_det4);
            Store(lop, opacity4);
            for (size_t j = 0; j < 4 && i4 + j < ie; ++j) {
              const size_t i = i4 + j;
              Projected& pr = projected_[i];
              pr.visible = false;
              pair_begin_[i] = static_cast<uint32_t>(tiles.size());
              pair_count_[i] = 0;
              if (!(lz[j] > options_.near_plane)) continue;
              const float det = ldet[j];
              if (!(det > 0)) continue;
              const float u = lu[j], v = lv[j], r = lr[j];
              if (!std::isfinite(u) || !std::isfinite(v) || !std::isfinite(r)) continue;
              if (u + r < 0 || v + r < 0 || u - r > static_cast<float>(W) ||
                  v - r > static_cast<float>(H)) {
                continue;
              }
              // max(0, ceil(u - r)) and min(W, floor(u + r) + 1), computed on values clamped to
              // [0, W] first: non-negative, so floor is the truncation and ceil one more where it
              // truncated (the x86-64 baseline has no rounding instruction; std::ceil and
              // std::floor cost a few dozen instructions each).
              const auto ceil_in = [](float f, int size) {
                const float fc = std::min(std::max(f, 0.0f), static_cast<float>(size));
                const int t = static_cast<int>(fc);
                return static_cast<float>(t) < fc ? t + 1 : t;
              };
              const auto floor_in = [](float f, int size) {
                return static_cast<int>(std::min(std::max(f, 0.0f), static_cast<float>(size)));
              };
              pr.x0 = ceil_in(u - r, W);
              pr.x1 = std::min(W, floor_in(u + r, W) + 1);
              pr.y0 = ceil_in(v - r, H);
              pr.y1 = std::min(H, floor_in(v + r, H) + 1);
              if (pr.x0 >= pr.x1 || pr.y0 >= pr.y1) continue;
              pr.u = u;
              pr.v = v;
              pr.z = lz[j];
              pr.conic_a = lc[j] * linv[j];
              pr.conic_b = -lb[j] * linv[j];
              pr.conic_c = la[j] * linv[j];
              pr.opacity = lop[j];
              pr.visible = true;

              // Pixels where alpha can reach min_alpha have d^T Conic d <= 2 ln(opacity /
              // min_alpha); the limit widens that by a margin covering the float rounding of the
              // kernels' quadratic form (relative error up to a few ulp times the conditioning
              // bound e). Tiles and row spans outside it are skipped.
              float limit = std::numeric_limits<float>::infinity();
              if (min_alpha > 0) {
                const float ca = pr.conic_a, cb = pr.conic_b, cc = pr.conic_c;
                const float e = (ca + cc + 2 * std::abs(cb)) * (ca + cc) * det;
                limit = (2.0f * std::log(pr.opacity / min_alpha) + 1e-3f) * (1.001f + 1e-5f * e) +
                        1e-3f;
                if (!std::isfinite(limit)) limit = std::numeric_limits<float>::infinity();
              }
              limit_[i] = limit;
              const int tx0 = pr.x0 / ts, tx1 = (pr.x1 - 1) / ts;
              const int ty0 = pr.y0 / ts, ty1 = (pr.y1 - 1) / ts;
              if (tx0 == tx1 && ty0 == ty1) {
                tiles.push_back(static_cast<uint32_t>(ty0 * tiles_x_ + tx0));
              } else {
                const float ca = pr.conic_a, cb = pr.conic_b, cc = pr.conic_c;
                for (int ty = ty0; ty <= ty1; ++ty) {
                  const float Y0 = static_cast<float>(std::max(ty * ts, pr.y0)) - v;
                  const float Y1 = static_cast<float>(std::min(ty * ts + ts, pr.y1) - 1) - v;
                  for (int tx = tx0; tx <= tx1; ++tx) {
                    const float X0 = static_cast<float>(std::max(tx * ts, pr.x0)) - u;
                    const float X1 = static_cast<float>(std::min(tx * ts + ts, pr.x1) - 1) - u;
                    if (!(BoxMinQuadratic(ca, cb, cc, X0, X1, Y0, Y1) > limit)) {
                      tiles.push_back(static_cast<uint32_t>(ty * tiles_x_ + tx));
                    }
                  }
                }
              }
              pair_count_[i] = static_cast<uint32_t>(tiles.size()) - pair_begin_[i];
            }
          }
        }
      },
      1);
}

void Rasterizer::Bin(ThreadPool& pool) {
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  const size_t num_blocks = block_tiles_.size();
  block_base_.resize(num_blocks);
  size_t total = 0;
  tile_begin_.assign(num_tiles + 1, 0);
  for (size_t b = 0; b < num_blocks; ++b) {
    block_base_[b] = static_cast<uint32_t>(total);
    total += block_tiles_[b].size();
    for (const uint32_t t : block_tiles_[b]) ++tile_begin_[t + 1];
  }
  Require(total < std::numeric_limits<uint32_t>::max(), "render: too many Gaussian-tile pairs");
  std::partial_sum(tile_begin_.begin(), tile_begin_.end(), tile_begin_.begin());
  // Counting sort by tile; stable, so every tile's entries are in id order.
  scratch_ids_.resize(total);
  scratch_pairs_.resize(total);
  tile_ids_.resize(total);
  tile_pairs_.resize(total);
  std::vector<uint32_t> fill(tile_begin_.begin(), tile_begin_.end() - 1);
  const size_t n = projected_.size();
  for (size_t i = 0; i < n; ++i) {
    const uint32_t count = pair_count_[i];
    if (count == 0) continue;
    const size_t blk = i / kBlock;
    const uint32_t* tiles = block_tiles_[blk].data() + pair_begin_[i];
    const uint32_t base = block_base_[blk] + pair_begin_[i];
    for (uint32_t j = 0; j < count; ++j) {
      const uint32_t pos = fill[tiles[j]]++;
      scratch_ids_[pos] = static_cast<uint32_t>(i);
      scratch_pairs_[pos] = base + j;
    }
  }
  // Per tile, by (depth, id). The entries are in id order, so a stable LSD radix sort on the
  // depth bits alone (positive floats order as their bit patterns) gives (depth, id) order, the
  // same as comparison-sorting (depth bits, rank) keys; a byte shared by every entry of the tile
  // (the depths' exponent bits, mostly) costs no pass.
  pool.ParallelFor(num_tiles, [&](size_t b, size_t e) {
    std::vector<uint64_t> keys, tmp;  // depth bits << 32 | rank in the id-ordered list
    uint32_t hist[4][256];
    for (size_t t = b; t < e; ++t) {
      const uint32_t lb = tile_begin_[t], le = tile_begin_[t + 1], count = le - lb;
      if (count == 0) continue;
      keys.resize(count);
      tmp.resize(count);
      std::memset(hist, 0, sizeof(hist));
      for (uint32_t k = 0; k < count; ++k) {
        uint32_t zbits;
        std::memcpy(&zbits, &projected_[scratch_ids_[lb + k]].z, 4);
        keys[k] = (static_cast<uint64_t>(zbits) << 32) | k;
        for (int d = 0; d < 4; ++d) ++hist[d][(zbits >> (8 * d)) & 255u];
      }
      uint64_t* src = keys.data();
      uint64_t* dst = tmp.data();
      for (int d = 0; d < 4; ++d) {
        const int shift = 32 + 8 * d;
        uint32_t* h = hist[d];
        if (h[(src[0] >> shift) & 255u] == count) continue;  // one bucket: already in order
        uint32_t sum = 0;
        for (int v = 0; v < 256; ++v) {
          const uint32_t c = h[v];
          h[v] = sum;
          sum += c;
        }
        for (uint32_t k = 0; k < count; ++k) dst[h[(src[k] >> shift) & 255u]++] = src[k];
        std::swap(src, dst);
      }
      for (uint32_t k = 0; k < count; ++k) {
        const uint32_t from = lb + static_cast<uint32_t>(src[k] & 0xffffffffu);
        tile_ids_[lb + k] = static_cast<int32_t>(scratch_ids_[from]);
        tile_pairs_[lb + k] = scratch_pairs_[from];
      }
    }
  });
  ScheduleTiles();
}

void Rasterizer::ScheduleTiles() {
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  tile_order_.resize(num_tiles);
  std::iota(tile_order_.begin(), tile_order_.end(), 0u);
  std::stable_sort(tile_order_.begin(), tile_order_.end(), [&](uint32_t a, uint32_t b) {
    return tile_begin_[a + 1] - tile_begin_[a] > tile_begin_[b + 1] - tile_begin_[b];
  });
}

const RenderOutput& Rasterizer::Forward(const GaussianParams& params, const RenderView& view,
                                        ThreadPool& pool) {
  view.camera.Validate("render camera");
  Require(view.cam_from_world.AllFinite(), "render: camera pose is not finite");
  const int W = view.camera.width, H = view.camera.height;
  Project(params, view, pool);
  Bin(pool);
  out_.color.Reset(W, H, Vec3f::Zero());
  out_.depth.Reset(W, H, 0.0f);
  out_.alpha.Reset(W, H, 0.0f);
  final_t_.Reset(W, H, 1.0f);
  n_processed_.Reset(W, H, 0);
  const int ts = options_.tile_size;
  const int stride = kernels::TileStride(ts, kernels_->lanes);
  const size_t tile_px = static_cast<size_t>(stride) * ts;
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  std::atomic<uint64_t> evaluations{0};
  std::atomic<size_t> next_tile{0};
  kernels::ForwardOut fo;
  fo.color = reinterpret_cast<float*>(out_.color.data());
  fo.depth = out_.depth.data();
  fo.alpha = out_.alpha.data();
  fo.final_t = final_t_.data();
  fo.n_processed = n_processed_.data();
  pool.ParallelFor(
      static_cast<size_t>(pool.size()),
      [&](size_t, size_t) {
        std::vector<float> f(kernels::kForwardFloatBuffers * tile_px);
        std::vector<int32_t> i32(tile_px);
        std::vector<uint64_t> rows(static_cast<size_t>(ts));
        const kernels::Scratch scratch{f.data(), i32.data(), rows.data()};
        uint64_t evals = 0;
        for (size_t j; (j = next_tile.fetch_add(1)) < num_tiles;) {
          const kernels::TileArgs a = TileArgsOf(params, tile_order_[j], W, H, stride);
          evals += kernels_->forward_tile(a, fo, scratch);
        }
        evaluations += evals;
      },
      1);
  evaluations_ = evaluations.load();
  return out_;
}

void Rasterizer::Backward(const GaussianParams& params, const RenderView& view,
                          const Image<Vec3f>& d_color, const ImageF32& d_depth,
                          const ImageF32& d_alpha, GaussianGrads* grads, ThreadPool& pool) {
  const int W = view.camera.width, H = view.camera.height;
  Require(out_.color.SameSize(W, H) && projected_.size() == params.size(),
          "Rasterizer::Backward must follow Forward with the same Gaussians and view");
  Require(d_color.empty() || d_color.SameSize(W, H),
          "Backward: colour gradient has the wrong size");
  Require(d_depth.empty() || d_depth.SameSize(W, H), "Backward: depth gradient has the wrong size");
  Require(d_alpha.empty() || d_alpha.SameSize(W, H), "Backward: alpha gradient has the wrong size");
  const size_t n = params.size();
  const int ts = options_.tile_size;
  const int stride = kernels::TileStride(ts, kernels_->lanes);
  const size_t tile_px = static_cast<size_t>(stride) * ts;
  const size_t num_tiles = static_cast<size_t>(tiles_x_) * tiles_y_;
  pair_grad2d_.resize(tile_pairs_.size() * kG2Size);

  // 1. Back to front per tile: screen-space gradients, summed per list entry.
  kernels::BackwardIn bi;
  bi.d_color = d_color.empty() ? nullptr : reinterpret_cast<const float*>(d_color.data());
  bi.d_depth = d_depth.empty() ? nullptr : d_depth.data();
  bi.d_alpha = d_alpha.empty() ? nullptr : d_alpha.data();
  bi.final_t = final_t_.data();
  bi.n_processed = n_processed_.data();
  bi.pair_grad2d = pair_grad2d_.data();
  std::atomic<size_t> next_tile{0};
  pool.ParallelFor(
      static_cast<size_t>(pool.size()),
      [&](size_t, size_t) {
        std::vector<float> f(kernels::kBackwardFloatBuffers * tile_px);
        std::vector<int32_t> i32(tile_px);
        std::vector<uint64_t> rows(static_cast<size_t>(ts));
        const kernels::Scratch scratch{f.data(), i32.data(), rows.data()};
        for (size_t j; (j = next_tile.fetch_add(1)) < num_tiles;) {
          const kernels::TileArgs a = TileArgsOf(params, tile_order_[j], W, H, stride);
          kernels_->backward_tile(a, bi, scratch);
        }
      },
      1);

  // 2. Per Gaussian: sum its pairs, then through the projection to the raw parameters.
  if (grads->means.size() != n || grads->log_scales.size() != n || grads->colors.size() != n ||
      grads->rotations.size() != n || grads->opacity_logits.size() != n) {
    grads->Reset(n);
  }
  const CameraTerms c = Terms(view);
  const size_t num_quads = (n + 3) / 4;
  pool.ParallelFor(
      num_quads,
      [&](size_t qb, size_t qe) {
        const F4 zero = Set1(0.0f), two = Set1(2.0f), half = Set1(0.5f);
        const F4 fx = Set1(c.fx), fy = Set1(c.fy), m_fx = Set1(-c.fx), m_fy = Set1(-c.fy);
        for (size_t qd = qb; qd < qe; ++qd) {
          // Per lane: the pair sums, colour and opacity (four Gaussians, fewer at the end).
          const size_t i4 = qd * 4;
          size_t idx[4];
          alignas(16) float g2[kG2Size][4] = {};
          float ca_l[4] = {}, cb_l[4] = {}, cc_l[4] = {};
          bool live[4] = {};
          for (size_t j = 0; j < 4; ++j) {
            const size_t i = std::min(i4 + j, n - 1);
            idx[j] = i;
            if (i4 + j >= n) continue;
            const Projected& pr = projected_[i];
            if (!pr.visible) {
              grads->means[i].setZero();
              grads->log_scales[i].setZero();
              grads->colors[i].setZero();
              grads->rotations[i].setZero();
              grads->opacity_logits[i] = 0;
              continue;
            }
            live[j] = true;
            float sum[kG2Size] = {};
            const size_t first = block_base_[i / kBlock] + pair_begin_[i];
            for (uint32_t p = 0; p < pair_count_[i]; ++p) {
              const float* a = &pair_grad2d_[(first + p) * kG2Size];
              for (int k = 0; k < kG2Size; ++k) sum[k] += a[k];
            }
            for (int k = 0; k < kG2Size; ++k) g2[k][j] = sum[k];
            grads->colors[i] = Vec3f(sum[kDr], sum[kDg], sum[kDbl]);
            grads->opacity_logits[i] = sum[kDop] * pr.opacity * (1.0f - pr.opacity);
            ca_l[j] = pr.conic_a;
            cb_l[j] = pr.conic_b;
            cc_l[j] = pr.conic_c;
          }
          if (!(live[0] || live[1] || live[2] || live[3])) continue;
          Geo4 g;
          Project4(c, params, idx, &g);
          F4 G[kG2Size];
          for (int k = 0; k < kG2Size; ++k) G[k] = Load(g2[k]);
          const F4 ca = Load(ca_l), cb = Load(cb_l), cc = Load(cc_l);
          const F4(&T)[2][3] = g.T;
          const F4(&TM)[2][3] = g.TM;
          const F4(&R)[3][3] = g.R;

          // Conic -> 2D covariance: dSigma2 = -Conic dConic Conic.
          const F4 hb = half * G[kDb];
          const F4 X00 = ca * G[kDa] + cb * hb, X01 = ca * hb + cb * G[kDc];
          const F4 X10 = cb * G[kDa] + cc * hb, X11 = cb * hb + cc * G[kDc];
          const F4 S00 = zero - (X00 * ca + X01 * cb), S01 = zero - (X00 * cb + X01 * cc);
          const F4 S10 = zero - (X10 * ca + X11 * cb), S11 = zero - (X10 * cb + X11 * cc);
          // Sigma2 = TM TM^T + dilation I with TM = T M, M = R S.
          F4 dTM[2][3], dT[2][3], dM[3][3];
          for (int k = 0; k < 3; ++k) {
            dTM[0][k] = two * (S00 * TM[0][k] + S01 * TM[1][k]);
            dTM[1][k] = two * (S10 * TM[0][k] + S11 * TM[1][k]);
          }
          for (int r = 0; r < 2; ++r)
            for (int j = 0; j < 3; ++j) {
              dT[r][j] = dTM[r][0] * R[j][0] * g.s[0] + dTM[r][1] * R[j][1] * g.s[1] +
                         dTM[r][2] * R[j][2] * g.s[2];
            }
          for (int j = 0; j < 3; ++j)
            for (int k = 0; k < 3; ++k) dM[j][k] = T[0][j] * dTM[0][k] + T[1][j] * dTM[1][k];
          // T = J W: the used entries of dJ = dT W^T.
          const auto w_row_dot = [&](const F4(&v)[3], int r) {
            return v[0] * Set1(c.W(r, 0)) + v[1] * Set1(c.W(r, 1)) + v[2] * Set1(c.W(r, 2));
          };
          const F4 dJ00 = w_row_dot(dT[0], 0), dJ02 = w_row_dot(dT[0], 2);
          const F4 dJ11 = w_row_dot(dT[1], 1), dJ12 = w_row_dot(dT[1], 2);
          const F4 x = g.pc[0], y = g.pc[1];
          const F4 iz = g.inv_z, iz2 = iz * iz, iz3 = iz2 * iz;
          const F4 clamp_x = Or(Less(g.rx, Set1(-c.lim_x)), Less(Set1(c.lim_x), g.rx));
          const F4 clamp_y = Or(Less(g.ry, Set1(-c.lim_y)), Less(Set1(c.lim_y), g.ry));
          F4 dpz = dJ00 * (m_fx * iz2) + dJ11 * (m_fy * iz2);
          // J02 = -fx L / z when x/z is clamped to L, -fx x / z^2 otherwise (same for y).
          dpz = dpz + Select(clamp_x, dJ02 * (fx * g.crx * iz2), dJ02 * (two * fx * x * iz3));
          dpz = dpz + Select(clamp_y, dJ12 * (fy * g.cry * iz2), dJ12 * (two * fy * y * iz3));
          F4 dpx = AndNot(clamp_x, dJ02 * (m_fx * iz2));
          F4 dpy = AndNot(clamp_y, dJ12 * (m_fy * iz2));
          // 2D mean (u = fx x / z + cx) and the depth channel.
          dpx = dpx + G[kDu] * fx * iz;
          dpy = dpy + G[kDv] * fy * iz;
          dpz = dpz + G[kDu] * (m_fx * x * iz2) + G[kDv] * (m_fy * y * iz2) + G[kDz];
          F4 gm[3], gl[3], dR[3][3];
          for (int k = 0; k < 3; ++k) {
            gm[k] = Set1(c.W(0, k)) * dpx + Set1(c.W(1, k)) * dpy + Set1(c.W(2, k)) * dpz;
            // M = R S.
            gl[k] = (R[0][k] * dM[0][k] + R[1][k] * dM[1][k] + R[2][k] * dM[2][k]) * g.s[k];
            for (int j = 0; j < 3; ++j) dR[j][k] = dM[j][k] * g.s[k];
          }
          const F4 w = g.q[0], qx = g.q[1], qy = g.q[2], qz = g.q[3];
          F4 dq[4];
          dq[0] = two * (qy * dR[0][2] - qz * dR[0][1] + qz * dR[1][0] - qx * dR[1][2] -
                         qy * dR[2][0] + qx * dR[2][1]);
          dq[1] = two * (qy * dR[0][1] + qz * dR[0][2] + qy * dR[1][0] - two * qx * dR[1][1] -
                         w * dR[1][2] + qz * dR[2][0] + w * dR[2][1] - two * qx * dR[2][2]);
          dq[2] = two * (qx * dR[0][1] - two * qy * dR[0][0] + w * dR[0][2] + qx * dR[1][0] +
                         qz * dR[1][2] - w * dR[2][0] + qz * dR[2][1] - two * qy * dR[2][2]);
          dq[3] = two * (qx * dR[0][2] - two * qz * dR[0][0] - w * dR[0][1] + w * dR[1][0] -
                         two * qz * dR[1][1] + qy * dR[1][2] + qx * dR[2][0] + qy * dR[2][1]);
          const F4 q_dot = w * dq[0] + qx * dq[1] + qy * dq[2] + qz * dq[3];
          float lm[3][4], lls[3][4], lr[4][4];
          for (int k = 0; k < 3; ++k) {
            Store(lm[k], gm[k]);
            Store(lls[k], gl[k]);
          }
          for (int k = 0; k < 4; ++k) Store(lr[k], (dq[k] - g.q[k] * q_dot) / g.q_norm);
          for (size_t j = 0; j < 4; ++j) {
            if (!live[j]) continue;
            const size_t i = i4 + j;
            grads->means[i] = Vec3f(lm[0][j], lm[1][j], lm[2][j]);
            grads->log_scales[i] = Vec3f(lls[0][j], lls[1][j], lls[2][j]);
            grads->rotations[i] = Vec4f(lr[0][j], lr[1][j], lr[2][j], lr[3][j]);
          }
        }
      },
      64);
}

}  // namespace nsl::gsmap
