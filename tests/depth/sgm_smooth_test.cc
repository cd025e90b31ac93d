// SGM plane smoothing of the sub-pixel disparities: every kernel set against a double-precision
// reference written out from the model, and its effect on noisy planes with a step between them.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/sgm.h"

namespace nsl::depth {
namespace {

// ---- the reference: SgmMatcher::Smooth in double, the plane solved by Gaussian elimination
// (the kernels use Cramer's rule in float) ----
struct RefOut {
  double value = 0;          // the new disparity (the old one where unchanged)
  bool changed = false;      // the plane was taken
  bool ambiguous = false;    // a decision lies within float rounding of a threshold
  bool nonpositive = false;  // unchanged because the plane reaches 0 or below at the pixel
};

RefOut RefSmooth(const ImageF32& d, int x, int y, const SgmOptions& o) {
  RefOut out;
  const double c = d(x, y);
  out.value = c;
  if (!(c > 0)) return out;
  const int k = o.smooth_radius / o.smooth_step, s = o.smooth_step;
  const double tau = o.smooth_max_diff;
  // The normal equations of d - c = p0 + p1 m + p2 n over the inliers, offsets (s m, s n).
  double A[3][3] = {}, b[3] = {};
  int count = 0;
  for (int n = -k; n <= k; ++n)
    for (int m = -k; m <= k; ++m) {
      const int xx = x + s * m, yy = y + s * n;
      if (xx < 0 || yy < 0 || xx >= d.width() || yy >= d.height()) continue;
      const double v = d(xx, yy);
      if (!(v > 0)) continue;
      if (std::fabs(std::fabs(v - c) - tau) < 1e-5) out.ambiguous = true;
      if (std::fabs(v - c) > tau) continue;
      const double basis[3] = {1.0, static_cast<double>(m), static_cast<double>(n)};
      for (int r = 0; r < 3; ++r) {
        b[r] += basis[r] * (v - c);
        for (int q = 0; q < 3; ++q) A[r][q] += basis[r] * basis[q];
      }
      ++count;
    }
  const int samples = (2 * k + 1) * (2 * k + 1);
  const int min_count = static_cast<int>(std::ceil(o.smooth_min_share * samples));
  if (count < min_count) return out;
  // Determined: det(A) above 1e-3 of the product of its diagonal (as the kernels decide).
  const double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
                     A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                     A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
  const double bound = 1e-3 * A[0][0] * A[1][1] * A[2][2];
  if (std::fabs(det - bound) < 1e-3 * bound + 1e-3) out.ambiguous = true;
  if (!(det > bound)) return out;
  // Gaussian elimination with partial pivoting.
  double M[3][4];
  for (int r = 0; r < 3; ++r) {
    for (int q = 0; q < 3; ++q) M[r][q] = A[r][q];
    M[r][3] = b[r];
  }
  for (int col = 0; col < 3; ++col) {
    int piv = col;
    for (int r = col + 1; r < 3; ++r)
      if (std::fabs(M[r][col]) > std::fabs(M[piv][col])) piv = r;
    for (int q = 0; q < 4; ++q) std::swap(M[col][q], M[piv][q]);
    for (int r = col + 1; r < 3; ++r) {
      const double f = M[r][col] / M[col][col];
      for (int q = col; q < 4; ++q) M[r][q] -= f * M[col][q];
    }
  }
  double p[3];
  for (int r = 2; r >= 0; --r) {
    double acc = M[r][3];
    for (int q = r + 1; q < 3; ++q) acc -= M[r][q] * p[q];
    p[r] = acc / M[r][r];
  }
  if (std::fabs(std::fabs(p[0]) - tau) < 1e-4) out.ambiguous = true;
  if (std::fabs(p[0]) > tau) return out;
  if (std::fabs(c + p[0]) < 1e-4) out.ambiguous = true;
  if (!(c + p[0] > 0)) {  // a valid pixel stays valid
    out.nonpositive = true;
    return out;
  }
  out.value = c + p[0];
  out.changed = true;
  return out;
}

// A disparity map of two slanted planes with a step of `step` px between them at x = w / 2,
// noise of sigma px, invalid holes (a share `holes`) and a few gross outliers.
struct Field {
  ImageF32 d;
  std::vector<double> truth;
};

Field MakeField(int w, int h, uint32_t seed, double step, double sigma, double holes,
                double base = 20.3) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  Field f;
  f.d.Reset(w, h, 0.0f);
  f.truth.assign(static_cast<size_t>(w) * h, 0.0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double t =
          x < w / 2 ? base + 0.031 * x + 0.017 * y : base + step + 0.052 * x - 0.011 * y;
      f.truth[static_cast<size_t>(y) * w + x] = t;
      if (uni(rng) < holes) continue;
      double v = t + noise(rng);
      if (uni(rng) < 0.01) v += 4.0 * (uni(rng) - 0.5) * 2.0;  // gross outliers
      if (v > 0) f.d(x, y) = static_cast<float>(v);            // else invalid
    }
  return f;
}

// A steep ramp through 0 (0.25 px per column, noise 0.08 px, a few holes): the disparities
// just right of the crossing are tiny, and a plane through their neighbours (all on one side:
// the left ones are not valid) can reach 0 or below at them.
Field MakeRamp(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.08);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  Field f;
  f.d.Reset(w, h, 0.0f);
  f.truth.assign(static_cast<size_t>(w) * h, 0.0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double t = 0.25 * (x - w / 3.0) + 0.01 * y;
      f.truth[static_cast<size_t>(y) * w + x] = t;
      const double v = t + noise(rng);
      if (v > 0 && uni(rng) > 0.05) f.d(x, y) = static_cast<float>(v);
    }
  return f;
}

