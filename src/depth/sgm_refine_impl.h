// Internal: the intensity refinement of SGM disparities, one row at a time. Included by
// sgm_kernels_impl.h inside each kernel set's namespace. One lane per pixel (GCC vector
// extensions: 16 lanes for AVX-512, 8 for AVX2, 4 otherwise), the right image read with the set's
// gather; the sets agree to float rounding, not bit for bit. The reference is
// tests/depth/sgm_refine_test.cc.
//
// Model (rectified pair, right pixel = x - d): in a window around (x, y) the left image is an
// affine copy of the right one, L(x + i, y + j) = a * R(x + i - d, y + j) + b, with R linearly
// interpolated along the row. Around the current d, R(u - t) ~ R(u) - t * R'(u), so
// L ~ a * R - c * R' + b with c = a * t is linear in (a, c, b): each pass solves that least
// squares problem (b eliminated by centring on the window means) and moves d by t = c / a,
// clamped to half a pixel. R' at u is the central difference R(u + 1/2) - R(u - 1/2) of the
// interpolated row (continuous in u, unlike the slope of one cell). The fit quality is the
// coefficient of determination R^2 of the last pass.
//
// A fit fails where R^2 < min_fit, where it moves d by more than 1 px, or where no positive gain
// explains the window. R^2 alone cannot tell a wrong match from a flat window: between the dots
// of real IR the window holds next to no signal, so even the right disparity explains little of
// it (on a D435i pair that test dropped the pixels between the dots, a lattice of holes). So a
// failed fit whose RMS residual at the plain disparity (the first pass) is below max_residual
// grey levels, a flat window, is tested again at the scale of the dots: one fit at the plain
// disparity over a wide window (about twice as wide and tall). Where that window has contrast
// and fits, the plain disparity stays; otherwise (a flat window inside a textureless region,
// where SGM had nothing to match either, or contrast the match does not explain) the pixel
// becomes invalid, as every failed fit did before (SgmOptions::refine_max_residual).

