// SGM intensity refinement: every kernel set against a double-precision reference written out
// from the model, and against ground truth on a rendered dot pattern with sub-pixel disparities.

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "nslslam/depth/sgm.h"

namespace nsl::depth {
namespace {

// ---- the reference: the model of SgmMatcher::Refine, in double, unknowns (a, c, b) solved
// together by Gaussian elimination (the kernels centre on the means and solve for (a, c)) ----
struct RefRow {
  std::vector<double> d;  // refined disparity, 0 = invalid
  std::vector<double> fit;
  std::vector<double> moved;  // |d - d0| at the end (or when it diverged)
  std::vector<bool> inside;
};

double Interp(const ImageU8& im, int y, double u) {
  const int i = static_cast<int>(std::floor(u));
  const double f = u - i;
  return im(i, y) + f * (im(i + 1, y) - im(i, y));
}

bool Solve3(double A[3][3], double b[3], double x[3]) {
  for (int c = 0; c < 3; ++c) {
    int piv = c;
    for (int r = c + 1; r < 3; ++r)
      if (std::fabs(A[r][c]) > std::fabs(A[piv][c])) piv = r;
    if (std::fabs(A[piv][c]) < 1e-12) return false;
    std::swap(A[c], A[piv]);
    std::swap(b[c], b[piv]);
    for (int r = c + 1; r < 3; ++r) {
      const double m = A[r][c] / A[c][c];
      for (int k = c; k < 3; ++k) A[r][k] -= m * A[c][k];
      b[r] -= m * b[c];
    }
  }
  for (int c = 2; c >= 0; --c) {
    double s = b[c];
    for (int k = c + 1; k < 3; ++k) s -= A[c][k] * x[k];
    x[c] = s / A[c][c];
  }
  return true;
}

// One pixel; returns false where the window leaves the image.
bool RefPixel(const ImageU8& L, const ImageU8& R, int x, int y, double d0, const SgmOptions& o,
              double* d_out, double* fit_out, bool* diverged) {
  const int rx = o.refine_width / 2, ry = o.refine_height / 2, w = L.width();
  double d = d0, fit = 0;
  *diverged = false;
  for (int pass = 0; pass < o.refine_passes; ++pass) {
    const double u = x - d;
    const int i0 = static_cast<int>(std::floor(u));
    if (i0 - rx - 1 < 0 || i0 + rx + 2 > w - 1) return false;
    double A[3][3] = {}, g[3] = {}, sl = 0, sll = 0, n = 0;
    for (int j = -ry; j <= ry; ++j)
      for (int i = -rx; i <= rx; ++i) {
        const double v = Interp(R, y + j, u + i);
        const double s = Interp(R, y + j, u + i + 0.5) - Interp(R, y + j, u + i - 0.5);
        const double basis[3] = {v, -s, 1.0};
        const double l = L(x + i, y + j);
        for (int p = 0; p < 3; ++p) {
          g[p] += basis[p] * l;
          for (int q = 0; q < 3; ++q) A[p][q] += basis[p] * basis[q];
        }
        sl += l;
        sll += l * l;
        n += 1;
      }
    double sol[3];
    double step = 0;
    fit = 0;
    const double var = sll - sl * sl / n;
    if (var > 0 && Solve3(A, g, sol) && sol[0] > 0.02) {
      step = std::clamp(sol[1] / sol[0], -0.5, 0.5);
      // R^2 = 1 - residual / variance.
      double res = 0;
      for (int j = -ry; j <= ry; ++j)
        for (int i = -rx; i <= rx; ++i) {
          const double v = Interp(R, y + j, u + i);
          const double s = Interp(R, y + j, u + i + 0.5) - Interp(R, y + j, u + i - 0.5);
          const double e = L(x + i, y + j) - (sol[0] * v - sol[1] * s + sol[2]);
          res += e * e;
        }
      fit = 1.0 - res / var;
    }
    d += step;
    if (std::fabs(d - d0) > 1.0) {
      *diverged = true;
      break;
    }
  }
  *d_out = d;
  *fit_out = fit;
  return true;
}

// A rendered dot pattern (Gaussian dots of sigma 0.8 px at random sub-pixel centres) as the right
// image and its view through a slanted plane d(x, y) = d0 + gx * x + gy * y as the left one, with
// a gain, an offset and noise. Both sampled from the continuous dots (no interpolation model).
struct Scene {
  ImageU8 left, right;
  std::vector<double> d_true;
};

Scene MakeScene(int w, int h, uint32_t seed, double d0, double gx, double gy) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 2.0);
  struct Dot {
    double x, y, a;
  };
  std::vector<Dot> dots;
  for (int i = 0; i < w * h / 12; ++i)
    dots.push_back({uni(rng) * (w + 20) - 10, uni(rng) * (h + 4) - 2, 120 + 100 * uni(rng)});
  // Dots binned by row for speed.
  std::vector<std::vector<int>> by_row(static_cast<size_t>(h));
  for (size_t i = 0; i < dots.size(); ++i)
    for (int y = std::max(0, static_cast<int>(dots[i].y) - 3);
         y <= std::min(h - 1, static_cast<int>(dots[i].y) + 3); ++y)
      by_row[static_cast<size_t>(y)].push_back(static_cast<int>(i));
  auto pattern = [&](double u, int y) {
    double v = 20.0;
    for (int i : by_row[static_cast<size_t>(y)]) {
      const double dx = u - dots[static_cast<size_t>(i)].x, dy = y - dots[static_cast<size_t>(i)].y;
      if (std::fabs(dx) > 4) continue;
      v += dots[static_cast<size_t>(i)].a * std::exp(-(dx * dx + dy * dy) / (2 * 0.8 * 0.8));
    }
    return v;
  };
  auto to8 = [](double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); };
  Scene s;
  s.right.Reset(w, h, 0);
  s.left.Reset(w, h, 0);
  s.d_true.assign(static_cast<size_t>(w) * h, 0.0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      s.right(x, y) = to8(pattern(x, y) + noise(rng));
      const double d = d0 + gx * x + gy * y;
      s.d_true[static_cast<size_t>(y) * w + x] = d;
      s.left(x, y) = to8(0.7 * pattern(x - d, y) + 15 + noise(rng));
    }
  return s;
}

