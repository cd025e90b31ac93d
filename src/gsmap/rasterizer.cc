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

kernels::CameraArgs Terms(const RenderView& view) {
  kernels::CameraArgs c;
  const Mat3f W = view.cam_from_world.Rotation().cast<float>();
  const Vec3f t = view.cam_from_world.Translation().cast<float>();
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) c.W[3 * r + k] = W(r, k);
    c.t[r] = t[r];
  }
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

kernels::GaussianArrays Arrays(const GaussianParams& p) {
  kernels::GaussianArrays g;
  g.means = reinterpret_cast<const float*>(p.means.data());
  g.log_scales = reinterpret_cast<const float*>(p.log_scales.data());
  g.rotations = reinterpret_cast<const float*>(p.rotations.data());
  g.opacity_logits = p.opacity_logits.data();
  return g;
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
  // "sse2" names the four-lane set on every build (plain arrays, named "scalar", off x86).
  if (name == "sse2" || name == kernels::Sse2Kernels().name) return kernels::Sse2Kernels();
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
  const kernels::CameraArgs c = Terms(view);
  const kernels::GaussianArrays ga = Arrays(params);
  const size_t lanes = static_cast<size_t>(kernels_->lanes);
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
          // `lanes` Gaussians at a time up to the 2D covariance, then per Gaussian.
          for (size_t i4 = ib; i4 < ie; i4 += lanes) {
            size_t idx[kernels::kMaxLanes];
            for (size_t j = 0; j < lanes; ++j) idx[j] = std::min(i4 + j, ie - 1);
            float out[10 * kernels::kMaxLanes];
            kernels_->project(c, ga, idx, options_.dilation, options_.radius_sigmas, out);
            const float *lz = out, *lu = out + lanes, *lv = out + 2 * lanes, *la = out + 3 * lanes,
                        *lb = out + 4 * lanes, *lc = out + 5 * lanes, *ldet = out + 6 * lanes,
                        *lr = out + 7 * lanes, *linv = out + 8 * lanes, *lop = out + 9 * lanes;
            for (size_t j = 0; j < lanes && i4 + j < ie; ++j) {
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
  const kernels::CameraArgs c = Terms(view);
  const kernels::GaussianArrays ga = Arrays(params);
  const size_t lanes = static_cast<size_t>(kernels_->lanes);
  const size_t num_groups = (n + lanes - 1) / lanes;
  pool.ParallelFor(
      num_groups,
      [&](size_t qb, size_t qe) {
        for (size_t qd = qb; qd < qe; ++qd) {
          // Per lane: the pair sums, colour and opacity (`lanes` Gaussians, fewer at the end).
          const size_t i4 = qd * lanes;
          size_t idx[kernels::kMaxLanes];
          float g2[kG2Size * kernels::kMaxLanes] = {};
          float conic[3 * kernels::kMaxLanes] = {};
          bool live[kernels::kMaxLanes] = {};
          bool any = false;
          for (size_t j = 0; j < lanes; ++j) {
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
            live[j] = any = true;
            float sum[kG2Size] = {};
            const size_t first = block_base_[i / kBlock] + pair_begin_[i];
            for (uint32_t p = 0; p < pair_count_[i]; ++p) {
              const float* a = &pair_grad2d_[(first + p) * kG2Size];
              for (int k = 0; k < kG2Size; ++k) sum[k] += a[k];
            }
            for (int k = 0; k < kG2Size; ++k) g2[static_cast<size_t>(k) * lanes + j] = sum[k];
            grads->colors[i] = Vec3f(sum[kDr], sum[kDg], sum[kDbl]);
            grads->opacity_logits[i] = sum[kDop] * pr.opacity * (1.0f - pr.opacity);
            conic[j] = pr.conic_a;
            conic[lanes + j] = pr.conic_b;
            conic[2 * lanes + j] = pr.conic_c;
          }
          if (!any) continue;
          float out[10 * kernels::kMaxLanes];
          kernels_->project_backward(c, ga, idx, g2, conic, out);
          for (size_t j = 0; j < lanes; ++j) {
            if (!live[j]) continue;
            const size_t i = i4 + j;
            const auto o = [&](int k) { return out[static_cast<size_t>(k) * lanes + j]; };
            grads->means[i] = Vec3f(o(0), o(1), o(2));
            grads->log_scales[i] = Vec3f(o(3), o(4), o(5));
            grads->rotations[i] = Vec4f(o(6), o(7), o(8), o(9));
          }
        }
      },
      64);
}

}  // namespace nsl::gsmap