namespace refine_detail {

#if NSL_SGM_VEC == 3
constexpr int kLanes = 16;
#elif NSL_SGM_VEC == 2
constexpr int kLanes = 8;
#else
constexpr int kLanes = 4;
#endif
typedef float VF __attribute__((vector_size(kLanes * 4)));
typedef int VI __attribute__((vector_size(kLanes * 4)));

NSL_SGM_INLINE VF Splat(float v) { return VF{} + v; }
NSL_SGM_INLINE VI SplatI(int v) { return VI{} + v; }
NSL_SGM_INLINE VF LoadF(const float* p) {
  VF v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
// base[idx[l]] per lane.
NSL_SGM_INLINE VF Gather(const float* base, VI idx) {
#if NSL_SGM_VEC == 3
  return reinterpret_cast<VF>(_mm512_i32gather_ps(reinterpret_cast<__m512i>(idx), base, 4));
#elif NSL_SGM_VEC == 2
  return reinterpret_cast<VF>(_mm256_i32gather_ps(base, reinterpret_cast<__m256i>(idx), 4));
#else
  VF v;
  for (int l = 0; l < kLanes; ++l) v[l] = base[idx[l]];
  return v;
#endif
}

struct Pass {
  VF step, fit;
  // Mean squared residual (grey levels^2): of the fit, or the window's variance where no fit
  // with a positive gain exists.
  VF residual;
  VF variance;  // of the left window (grey levels^2)
  VI inside;    // -1 where the window stays inside the right image
};

// One pass for the lanes' pixels (x0 + l, y) at disparities d; only the lanes in `active` count
// (the others read columns that are safe and get garbage).
NSL_SGM_INLINE Pass FitPass(const RefineParams& p, const float* left, const float* right, int x0,
                            int y, VF d, VI active) {
  const int rx = p.rx, ry = p.ry, nw = 2 * rx + 1;
  VI xi;
  for (int l = 0; l < kLanes; ++l) xi[l] = x0 + l;
  const VF u = __builtin_convertvector(xi, VF) - d;
  VI i0 = __builtin_convertvector(u, VI);
  i0 += reinterpret_cast<VI>(__builtin_convertvector(i0, VF) > u);  // floor (adds -1 where above)
  const VF f = u - __builtin_convertvector(i0, VF);
  Pass out;
  out.inside = (i0 - rx - 1 >= 0) & (i0 + rx + 2 <= p.width - 1);
  // Integer shift of each lane: tap k of lane l is column x0 + l - shift[l] - rx - 1 + k. Where
  // the live lanes span at most 3 shifts (a smooth surface: nearly always), the taps are plain
  // loads blended by shift; else a gather.
  VI shift = xi - i0;
  const VI live = active & out.inside;
  int ref = -1;
  for (int l = 0; l < kLanes && ref < 0; ++l)
    if (live[l]) ref = shift[l];
  if (ref < 0) {  // nothing to fit
    out.step = Splat(0.0f);
    out.fit = Splat(0.0f);
    out.residual = Splat(0.0f);
    out.variance = Splat(0.0f);
    return out;
  }
  shift = live ? shift : SplatI(ref);
  int lo = ref, hi = ref;
  for (int l = 0; l < kLanes; ++l) {
    lo = MinI(lo, shift[l]);
    hi = shift[l] > hi ? shift[l] : hi;
  }
  const bool by_loads = hi - lo <= 2;
  const VI is1 = shift == lo + 1, is2 = shift == lo + 2;
  const VI first = xi - shift - (rx + 1);  // column of tap 0 (only read where by_loads is false)
  const VI low = f < 0.5f;
  const VF ca = low ? Splat(0.5f) - f : Splat(0.0f);
  const VF cb = low ? Splat(0.5f) + f : Splat(1.5f) - f;
  const VF cc = low ? Splat(0.0f) : f - 0.5f;
  VF s_rr{}, s_rs{}, s_ss{}, s_r{}, s_s{}, s_lr{}, s_ls{}, s_l{}, s_ll{};
  for (int j = -ry; j <= ry; ++j) {
    const float* lrow = left + static_cast<ptrdiff_t>(y + j) * p.stride + (x0 - rx);
    const float* rrow = right + static_cast<ptrdiff_t>(y + j) * p.stride;
    // Taps k = 0 .. nw + 2 are columns i0 - rx - 1 .. i0 + rx + 2; slopes g[k] = tap k+1 - tap k.
    // Streamed over the window's columns: column i needs taps i + 1 .. i + 3 and the slopes
    // g[i] .. g[i + 2], so four taps are live at a time.
    const float* base = rrow + x0 - lo - rx - 1;
    auto tap = [&](int k) {
      if (!by_loads) return Gather(rrow, first + k);
      VF t = LoadF(base + k);
      if (hi > lo) t = is1 ? LoadF(base + k - 1) : t;
      if (hi > lo + 1) t = is2 ? LoadF(base + k - 2) : t;
      return t;
    };
    VF t1 = tap(1), t2 = tap(2);
    VF g0 = t1 - tap(0), g1 = t2 - t1;
    for (int i = 0; i < nw; ++i) {
      const VF t3 = tap(i + 3);
      const VF g2 = t3 - t2;
      const VF v = t1 + f * g1;
      const VF s = ca * g0 + cb * g1 + cc * g2;
      const VF lv = LoadF(lrow + i);
      s_rr += v * v;
      s_rs += v * s;
      s_ss += s * s;
      s_r += v;
      s_s += s;
      s_lr += lv * v;
      s_ls += lv * s;
      s_l += lv;
      s_ll += lv * lv;
      t1 = t2;
      t2 = t3;
      g0 = g1;
      g1 = g2;
    }
  }
  const float inv_n = 1.0f / static_cast<float>(nw * (2 * ry + 1));
  // Centred normal equations in (a, c) for the basis (R, -R').
  const VF crr = s_rr - s_r * s_r * inv_n, crs = s_r * s_s * inv_n - s_rs;
  const VF css = s_ss - s_s * s_s * inv_n;
  const VF clr = s_lr - s_l * s_r * inv_n, cls = s_l * s_s * inv_n - s_ls;
  const VF cll = s_ll - s_l * s_l * inv_n;
  const VF det = crr * css - crs * crs;
  const VI solvable = (det > 1e-6f * crr * css) & (crr > 0.0f) & (cll > 0.0f);
  const VF inv_det = solvable ? Splat(1.0f) / det : Splat(0.0f);
  const VF a = (clr * css - cls * crs) * inv_det;
  const VF c = (crr * cls - crs * clr) * inv_det;
  const VI good = solvable & (a > 0.02f);
  VF t = good ? c / a : Splat(0.0f);
  t = t < -0.5f ? Splat(-0.5f) : t;
  t = t > 0.5f ? Splat(0.5f) : t;
  out.step = t;
  const VF explained = good ? a * clr + c * cls : Splat(0.0f);
  out.fit = good ? explained / (cll > 0.0f ? cll : Splat(1.0f)) : Splat(0.0f);
  const VF unexplained = cll - explained;
  out.residual = (unexplained > 0.0f ? unexplained : Splat(0.0f)) * inv_n;
  out.variance = (cll > 0.0f ? cll : Splat(0.0f)) * inv_n;
  return out;
}

}  // namespace refine_detail

RefineCounts RefineRow(const RefineParams& p, const float* left, const float* right, int y,
                       float* disparity, float* confidence) {
  using namespace refine_detail;
  const int rx = p.rx;
  const float min_fit = static_cast<float>(p.min_fit);
  const float max_residual2 = static_cast<float>(p.max_residual * p.max_residual);
  const float wide_min_variance = static_cast<float>(p.wide_min_variance);
  RefineParams wide = p;
  wide.rx = p.wide_rx;
  wide.ry = p.wide_ry;
  const bool wide_rows = max_residual2 > 0 && y - p.wide_ry >= 0 && y + p.wide_ry < p.height;
  RefineCounts counts;
  for (int x0 = rx; x0 < p.width - rx; x0 += kLanes) {
    const int lanes = MinI(kLanes, p.width - rx - x0);
    VF d0;
    bool any = false;
    for (int l = 0; l < kLanes; ++l) {
      d0[l] = l < lanes ? disparity[x0 + l] : 0.0f;
      any |= d0[l] > 0.0f;
    }
    if (!any) continue;
    VF d = d0;
    VI inside = SplatI(-1), diverged = SplatI(0);
    VF fit{}, residual0{};
    for (int pass = 0; pass < p.passes; ++pass) {
      const Pass r = FitPass(p, left, right, x0, y, d, (d0 > 0.0f) & inside & ~diverged);
      if (pass == 0) residual0 = r.residual;
      inside &= r.inside;
      // Lanes stop moving once they left the image or diverged.
      const VI moving = inside & ~diverged;
      d = moving ? d + r.step : d;
      fit = moving ? r.fit : fit;
      VF dd = d - d0;
      dd = dd < 0.0f ? -dd : dd;
      diverged |= dd > 1.0f;
    }
    const VI failed = (d0 > 0.0f) & inside & (diverged | ~(fit >= min_fit) | ~(d > 0.0f));
    VI flat = failed & (residual0 < max_residual2);
    // A flat window supported by the dots around it keeps the plain disparity: the wide window
    // must lie in the image (both images' rows, the left one's columns), have contrast and fit.
    VI supported = SplatI(0);
    bool any_flat = false;
    for (int l = 0; l < lanes; ++l) any_flat |= flat[l] != 0;
    if (any_flat && wide_rows) {
      VI xi;
      for (int l = 0; l < kLanes; ++l) xi[l] = x0 + l;
      flat &= (xi - p.wide_rx >= 0) & (xi + p.wide_rx <= p.width - 1);
      const Pass w = FitPass(wide, left, right, x0, y, d0, flat);
      supported = flat & w.inside & (w.variance >= wide_min_variance) & (w.fit >= min_fit);
    }
    for (int l = 0; l < lanes; ++l) {
      if (!(d0[l] > 0.0f) || !inside[l]) continue;  // invalid, or no window: stays as it is
      if (failed[l]) {
        if (supported[l]) {  // a flat window between dots: the plain disparity stays
          ++counts.kept;
          continue;
        }
        disparity[x0 + l] = 0.0f;
        confidence[x0 + l] = 0.0f;
        ++counts.rejected;
        continue;
      }
      disparity[x0 + l] = d[l];
    }
  }
  return counts;
}