TEST(SgmRefine, KernelsMatchTheDoubleReference) {
  const Scene s = MakeScene(160, 40, 3, 20.2, 0.011, 0.006);
  ThreadPool pool(2);
  SgmOptions o;
  o.refine = false;
  SgmMatcher coarse(o, pool, "scalar");
  SgmResult sgm;
  coarse.Match(s.left, s.right, {0, 64}, &sgm);
  o.refine = true;
  const int w = s.left.width(), h = s.left.height();
  const int rx = o.refine_width / 2, ry = o.refine_height / 2;
  // The reference for every pixel the kernels refine (rows ry .. h - ry, columns rx .. w - rx).
  std::vector<double> ref_d(static_cast<size_t>(w) * h, -1), ref_fit(ref_d.size(), 0);
  std::vector<int> ref_state(ref_d.size(), 0);  // 0 untouched, 1 valid, 2 invalidated
  size_t ambiguous = 0, refined = 0, invalidated = 0;
  std::vector<bool> skip(ref_d.size(), false);
  for (int y = ry; y < h - ry; ++y)
    for (int x = rx; x < w - rx; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      const double d0 = sgm.disparity(x, y);
      if (!(d0 > 0)) continue;
      double d = 0, fit = 0;
      bool diverged = false;
      if (!RefPixel(s.left, s.right, x, y, d0, o, &d, &fit, &diverged)) continue;
      ref_d[i] = d;
      ref_fit[i] = fit;
      ref_state[i] = diverged || fit < o.refine_min_fit ? 2 : 1;
      // Pixels on a decision boundary may fall either way in float.
      if (std::fabs(fit - o.refine_min_fit) < 1e-3 || std::fabs(std::fabs(d - d0) - 1.0) < 1e-3) {
        skip[i] = true;
        ++ambiguous;
      }
      refined += ref_state[i] == 1;
      invalidated += ref_state[i] == 2;
    }
  ASSERT_GT(refined, 3000u);  // the case is not trivial
  EXPECT_LT(ambiguous, refined / 100);
  for (const char* kernel : {"scalar", "sse2", "avx2", "avx512"}) {
    if (!SgmKernelAvailable(kernel)) continue;
    for (int threads : {1, 2}) {
      ThreadPool tp(threads);
      SgmMatcher m(o, tp, kernel);
      SgmResult r = sgm;
      m.Refine(s.left, s.right, &r);
      size_t bad_state = 0, bad_value = 0, invalid = 0;
      double max_err = 0;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const size_t i = static_cast<size_t>(y) * w + x;
          const float got = r.disparity(x, y);
          invalid += sgm.disparity(x, y) > 0 && got == 0.0f;
          if (got == 0.0f) {
            EXPECT_EQ(r.confidence(x, y), 0.0f);
          }
          if (skip[i]) continue;
          if (ref_state[i] == 0) {  // no window: the SGM value stays
            bad_state += got != sgm.disparity(x, y);
            continue;
          }
          if ((ref_state[i] == 1) != (got > 0.0f)) {
            ++bad_state;
            continue;
          }
          if (ref_state[i] == 1) {
            max_err = std::max(max_err, std::fabs(got - ref_d[i]));
            bad_value += std::fabs(got - ref_d[i]) > 2e-3;
          }
        }
      EXPECT_EQ(bad_state, 0u) << kernel << " " << threads;
      EXPECT_EQ(bad_value, 0u) << kernel << " " << threads << " max error " << max_err;
      EXPECT_EQ(static_cast<size_t>(r.refine_rejected), invalid) << kernel;
    }
  }
}