void CompareKernelsWithReference(const Field& f, const SgmOptions& o) {
  const int w = f.d.width(), h = f.d.height();
  std::vector<RefOut> ref(static_cast<size_t>(w) * h);
  size_t changed = 0, unchanged_valid = 0, ambiguous = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      RefOut& r = ref[static_cast<size_t>(y) * w + x] = RefSmooth(f.d, x, y, o);
      ambiguous += r.ambiguous;
      if (r.ambiguous) continue;
      changed += r.changed;
      unchanged_valid += !r.changed && f.d(x, y) > 0;
    }
  EXPECT_GT(changed, static_cast<size_t>(w * h / 4));  // the case is not trivial
  EXPECT_LT(ambiguous, static_cast<size_t>(w * h / 100));
  for (const char* kernel : {"scalar", "sse2", "avx2", "avx512"}) {
    if (!SgmKernelAvailable(kernel)) continue;
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      SgmMatcher m(o, pool, kernel);
      SgmResult r;
      r.disparity = f.d;
      r.confidence.Reset(w, h, 0.5f);
      m.Smooth(&r);
      size_t bad_state = 0, bad_value = 0, bad_valid = 0;
      double max_err = 0;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const RefOut& e = ref[static_cast<size_t>(y) * w + x];
          const float got = r.disparity(x, y), was = f.d(x, y);
          bad_valid += (got > 0) != (was > 0);
          EXPECT_EQ(r.confidence(x, y), 0.5f);
          if (e.ambiguous) continue;
          if (!e.changed) {
            bad_state += got != was;
            continue;
          }
          max_err = std::max(max_err, std::fabs(got - e.value));
          bad_value += std::fabs(got - e.value) > 2e-4;
        }
      EXPECT_EQ(bad_valid, 0u) << kernel << " " << threads;
      EXPECT_EQ(bad_state, 0u) << kernel << " " << threads;
      EXPECT_EQ(bad_value, 0u) << kernel << " " << threads << " max error " << max_err;
    }
  }
  (void)unchanged_valid;
}

TEST(SgmSmooth, KernelsMatchTheDoubleReference) {
  // Widths that are no multiple of a kernel's lanes, heights that put most rows near a border.
  SgmOptions defaults;
  SCOPED_TRACE("defaults");
  CompareKernelsWithReference(MakeField(157, 23, 1, 3.0, 0.15, 0.1), defaults);
  struct Case {
    int radius, step;
    double max_diff, min_share, holes;
  };
  for (const Case& c :
       {Case{1, 1, 0.5, 1.0, 0.0}, Case{3, 1, 1.0, 0.5, 0.2}, Case{8, 4, 2.0, 0.3, 0.3},
        Case{8, 1, 1.5, 0.2, 0.1}, Case{6, 3, 0.4, 0.6, 0.05}}) {
    SCOPED_TRACE(testing::Message() << "radius " << c.radius << " step " << c.step << " max_diff "
                                    << c.max_diff << " min_share " << c.min_share);
    SgmOptions o;
    o.smooth_radius = c.radius;
    o.smooth_step = c.step;
    o.smooth_max_diff = c.max_diff;
    o.smooth_min_share = c.min_share;
    o.Validate();
    CompareKernelsWithReference(MakeField(101, 37, 2 + c.radius, 2.5, 0.2, c.holes), o);
  }
  // Disparities near 0: where the plane reaches 0 or below the disparity stays as it was (the
  // reference counts those pixels), and no valid pixel becomes invalid.
  SCOPED_TRACE("near zero");
  const Field ramp = MakeRamp(157, 23, 9);
  size_t nonpositive = 0;
  for (int y = 0; y < 23; ++y)
    for (int x = 0; x < 157; ++x) nonpositive += RefSmooth(ramp.d, x, y, defaults).nonpositive;
  EXPECT_GT(nonpositive, 0u);  // the case occurs
  CompareKernelsWithReference(ramp, defaults);
}

TEST(SgmSmooth, AveragesWithinASurfaceNotAcrossAStep) {
  const int w = 200, h = 80;
  const Field f = MakeField(w, h, 7, 3.0, 0.15, 0.1);
  ThreadPool pool(2);
  SgmMatcher m(SgmOptions{}, pool);
  SgmResult r;
  r.disparity = f.d;
  r.confidence.Reset(w, h, 1.0f);
  m.Smooth(&r);
  // Median |error| away from the step and the step's neighbours (within the window's radius).
  auto median_error = [&](const ImageF32& d, int x_lo, int x_hi) {
    std::vector<double> e;
    for (int y = 0; y < h; ++y)
      for (int x = x_lo; x < x_hi; ++x)
        if (d(x, y) > 0) e.push_back(std::fabs(d(x, y) - f.truth[static_cast<size_t>(y) * w + x]));
    std::nth_element(e.begin(), e.begin() + static_cast<ptrdiff_t>(e.size() / 2), e.end());
    return e[e.size() / 2];
  };
  const double before = median_error(f.d, 0, w), after = median_error(r.disparity, 0, w);
  EXPECT_LT(after, 0.45 * before) << "before " << before;
  // Next to the step (the 4 columns each side) the other surface is 3 px away, beyond max_diff:
  // it does not pull the plane, so those pixels gain about as much as the others.
  const double near_before = median_error(f.d, w / 2 - 4, w / 2 + 4);
  const double near_after = median_error(r.disparity, w / 2 - 4, w / 2 + 4);
  EXPECT_LT(near_after, 0.6 * near_before) << "before " << near_before;
  // Validity and confidence never change.
  for (size_t i = 0; i < f.d.size(); ++i) {
    EXPECT_EQ(r.disparity.data()[i] > 0, f.d.data()[i] > 0);
    EXPECT_EQ(r.confidence.data()[i], 1.0f);
  }
}

}  // namespace
}  // namespace nsl::depth
