// Internal: the plane smoothing of the sub-pixel disparities, one row at a time. Included by
// sgm_kernels_impl.h inside each kernel set's namespace, after sgm_refine_impl.h (it shares its
// lane types: 16 lanes for AVX-512, 8 for AVX2, 4 otherwise). The sets agree to float rounding,
// not bit for bit. The reference is tests/depth/sgm_smooth_test.cc.
//
// Per valid pixel with disparity c: the samples are the pixels at offsets (step m, step n),
// |m|, |n| <= radius / step, of the window; a sample is an inlier where it is valid and within
// max_diff of c. A least-squares plane d = c + p0 + p1 m + p2 n through the inliers (3x3 normal
// equations, solved by Cramer's rule in the offsets' units) replaces c by c + p0, where the
// inliers number at least min_count, the plane is determined (det > 1e-3 of the product of its
// diagonal), |p0| <= max_diff and c + p0 > 0 (a valid pixel stays valid). Elsewhere c stays.
// Invalid pixels stay invalid.

namespace smooth_detail {

using refine_detail::kLanes;
using refine_detail::LoadF;
using refine_detail::Splat;
using refine_detail::VF;
using refine_detail::VI;

}  // namespace smooth_detail

void SmoothRow(const SmoothParams& p, const float* in, int y, float* out) {
  using namespace smooth_detail;
  const int k = p.radius / p.step;
  const float max_diff = p.max_diff;
  const float min_count = static_cast<float>(p.min_count);
  const int j_lo = -MinI(k, y / p.step), j_hi = MinI(k, (p.height - 1 - y) / p.step);
  const float* centre_row = in + static_cast<ptrdiff_t>(y) * p.stride;
  for (int x0 = 0; x0 < p.width; x0 += kLanes) {
    const int lanes = MinI(kLanes, p.width - x0);
    const VF c = LoadF(centre_row + x0);  // lanes past the width read the row's zero padding
    bool any = false;
    for (int l = 0; l < lanes; ++l) any |= c[l] > 0.0f;
    if (!any) continue;
    VF s1{}, sx{}, sy{}, sxx{}, sxy{}, syy{}, sd{}, sxd{}, syd{};
    for (int j = j_lo; j <= j_hi; ++j) {
      const float* row = in + static_cast<ptrdiff_t>(y + j * p.step) * p.stride + x0;
      const float fj = static_cast<float>(j);
      for (int i = -k; i <= k; ++i) {
        const VF v = LoadF(row + i * p.step);  // columns outside the image read zero padding
        const VF dd = v - c;
        const VF ad = dd < 0.0f ? -dd : dd;
        const VI in_lier = (v > 0.0f) & (ad <= max_diff);
        const VF m = in_lier ? Splat(1.0f) : Splat(0.0f);
        const VF dm = in_lier ? dd : Splat(0.0f);
        const float fi = static_cast<float>(i);
        s1 += m;
        sx += m * fi;
        sy += m * fj;
        sxx += m * (fi * fi);
        sxy += m * (fi * fj);
        syy += m * (fj * fj);
        sd += dm;
        sxd += dm * fi;
        syd += dm * fj;
      }
    }
    // Cramer's rule for p0 of [s1 sx sy; sx sxx sxy; sy sxy syy] p = [sd sxd syd].
    const VF m00 = sxx * syy - sxy * sxy;
    const VF m01 = sx * syy - sxy * sy;
    const VF m02 = sx * sxy - sxx * sy;
    const VF det = s1 * m00 - sx * m01 + sy * m02;
    const VF num = sd * m00 - sx * (sxd * syy - sxy * syd) + sy * (sxd * sxy - sxx * syd);
    const VI ok = (c > 0.0f) & (s1 >= min_count) & (det > 1e-3f * s1 * sxx * syy);
    const VF p0 = ok ? num / (ok ? det : Splat(1.0f)) : Splat(0.0f);
    const VF ap0 = p0 < 0.0f ? -p0 : p0;
    const VF smoothed = c + p0;
    const VI take = ok & (ap0 <= max_diff) & (smoothed > 0.0f);  // a valid pixel stays valid
    for (int l = 0; l < lanes; ++l)
      if (take[l]) out[x0 + l] = smoothed[l];
  }
}