TEST(SgmRefine, RemovesPixelLockingOnSubPixelDisparities) {
  // A slanted plane: the true disparity sweeps every sub-pixel phase.
  const Scene s = MakeScene(320, 96, 7, 24.1, 0.0173, 0.0111);
  ThreadPool pool(2);
  const int w = s.left.width(), h = s.left.height();
  struct Err {
    double mae = 0, max_phase_bias = 0;
    size_t n = 0;
  };
  auto measure = [&](const SgmResult& r) {
    Err e;
    double bias[10] = {}, count[10] = {};
    for (int y = 0; y < h; ++y)
      for (int x = 40; x < w; ++x) {  // the left border has no match
        const float d = r.disparity(x, y);
        if (!(d > 0)) continue;
        const double t = s.d_true[static_cast<size_t>(y) * w + x];
        e.mae += std::fabs(d - t);
        ++e.n;
        const int b = std::min(9, static_cast<int>((t - std::floor(t)) * 10));
        bias[b] += d - t;
        count[b] += 1;
      }
    e.mae /= static_cast<double>(e.n);
    for (int b = 0; b < 10; ++b)
      if (count[b] > 50)
        e.max_phase_bias = std::max(e.max_phase_bias, std::fabs(bias[b] / count[b]));
    return e;
  };
  SgmOptions o;
  o.refine = false;
  SgmMatcher parabola(o, pool);
  SgmResult a;
  parabola.Match(s.left, s.right, {0, 64}, &a);
  o.refine = true;
  SgmMatcher refined(o, pool);
  SgmResult b;
  refined.Match(s.left, s.right, {0, 64}, &b);
  const Err ea = measure(a), eb = measure(b);
  ASSERT_GT(ea.n, static_cast<size_t>(w * h / 2));
  EXPECT_GT(eb.n, ea.n * 9 / 10);  // the fit test removes few pixels here
  EXPECT_LT(eb.mae, 0.06) << "parabola " << ea.mae;
  EXPECT_LT(eb.mae, 0.5 * ea.mae);
  EXPECT_LT(eb.max_phase_bias, 0.03) << "parabola " << ea.max_phase_bias;
  EXPECT_GT(ea.max_phase_bias, 2 * eb.max_phase_bias);  // the census parabola locks
}

TEST(SgmRefine, PoorFitsBecomeInvalidNotGuesses) {
  // The left image is unrelated noise: SGM may still pick a disparity, the fit rejects it.
  const Scene s = MakeScene(128, 40, 9, 20.0, 0.0, 0.0);
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> u(0, 255);
  ImageU8 noise(128, 40, 0);
  for (uint8_t& v : noise.pixels()) v = static_cast<uint8_t>(u(rng));
  ThreadPool pool(1);
  SgmOptions o;
  o.uniqueness = 0;  // let SGM answer everywhere it can
  o.lr_max_diff = -1;
  o.speckle_size = 0;
  o.refine = false;
  SgmMatcher m(o, pool);
  SgmResult r;
  m.Match(noise, s.right, {0, 64}, &r);
  // Pixels whose window stays inside the right image for every disparity (x - 63 - 4 >= 0).
  auto count = [&](const SgmResult& res) {
    size_t n = 0;
    for (int y = 2; y < 38; ++y)
      for (int x = 70; x < 120; ++x) n += res.disparity(x, y) > 0;
    return n;
  };
  size_t all_before = 0;
  for (float d : r.disparity.pixels()) all_before += d > 0;
  const size_t before = count(r);
  ASSERT_GT(before, 1000u);
  o.refine = true;
  SgmMatcher mr(o, pool);
  mr.Refine(noise, s.right, &r);
  size_t all_after = 0;
  for (float d : r.disparity.pixels()) all_after += d > 0;
  EXPECT_LT(count(r), before / 20) << before;
  EXPECT_EQ(static_cast<size_t>(r.refine_rejected) + all_after, all_before);
}

}  // namespace
}  // namespace nsl::depth
