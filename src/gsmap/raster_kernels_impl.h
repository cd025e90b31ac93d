// The rasterizer's per-tile compositing loops, included once per lane count by
// raster_kernels_sse2.cc (NSL_RAST_LANES 4) and raster_kernels_avx2.cc (8) with NSL_RAST_NS the
// namespace of that build. No include guard: each translation unit includes it once.
//
// Only local helpers (internal linkage) and compiler builtins are used in the loops, never an
// inline library function: a copy compiled with AVX2 flags could otherwise be the one the
// linker keeps for the whole program.

#include "raster_kernels.h"
#include "raster_simd.h"

namespace nsl::gsmap::kernels {
namespace NSL_RAST_NS {
namespace {

#if NSL_RAST_LANES == 8
using V = F8;
inline V LoadV(const float* p) { return Load8(p); }
inline V LoadIV(const int32_t* p) { return LoadI8(p); }
inline V SetIV(int32_t k) { return SetI8(k); }
inline V RampV() { return Ramp8(); }
#else
using V = F4;
inline V LoadV(const float* p) { return Load(p); }
inline V LoadIV(const int32_t* p) { return LoadI(p); }
inline V SetIV(int32_t k) { return SetI(k); }
inline V RampV() { return Ramp(); }
#endif
constexpr int kLanes = NSL_RAST_LANES;

inline int MinI(int a, int b) { return a < b ? a : b; }
inline int MaxI(int a, int b) { return a > b ? a : b; }
inline float ClampF(float x, float lo, float hi) { return x < lo ? lo : (hi < x ? hi : x); }

// Bits [c0, c1) of a tile row of at most 64 columns (0 <= c0 <= c1 <= 64).
inline uint64_t ColumnBits(int c0, int c1) {
  const int n = c1 - c0;
  return (n >= 64 ? ~uint64_t{0} : (uint64_t{1} << n) - 1) << c0;
}

// Row spans of a Gaussian within [x0, x1): the columns of a row, at offset dy from the mean's
// v, where d^T Conic d <= limit can hold (the roots of a dx^2 + 2 b dy dx + c dy^2 = limit,
// widened by a rounding margin).
// A rectangle no wider than one lane step (narrow) is stepped whole on every row the ellipse
// reaches: its columns cost one step either way, and the roots would cost about half a step. The
// columns it adds lie outside the limit, so their alpha is below min_alpha and the alpha test
// drops them (the images do not change; only more lanes count as evaluated).
struct SpanTerms {
  bool all;     // no limit: every row spans [x0, x1)
  bool narrow;  // x1 - x0 <= kLanes: rows that reach the limit span [x0, x1)
  float a_limit, det_c, neg_b = 0, inv_a = 0, u_lo = 0, u_hi = 0, x0f = 0, x1f = 0;
  int x0, x1;
  SpanTerms(const Projected& p, float limit, int x0_, int x1_) : x0(x0_), x1(x1_) {
    all = !(limit < __builtin_inff());
    narrow = x1 - x0 <= kLanes;
    a_limit = p.conic_a * limit;
    det_c = p.conic_a * p.conic_c - p.conic_b * p.conic_b;
    if (all || narrow) return;  // the roots are never taken
    neg_b = -p.conic_b;
    inv_a = 1.0f / p.conic_a;
    const float margin = 1e-3f + 1e-5f * (__builtin_fabsf(p.u) + static_cast<float>(x1 - x0));
    u_lo = p.u - margin;
    u_hi = p.u + margin;
    x0f = static_cast<float>(x0);
    x1f = static_cast<float>(x1);
  }
  // False when the row holds no such column.
  bool Row(float dy, int* xa, int* xb) const {
    if (all) {
      *xa = x0;
      *xb = x1;
      return true;
    }
    const float disc = a_limit - det_c * dy * dy;
    if (!(disc >= 0)) return false;
    if (narrow) {
      *xa = x0;
      *xb = x1;
      return true;
    }
    const float sq = __builtin_sqrtf(disc), mid = neg_b * dy;
    // Clamped to [x0, x1] before the integer conversions (then ceil and floor by truncation,
    // all values being non-negative).
    const float fa = ClampF(u_lo + (mid - sq) * inv_a, x0f, x1f);
    const float fb = ClampF(u_hi + (mid + sq) * inv_a, x0f, x1f);
    int ia = static_cast<int>(fa);
    if (static_cast<float>(ia) < fa) ++ia;
    const int ib = MinI(x1, static_cast<int>(fb) + 1);
    if (ia >= ib) return false;
    *xa = ia;
    *xb = ib;
    return true;
  }
};

// Gaussian-outer within a tile: each Gaussian touches only the pixels of its rectangle,
// kLanes pixels of a row at a time, and every pixel still composites its Gaussians in list order
// with the arithmetic of the scalar definition.
uint64_t ForwardTile(const TileArgs& a, const ForwardOut& out, const Scratch& s) {
  const int ts = a.tile_size, stride = a.stride;
  const size_t tile_px = static_cast<size_t>(stride) * static_cast<size_t>(ts);
  float* const T = s.f;
  float* const Cr = T + tile_px;
  float* const Cg = Cr + tile_px;
  float* const Cb = Cg + tile_px;
  float* const D = Cb + tile_px;
  float* const A = D + tile_px;
  float* const done = A + tile_px;
  int32_t* const last = s.i;
  uint64_t* const row_done = s.rows;  // bit x: pixel x is done
  for (size_t l = 0; l < tile_px; ++l) T[l] = 1.0f;
  for (size_t l = 0; l < 6 * tile_px; ++l) Cr[l] = 0.0f;  // C, D, A and done
  for (size_t l = 0; l < tile_px; ++l) last[l] = 0;
  for (int r = 0; r < ts; ++r) row_done[r] = 0;

  const V max_alpha = V::Splat(a.max_alpha), min_alpha = V::Splat(a.min_alpha);
  const V min_t = V::Splat(a.min_transmittance), one = V::Splat(1.0f), zero = V::Splat(0.0f);
  const V m_half = V::Splat(-0.5f), ramp = RampV();
  const int bx = a.bx, by = a.by, ex = a.ex, ey = a.ey;
  // Evaluations counted per lane (a lane counts at most one per list entry and row: 32 bits do).
  V evals = SetIV(0);
  int active = (ex - bx) * (ey - by);
  for (uint32_t k = 0; k < a.count && active > 0; ++k) {
    const int32_t id = a.ids[k];
    const Projected& p = a.projected[id];
    const float* col = a.colors + 3 * static_cast<size_t>(id);
    const int x0 = MaxI(bx, p.x0), x1 = MinI(ex, p.x1);
    const int y0 = MaxI(by, p.y0), y1 = MinI(ey, p.y1);
    const V u = V::Splat(p.u), ca = V::Splat(p.conic_a), cb = V::Splat(p.conic_b);
    const V op = V::Splat(p.opacity), cr = V::Splat(col[0]), cg = V::Splat(col[1]),
            cbl = V::Splat(col[2]), z = V::Splat(p.z);
    const V list_pos = SetIV(static_cast<int32_t>(k) + 1);
    const SpanTerms span(p, a.limit[id], x0, x1);
    const uint64_t rect_bits = ColumnBits(x0 - bx, x1 - bx);
    // One lane step of row y at tile column c.
    const auto step = [&](int y, int row, int c, V fx1, V dy, V cdy2) {
      const int l = row + c;
      const V xs = V::Splat(static_cast<float>(bx + c)) + ramp;
      V m = AndNot(LoadV(&done[l]), Less(xs, fx1));
      if (Bits(m) == 0) return;
      evals = SubI(evals, m);  // per-lane counts (one instruction, no table look-up)
      const V dx = xs - u;
      const V power = m_half * (ca * dx * dx + cdy2) - cb * dx * dy;
      const V alpha = Min(op * ExpV(power), max_alpha);
      m = And(m, And(LessEq(power, zero), GreaterEq(alpha, min_alpha)));
      if (Bits(m) == 0) return;
      const V Tl = LoadV(&T[l]);
      const V test_t = Tl * (one - alpha);
      const V stop = And(m, Less(test_t, min_t));
      if (const int sb = Bits(stop)) {
        Store(&done[l], Or(LoadV(&done[l]), stop));
        row_done[y - by] |= static_cast<uint64_t>(sb) << c;
        active -= PopCount(sb);
        m = AndNot(stop, m);
      }
      const V w = And(m, alpha * Tl);
      Store(&Cr[l], LoadV(&Cr[l]) + w * cr);
      Store(&Cg[l], LoadV(&Cg[l]) + w * cg);
      Store(&Cb[l], LoadV(&Cb[l]) + w * cbl);
      Store(&D[l], LoadV(&D[l]) + w * z);
      Store(&A[l], LoadV(&A[l]) + w);
      Store(&T[l], Select(m, test_t, Tl));
      StoreI(&last[l], Select(m, list_pos, LoadIV(&last[l])));
    };
    const V fx1_rect = V::Splat(static_cast<float>(x1));
    for (int y = y0; y < y1; ++y) {
      const uint64_t done_bits = row_done[y - by];
      if ((done_bits & rect_bits) == rect_bits) continue;  // the row is done here
      const float dyf = static_cast<float>(y) - p.v;
      int xa, xb;
      if (!span.Row(dyf, &xa, &xb)) continue;
      const V dy = V::Splat(dyf), cdy2 = V::Splat(p.conic_c * dyf * dyf);
      const int row = (y - by) * stride;
      if (span.narrow) {  // one step covers the row (no loop to set up)
        step(y, row, xa - bx, fx1_rect, dy, cdy2);
        continue;
      }
      const int c0 = xa - bx, c1 = xb - bx;
      const uint64_t span_bits = ColumnBits(c0, c1);
      if ((done_bits & span_bits) == span_bits) continue;
      const V fx1 = V::Splat(static_cast<float>(xb));
      for (int c = c0; c < c1; c += kLanes) step(y, row, c, fx1, dy, cdy2);
    }
  }
  for (int y = by; y < ey; ++y) {
    const size_t o = static_cast<size_t>(y) * static_cast<size_t>(a.image_width);
    for (int x = bx; x < ex; ++x) {
      const int l = (y - by) * stride + (x - bx);
      const size_t i = o + static_cast<size_t>(x);
      out.color[3 * i] = Cr[l];
      out.color[3 * i + 1] = Cg[l];
      out.color[3 * i + 2] = Cb[l];
      out.depth[i] = D[l];
      out.alpha[i] = A[l];
      out.final_t[i] = T[l];
      out.n_processed[i] = last[l];
    }
  }
  int32_t lanes[kLanes];
  StoreI(lanes, evals);
  uint64_t total = 0;
  for (int i = 0; i < kLanes; ++i) total += static_cast<uint32_t>(lanes[i]);
  return total;
}

// Back to front, Gaussian-outer within a tile (each pixel sees its Gaussians in reverse list
// order): screen-space gradients, summed per list entry (one Gaussian in one tile).
void BackwardTile(const TileArgs& a, const BackwardIn& in, const Scratch& s) {
  const int ts = a.tile_size, stride = a.stride;
  const size_t tile_px = static_cast<size_t>(stride) * static_cast<size_t>(ts);
  float* const T = s.f;
  float* const acc = T + tile_px;
  float* const dcr = acc + tile_px;
  float* const dcg = dcr + tile_px;
  float* const dcb = dcg + tile_px;
  float* const dd = dcb + tile_px;
  float* const da = dd + tile_px;
  int32_t* const n_proc = s.i;
  uint64_t* const row_max = s.rows;
  for (size_t l = 0; l < tile_px; ++l) T[l] = 1.0f;
  for (size_t l = 0; l < 6 * tile_px; ++l) acc[l] = 0.0f;
  for (size_t l = 0; l < tile_px; ++l) n_proc[l] = 0;
  for (int r = 0; r < ts; ++r) row_max[r] = 0;
  const int bx = a.bx, by = a.by, ex = a.ex, ey = a.ey;
  int32_t max_proc = 0;
  for (int y = by; y < ey; ++y) {
    const size_t o = static_cast<size_t>(y) * static_cast<size_t>(a.image_width);
    for (int x = bx; x < ex; ++x) {
      const int l = (y - by) * stride + (x - bx);
      const size_t i = o + static_cast<size_t>(x);
      if (in.d_color != nullptr) {
        dcr[l] = in.d_color[3 * i];
        dcg[l] = in.d_color[3 * i + 1];
        dcb[l] = in.d_color[3 * i + 2];
      }
      dd[l] = in.d_depth == nullptr ? 0.0f : in.d_depth[i];
      da[l] = in.d_alpha == nullptr ? 0.0f : in.d_alpha[i];
      T[l] = in.final_t[i];
      n_proc[l] = in.n_processed[i];
      max_proc = MaxI(max_proc, n_proc[l]);
      const uint64_t np = static_cast<uint64_t>(n_proc[l]);
      if (np > row_max[y - by]) row_max[y - by] = np;
    }
  }
  for (uint32_t k = static_cast<uint32_t>(max_proc); k < a.count; ++k) {
    float* g = in.pair_grad2d + static_cast<size_t>(a.pairs[k]) * 10;
    for (int c = 0; c < 10; ++c) g[c] = 0.0f;
  }
  const V max_alpha = V::Splat(a.max_alpha), min_alpha = V::Splat(a.min_alpha);
  const V one = V::Splat(1.0f), zero = V::Splat(0.0f), m_half = V::Splat(-0.5f);
  const V ramp = RampV();
  for (int32_t k = max_proc - 1; k >= 0; --k) {
    const int32_t id = a.ids[k];
    const Projected& p = a.projected[id];
    const float* col = a.colors + 3 * static_cast<size_t>(id);
    const int x0 = MaxI(bx, p.x0), x1 = MinI(ex, p.x1);
    const int y0 = MaxI(by, p.y0), y1 = MinI(ey, p.y1);
    const V u = V::Splat(p.u), ca = V::Splat(p.conic_a), cb = V::Splat(p.conic_b),
            cc = V::Splat(p.conic_c);
    const V op = V::Splat(p.opacity), cr = V::Splat(col[0]), cg = V::Splat(col[1]),
            cbl = V::Splat(col[2]), z = V::Splat(p.z);
    const V kk = SetIV(k);
    V s_u = zero, s_v = zero, s_a = zero, s_b = zero, s_c = zero, s_op = zero, s_r = zero,
      s_g = zero, s_bl = zero, s_z = zero;
    const SpanTerms span(p, a.limit[id], x0, x1);
    // One lane step at tile column c with the row's dy: adds the colour, depth and opacity terms
    // and returns false when no lane contributes; else d_power and d_power dx per lane.
    bool touched = false;  // some pixel of the tile composites this entry
    const auto step = [&](int row, int c, V fx1, V dy, V cdy2, V* d_power, V* dp_dx, V* dx) {
      const int l = row + c;
      const V xs = V::Splat(static_cast<float>(bx + c)) + ramp;
      V m = And(GreaterI(LoadIV(&n_proc[l]), kk), Less(xs, fx1));
      if (Bits(m) == 0) return false;
      *dx = xs - u;
      const V power = m_half * (ca * *dx * *dx + cdy2) - cb * *dx * dy;
      const V gauss = ExpV(power);
      const V raw = op * gauss;
      const V alpha = Min(raw, max_alpha);
      m = And(m, And(LessEq(power, zero), GreaterEq(alpha, min_alpha)));
      if (Bits(m) == 0) return false;
      touched = true;
      const V one_m_a = one - alpha;
      const V Tl = Select(m, LoadV(&T[l]) / one_m_a, LoadV(&T[l]));
      Store(&T[l], Tl);  // transmittance in front of this Gaussian
      const V w = And(m, alpha * Tl);
      const V gr = LoadV(&dcr[l]), gg = LoadV(&dcg[l]), gb = LoadV(&dcb[l]);
      const V gd = LoadV(&dd[l]), ga = LoadV(&da[l]);
      s_r = s_r + w * gr;
      s_g = s_g + w * gg;
      s_bl = s_bl + w * gb;
      s_z = s_z + w * gd;
      // dL/dalpha = T (g . (c, z, 1) - g . (what the Gaussians behind composite, divided by
      // the transmittance in front of them)); the pixel's gradient g is fixed, so one running
      // dot product replaces the five running channels behind.
      const V gc = cr * gr + cg * gg + cbl * gb + z * gd + ga;
      const V behind = LoadV(&acc[l]);
      const V d_alpha_px = Tl * (gc - behind);
      Store(&acc[l], Select(m, alpha * gc + one_m_a * behind, behind));
      // Clamped alpha has no gradient.
      const V dap = And(And(m, LessEq(raw, max_alpha)), d_alpha_px);
      s_op = s_op + dap * gauss;
      *d_power = dap * raw;
      *dp_dx = *d_power * *dx;
      return true;
    };
    const V fx1_rect = V::Splat(static_cast<float>(x1));
    for (int y = y0; y < y1; ++y) {
      if (row_max[y - by] <= static_cast<uint64_t>(k)) continue;  // the row ended before
      const float dyf = static_cast<float>(y) - p.v;
      int xa, xb;
      if (!span.Row(dyf, &xa, &xb)) continue;
      const V dy = V::Splat(dyf), cdy2 = V::Splat(p.conic_c * dyf * dyf);
      const int row = (y - by) * stride;
      // d power / d(u, v, a, b, c) = (a dx + b dy, b dx + c dy, -dx^2/2, -dx dy, -dy^2/2).
      V d_power, dp_dx, dx;
      if (span.narrow) {
        // One step covers the row: its terms go straight to the sums (no row sums kept live
        // across a loop, which made the compiler spill).
        if (!step(row, xa - bx, fx1_rect, dy, cdy2, &d_power, &dp_dx, &dx)) continue;
        s_u = s_u + ca * dp_dx + (cb * dy) * d_power;
        s_v = s_v + cb * dp_dx + (cc * dy) * d_power;
        s_a = s_a + m_half * (dp_dx * dx);
        s_b = s_b - dy * dp_dx;
        s_c = s_c + (m_half * dy * dy) * d_power;
        continue;
      }
      // Row sums of d_power, d_power dx and d_power dx^2 (dy is constant on the row).
      const V fx1 = V::Splat(static_cast<float>(xb));
      V p0 = zero, p1 = zero, p2 = zero;
      for (int c = xa - bx; c < xb - bx; c += kLanes) {
        if (!step(row, c, fx1, dy, cdy2, &d_power, &dp_dx, &dx)) continue;
        p0 = p0 + d_power;
        p1 = p1 + dp_dx;
        p2 = p2 + dp_dx * dx;
      }
      s_u = s_u + ca * p1 + (cb * dy) * p0;
      s_v = s_v + cb * p1 + (cc * dy) * p0;
      s_a = s_a + m_half * p2;
      s_b = s_b - dy * p1;
      s_c = s_c + (m_half * dy * dy) * p0;
    }
    float* g = in.pair_grad2d + static_cast<size_t>(a.pairs[k]) * 10;
    if (!touched) {  // all sums are zero: skip the horizontal reductions
      for (int c = 0; c < 10; ++c) g[c] = 0.0f;
      continue;
    }
    const F4 z4 = F4::Splat(0.0f);
    float sums[12];
    Store(sums, Sum4(Fold(s_u), Fold(s_v), Fold(s_a), Fold(s_b)));
    Store(sums + 4, Sum4(Fold(s_c), Fold(s_op), Fold(s_r), Fold(s_g)));
    Store(sums + 8, Sum4(Fold(s_bl), Fold(s_z), z4, z4));
    for (int c = 0; c < 10; ++c) g[c] = sums[c];
  }
}

// ---- Projection (lanes = Gaussians) ----

// Layout of the screen-space gradient sums (rasterizer.cc's G2 order).
enum G2 { kDu = 0, kDv, kDa, kDb, kDc, kDop, kDr, kDg, kDbl, kDz, kG2Size };

// Projection terms of kLanes Gaussians at once, shared by the forward and backward passes:
// camera-frame mean, T = J W with the Jacobian at x/z and y/z clamped to the guard band, the
// rotation of the normalised quaternion, the scales and TM = T R S (Sigma2 = TM TM^T +
// dilation I).
struct Geo {
  V pc[3], inv_z, rx, ry, crx, cry;
  V T[2][3];
  V q[4], q_norm;
  V R[3][3];
  V s[3];
  V TM[2][3];
};

// Component k of the Gaussians idx[0 .. kLanes) of an array of `stride` floats per Gaussian.
inline V Gather(const float* base, size_t stride, size_t k, const size_t* idx) {
  float l[kLanes];
  for (int j = 0; j < kLanes; ++j) l[j] = base[idx[j] * stride + k];
  return LoadV(l);
}

inline void ProjectGeo(const CameraArgs& c, const GaussianArrays& ga, const size_t* idx, Geo* g) {
  V mean[3], ls[3], qr[4];
  for (int k = 0; k < 3; ++k) {
    mean[k] = Gather(ga.means, 3, k, idx);
    ls[k] = Gather(ga.log_scales, 3, k, idx);
  }
  for (int k = 0; k < 4; ++k) qr[k] = Gather(ga.rotations, 4, k, idx);
  for (int r = 0; r < 3; ++r) {
    g->pc[r] = V::Splat(c.W[3 * r + 0]) * mean[0] + V::Splat(c.W[3 * r + 1]) * mean[1] +
               V::Splat(c.W[3 * r + 2]) * mean[2] + V::Splat(c.t[r]);
  }
  const V one = V::Splat(1.0f), two = V::Splat(2.0f), zero = V::Splat(0.0f);
  g->inv_z = one / g->pc[2];
  g->rx = g->pc[0] * g->inv_z;
  g->ry = g->pc[1] * g->inv_z;
  g->crx = Min(Max(g->rx, V::Splat(-c.lim_x)), V::Splat(c.lim_x));
  g->cry = Min(Max(g->ry, V::Splat(-c.lim_y)), V::Splat(c.lim_y));
  const V fx = V::Splat(c.fx), fy = V::Splat(c.fy);
  const V j00 = fx * g->inv_z, j02 = (zero - fx) * g->crx * g->inv_z;
  const V j11 = fy * g->inv_z, j12 = (zero - fy) * g->cry * g->inv_z;
  for (int k = 0; k < 3; ++k) {
    g->T[0][k] = j00 * V::Splat(c.W[3 * 0 + k]) + j02 * V::Splat(c.W[3 * 2 + k]);
    g->T[1][k] = j11 * V::Splat(c.W[3 * 1 + k]) + j12 * V::Splat(c.W[3 * 2 + k]);
  }
  g->q_norm = Sqrt(qr[0] * qr[0] + qr[1] * qr[1] + qr[2] * qr[2] + qr[3] * qr[3]);
  const V inv_n = one / g->q_norm;
  for (int k = 0; k < 4; ++k) g->q[k] = qr[k] * inv_n;
  const V qw = g->q[0], qx = g->q[1], qy = g->q[2], qz = g->q[3];
  V(&R)[3][3] = g->R;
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
    g->s[k] = ExpV(ls[k]);
    for (int r = 0; r < 2; ++r) {
      g->TM[r][k] = (g->T[r][0] * R[0][k] + g->T[r][1] * R[1][k] + g->T[r][2] * R[2][k]) * g->s[k];
    }
  }
}

void Project(const CameraArgs& c, const GaussianArrays& ga, const size_t* idx, float dilation,
             float radius_sigmas, float* out) {
  Geo g;
  ProjectGeo(c, ga, idx, &g);
  const V logit = Gather(ga.opacity_logits, 1, 0, idx);
  const V(&TM)[2][3] = g.TM;
  const V(&pc)[3] = g.pc;
  const V inv_z = g.inv_z, fx = V::Splat(c.fx), fy = V::Splat(c.fy);
  const V one4 = V::Splat(1.0f), zero4 = V::Splat(0.0f);
  const V dil = V::Splat(dilation);
  const V A4 = TM[0][0] * TM[0][0] + TM[0][1] * TM[0][1] + TM[0][2] * TM[0][2] + dil;
  const V B4 = TM[0][0] * TM[1][0] + TM[0][1] * TM[1][1] + TM[0][2] * TM[1][2];
  const V C4 = TM[1][0] * TM[1][0] + TM[1][1] * TM[1][1] + TM[1][2] * TM[1][2] + dil;
  const V det4 = A4 * C4 - B4 * B4;
  const V mid = V::Splat(0.5f) * (A4 + C4);
  const V lambda = mid + Sqrt(Max(V::Splat(0.1f), mid * mid - det4));
  const V r4 = V::Splat(radius_sigmas) * Sqrt(lambda);
  const V u4 = fx * pc[0] * inv_z + V::Splat(c.cx), v4 = fy * pc[1] * inv_z + V::Splat(c.cy);
  const V inv_det4 = one4 / det4;
  const V opacity4 = one4 / (one4 + ExpV(zero4 - logit));
  const V fields[10] = {pc[2], u4, v4, A4, B4, C4, det4, r4, inv_det4, opacity4};
  for (int f = 0; f < 10; ++f) Store(out + f * kLanes, fields[f]);
}

void ProjectBackward(const CameraArgs& c, const GaussianArrays& ga, const size_t* idx,
                     const float* g2, const float* conic, float* out) {
  const V zero = V::Splat(0.0f), two = V::Splat(2.0f), half = V::Splat(0.5f);
  const V fx = V::Splat(c.fx), fy = V::Splat(c.fy), m_fx = V::Splat(-c.fx), m_fy = V::Splat(-c.fy);
  Geo g;
  ProjectGeo(c, ga, idx, &g);
  V G[kG2Size];
  for (int k = 0; k < kG2Size; ++k) G[k] = LoadV(g2 + k * kLanes);
  const V ca = LoadV(conic), cb = LoadV(conic + kLanes), cc = LoadV(conic + 2 * kLanes);
  const V(&T)[2][3] = g.T;
  const V(&TM)[2][3] = g.TM;
  const V(&R)[3][3] = g.R;

  // Conic -> 2D covariance: dSigma2 = -Conic dConic Conic.
  const V hb = half * G[kDb];
  const V X00 = ca * G[kDa] + cb * hb, X01 = ca * hb + cb * G[kDc];
  const V X10 = cb * G[kDa] + cc * hb, X11 = cb * hb + cc * G[kDc];
  const V S00 = zero - (X00 * ca + X01 * cb), S01 = zero - (X00 * cb + X01 * cc);
  const V S10 = zero - (X10 * ca + X11 * cb), S11 = zero - (X10 * cb + X11 * cc);
  // Sigma2 = TM TM^T + dilation I with TM = T M, M = R S.
  V dTM[2][3], dT[2][3], dM[3][3];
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
  const auto w_row_dot = [&](const V(&v)[3], int r) {
    return v[0] * V::Splat(c.W[3 * r + 0]) + v[1] * V::Splat(c.W[3 * r + 1]) +
           v[2] * V::Splat(c.W[3 * r + 2]);
  };
  const V dJ00 = w_row_dot(dT[0], 0), dJ02 = w_row_dot(dT[0], 2);
  const V dJ11 = w_row_dot(dT[1], 1), dJ12 = w_row_dot(dT[1], 2);
  const V x = g.pc[0], y = g.pc[1];
  const V iz = g.inv_z, iz2 = iz * iz, iz3 = iz2 * iz;
  const V clamp_x = Or(Less(g.rx, V::Splat(-c.lim_x)), Less(V::Splat(c.lim_x), g.rx));
  const V clamp_y = Or(Less(g.ry, V::Splat(-c.lim_y)), Less(V::Splat(c.lim_y), g.ry));
  V dpz = dJ00 * (m_fx * iz2) + dJ11 * (m_fy * iz2);
  // J02 = -fx L / z when x/z is clamped to L, -fx x / z^2 otherwise (same for y).
  dpz = dpz + Select(clamp_x, dJ02 * (fx * g.crx * iz2), dJ02 * (two * fx * x * iz3));
  dpz = dpz + Select(clamp_y, dJ12 * (fy * g.cry * iz2), dJ12 * (two * fy * y * iz3));
  V dpx = AndNot(clamp_x, dJ02 * (m_fx * iz2));
  V dpy = AndNot(clamp_y, dJ12 * (m_fy * iz2));
  // 2D mean (u = fx x / z + cx) and the depth channel.
  dpx = dpx + G[kDu] * fx * iz;
  dpy = dpy + G[kDv] * fy * iz;
  dpz = dpz + G[kDu] * (m_fx * x * iz2) + G[kDv] * (m_fy * y * iz2) + G[kDz];
  V gm[3], gl[3], dR[3][3];
  for (int k = 0; k < 3; ++k) {
    gm[k] = V::Splat(c.W[3 * 0 + k]) * dpx + V::Splat(c.W[3 * 1 + k]) * dpy +
            V::Splat(c.W[3 * 2 + k]) * dpz;
    // M = R S.
    gl[k] = (R[0][k] * dM[0][k] + R[1][k] * dM[1][k] + R[2][k] * dM[2][k]) * g.s[k];
    for (int j = 0; j < 3; ++j) dR[j][k] = dM[j][k] * g.s[k];
  }
  const V w = g.q[0], qx = g.q[1], qy = g.q[2], qz = g.q[3];
  V dq[4];
  dq[0] = two * (qy * dR[0][2] - qz * dR[0][1] + qz * dR[1][0] - qx * dR[1][2] - qy * dR[2][0] +
                 qx * dR[2][1]);
  dq[1] = two * (qy * dR[0][1] + qz * dR[0][2] + qy * dR[1][0] - two * qx * dR[1][1] -
                 w * dR[1][2] + qz * dR[2][0] + w * dR[2][1] - two * qx * dR[2][2]);
  dq[2] = two * (qx * dR[0][1] - two * qy * dR[0][0] + w * dR[0][2] + qx * dR[1][0] +
                 qz * dR[1][2] - w * dR[2][0] + qz * dR[2][1] - two * qy * dR[2][2]);
  dq[3] = two * (qx * dR[0][2] - two * qz * dR[0][0] - w * dR[0][1] + w * dR[1][0] -
                 two * qz * dR[1][1] + qy * dR[1][2] + qx * dR[2][0] + qy * dR[2][1]);
  const V q_dot = w * dq[0] + qx * dq[1] + qy * dq[2] + qz * dq[3];
  for (int k = 0; k < 3; ++k) {
    Store(out + k * kLanes, gm[k]);
    Store(out + (3 + k) * kLanes, gl[k]);
  }
  for (int k = 0; k < 4; ++k) Store(out + (6 + k) * kLanes, (dq[k] - g.q[k] * q_dot) / g.q_norm);
}
}  // namespace

const Kernels& Get() {
  static const Kernels k{NSL_RAST_NAME, kLanes,   &ForwardTile,
                         &BackwardTile, &Project, &ProjectBackward};
  return k;
}

}  // namespace NSL_RAST_NS
}  // namespace nsl::gsmap::kernels
