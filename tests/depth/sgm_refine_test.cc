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

// One pass of the model at disparity d over a (2 rx + 1) x (2 ry + 1) window; false where the
// window leaves the right image. step: the clamped shift; fit: R^2 (0 without a fit with a
// positive gain); residual: the mean squared residual (the variance without such a fit);
// variance: the left window's.
struct RefPass {
  double step = 0, fit = 0, residual = 0, variance = 0;
};
bool RefFit(const ImageU8& L, const ImageU8& R, int x, int y, double d, int rx, int ry,
            RefPass* out) {
  const double u = x - d;
  const int i0 = static_cast<int>(std::floor(u));
  if (i0 - rx - 1 < 0 || i0 + rx + 2 > L.width() - 1) return false;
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
  *out = RefPass();
  const double var = sll - sl * sl / n;
  out->variance = out->residual = var / n;
  if (var > 0 && Solve3(A, g, sol) && sol[0] > 0.02) {
    out->step = std::clamp(sol[1] / sol[0], -0.5, 0.5);
    // R^2 = 1 - residual / variance.
    double res = 0;
    for (int j = -ry; j <= ry; ++j)
      for (int i = -rx; i <= rx; ++i) {
        const double v = Interp(R, y + j, u + i);
        const double s = Interp(R, y + j, u + i + 0.5) - Interp(R, y + j, u + i - 0.5);
        const double e = L(x + i, y + j) - (sol[0] * v - sol[1] * s + sol[2]);
        res += e * e;
      }
    out->fit = 1.0 - res / var;
    out->residual = res / n;
  }
  return true;
}

// One pixel; returns false where the window leaves the image. residual0: the first pass's mean
// squared residual.
bool RefPixel(const ImageU8& L, const ImageU8& R, int x, int y, double d0, const SgmOptions& o,
              double* d_out, double* fit_out, bool* diverged, double* residual0) {
  const int rx = o.refine_width / 2, ry = o.refine_height / 2;
  double d = d0, fit = 0;
  *diverged = false;
  for (int pass = 0; pass < o.refine_passes; ++pass) {
    RefPass r;
    if (!RefFit(L, R, x, y, d, rx, ry, &r)) return false;
    fit = r.fit;
    if (pass == 0) *residual0 = r.residual;
    d += r.step;
    if (std::fabs(d - d0) > 1.0) {
      *diverged = true;
      break;
    }
  }
  *d_out = d;
  *fit_out = fit;
  return true;
}

// Whether a failed fit in a flat window keeps its plain disparity d0: the wide window lies in the
// image, has contrast and fits at d0. `margin` > 0 when a value sits within float rounding of a
// threshold (the decision may then fall either way).
bool RefWideSupport(const ImageU8& L, const ImageU8& R, int x, int y, double d0,
                    const SgmOptions& o, bool* ambiguous) {
  const int rx = RefineWideRadius(o.refine_width / 2), ry = RefineWideRadius(o.refine_height / 2);
  if (y - ry < 0 || y + ry >= L.height() || x - rx < 0 || x + rx > L.width() - 1) return false;
  RefPass r;
  if (!RefFit(L, R, x, y, d0, rx, ry, &r)) return false;
  const double min_var = 4.0 * o.refine_max_residual * o.refine_max_residual;
  *ambiguous = std::fabs(r.fit - o.refine_min_fit) < 1e-3 ||
               std::fabs(r.variance - min_var) < 1e-3 * min_var;
  return r.variance >= min_var && r.fit >= o.refine_min_fit;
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

// Dim real IR with the emitter on, as the D435i pair shows its far wall at 1280x720: sparse dots
// (one per 10 x 10 px, 5 px across) of 15-40 grey levels over a flat background of 18, noise of
// 0.3 grey levels; a slanted plane. The windows between the dots hold next to no signal.
Scene MakeDimScene(int w, int h, uint32_t seed, double d0, double gx, double gy) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  struct Dot {
    double x, y, a;
  };
  std::vector<Dot> dots;
  for (int i = 0; i < (w + 20) * (h + 8) / 100; ++i)
    dots.push_back({uni(rng) * (w + 20) - 10, uni(rng) * (h + 8) - 4, 15 + 25 * uni(rng)});
  std::vector<std::vector<int>> by_row(static_cast<size_t>(h));
  for (size_t i = 0; i < dots.size(); ++i)
    for (int y = std::max(0, static_cast<int>(dots[i].y) - 6);
         y <= std::min(h - 1, static_cast<int>(dots[i].y) + 6); ++y)
      by_row[static_cast<size_t>(y)].push_back(static_cast<int>(i));
  auto pattern = [&](double u, int y) {
    double v = 18.0;
    for (int i : by_row[static_cast<size_t>(y)]) {
      const Dot& d = dots[static_cast<size_t>(i)];
      const double dx = u - d.x, dy = y - d.y;
      if (std::fabs(dx) > 7) continue;
      v += d.a * std::exp(-(dx * dx + dy * dy) / (2 * 1.5 * 1.5));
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
      s.left(x, y) = to8(0.95 * pattern(x - d, y) + 1 + noise(rng));
    }
  return s;
}

// Every kernel set against the reference on one scene, with 1 and 2 threads; refined values
// within `tolerance` px. Returns how many failed fits keep the plain disparity by default.
size_t CompareKernelsWithReference(const Scene& s, double tolerance) {
  size_t kept_by_default = 0;
  ThreadPool pool(2);
  SgmOptions o;
  o.refine = false;
  o.smooth = false;  // the refinement's input: the plain disparities
  SgmMatcher coarse(o, pool, "scalar");
  SgmResult sgm;
  coarse.Match(s.left, s.right, {0, 64}, &sgm);
  o.refine = true;
  const int w = s.left.width(), h = s.left.height();
  const int rx = o.refine_width / 2, ry = o.refine_height / 2;
  // Every failed fit invalid (0), the default, and a larger bound (whose wide windows then need
  // more contrast).
  const double by_default = o.refine_max_residual;
  for (double max_residual : {0.0, by_default, 3.0}) {
    SCOPED_TRACE(max_residual);
    o.refine_max_residual = max_residual;
    // The reference for every pixel the kernels refine (rows ry .. h - ry, columns rx .. w - rx).
    std::vector<double> ref_d(static_cast<size_t>(w) * h, -1);
    enum State { kUntouched, kRefined, kInvalidated, kKept };
    std::vector<State> ref_state(ref_d.size(), kUntouched);
    size_t ambiguous = 0, refined = 0, invalidated = 0, kept = 0;
    std::vector<bool> skip(ref_d.size(), false);
    for (int y = ry; y < h - ry; ++y)
      for (int x = rx; x < w - rx; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x;
        const double d0 = sgm.disparity(x, y);
        if (!(d0 > 0)) continue;
        double d = 0, fit = 0, residual0 = 0;
        bool diverged = false;
        if (!RefPixel(s.left, s.right, x, y, d0, o, &d, &fit, &diverged, &residual0)) continue;
        ref_d[i] = d;
        const double max2 = max_residual * max_residual;
        bool wide_ambiguous = false;
        if (!diverged && fit >= o.refine_min_fit && d > 0) {
          ref_state[i] = kRefined;
        } else if (residual0 < max2 &&
                   RefWideSupport(s.left, s.right, x, y, d0, o, &wide_ambiguous)) {
          ref_state[i] = kKept;
        } else {
          ref_state[i] = kInvalidated;
        }
        // Pixels on a decision boundary may fall either way in float.
        if (std::fabs(fit - o.refine_min_fit) < 1e-3 || std::fabs(std::fabs(d - d0) - 1.0) < 1e-3 ||
            (max2 > 0 && std::fabs(residual0 - max2) < 1e-3 * max2) || wide_ambiguous) {
          skip[i] = true;
          ++ambiguous;
          continue;
        }
        refined += ref_state[i] == kRefined;
        invalidated += ref_state[i] == kInvalidated;
        kept += ref_state[i] == kKept;
      }
    EXPECT_GT(refined, 2000u);  // the case is not trivial
    if (refined <= 2000u) return 0;
    // Flat windows often move by exactly 2 x 0.5 px, on the divergence boundary.
    EXPECT_LT(ambiguous, (refined + invalidated + kept) / 10);
    EXPECT_GT(invalidated + kept, 50u);
    if (max_residual == 0.0) {
      EXPECT_EQ(kept, 0u);
    }
    if (max_residual == by_default) kept_by_default = kept;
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
            switch (ref_state[i]) {
              case kUntouched:  // no window: the SGM value stays
              case kKept:       // a flat window: the plain disparity stays
                bad_state += got != sgm.disparity(x, y);
                break;
              case kInvalidated:
                bad_state += got != 0.0f;
                break;
              case kRefined:
                if (!(got > 0.0f)) {
                  ++bad_state;
                  break;
                }
                max_err = std::max(max_err, std::fabs(got - ref_d[i]));
                bad_value += std::fabs(got - ref_d[i]) > tolerance;
                break;
            }
          }
        EXPECT_EQ(bad_state, 0u) << kernel << " " << threads;
        EXPECT_EQ(bad_value, 0u) << kernel << " " << threads << " max error " << max_err;
        EXPECT_EQ(static_cast<size_t>(r.refine_rejected), invalid) << kernel;
        EXPECT_NEAR(static_cast<double>(r.refine_kept), static_cast<double>(kept),
                    static_cast<double>(ambiguous))
            << kernel;
      }
    }
  }
  return kept_by_default;
}

TEST(SgmRefine, KernelsMatchTheDoubleReference) {
  // Bright dots with noise (few fits fail), and dim sparse dots (many fail, most in flat windows).
  for (const bool dim : {false, true}) {
    SCOPED_TRACE(dim ? "dim dots" : "bright dots");
    const Scene s = dim ? MakeDimScene(160, 40, 5, 20.2, 0.011, 0.006)
                        : MakeScene(160, 40, 3, 20.2, 0.011, 0.006);
    // Flat windows amplify float rounding in the refined value.
    const size_t kept = CompareKernelsWithReference(s, dim ? 5e-3 : 2e-3);
    if (dim) {
      EXPECT_GT(kept, 100u);  // the flat-window path is exercised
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
  o.smooth = false;  // the parabola, then the refinement alone
  SgmMatcher parabola(o, pool);
  SgmResult a;
  parabola.Match(s.left, s.right, {0, 64}, &a);
  o.refine = true;
  SgmMatcher refined(o, pool);
  SgmResult b;
  refined.Match(s.left, s.right, {0, 64}, &b);
  SgmMatcher smoothed(SgmOptions{}, pool);  // the defaults: refined, then smoothed
  SgmResult c;
  smoothed.Match(s.left, s.right, {0, 64}, &c);
  const Err ea = measure(a), eb = measure(b), ec = measure(c);
  ASSERT_GT(ea.n, static_cast<size_t>(w * h / 2));
  EXPECT_GT(eb.n, ea.n * 9 / 10);  // the fit test removes few pixels here
  EXPECT_LT(eb.mae, 0.06) << "parabola " << ea.mae;
  EXPECT_LT(eb.mae, 0.5 * ea.mae);
  EXPECT_LT(eb.max_phase_bias, 0.03) << "parabola " << ea.max_phase_bias;
  EXPECT_GT(ea.max_phase_bias, 2 * eb.max_phase_bias);  // the census parabola locks
  // The plane smoothing keeps the pixels and lowers the error further, with no phase bias.
  EXPECT_EQ(ec.n, eb.n);
  EXPECT_LT(ec.mae, 0.8 * eb.mae) << "refined " << eb.mae;
  EXPECT_LT(ec.max_phase_bias, 0.03) << "refined " << eb.max_phase_bias;
}

TEST(SgmRefine, FlatWindowsBetweenDimDotsKeepThePlainDisparity) {
  const Scene s = MakeDimScene(320, 120, 11, 30.3, 0.0123, 0.0071);
  ThreadPool pool(2);
  const int w = s.left.width(), h = s.left.height();
  struct Outcome {
    size_t valid = 0;
    double mae = 0, median = 0;
  };
  auto decode = [&](bool refine, double max_residual, SgmResult* r) {
    SgmOptions o;
    o.refine = refine;
    o.refine_max_residual = max_residual;
    o.smooth = false;  // the refinement alone
    SgmMatcher m(o, pool);
    m.Match(s.left, s.right, {0, 64}, r);
    Outcome out;
    std::vector<double> err;
    for (int y = 0; y < h; ++y)
      for (int x = 48; x < w; ++x) {  // the left border has no match
        const float d = r->disparity(x, y);
        if (!(d > 0)) continue;
        err.push_back(std::fabs(d - s.d_true[static_cast<size_t>(y) * w + x]));
      }
    out.valid = err.size();
    for (double e : err) out.mae += e;
    out.mae /= std::max<size_t>(1, err.size());
    std::nth_element(err.begin(), err.begin() + static_cast<ptrdiff_t>(err.size() / 2), err.end());
    out.median = err.empty() ? 0.0 : err[err.size() / 2];
    return out;
  };
  SgmResult plain_r, old_r, new_r;
  const Outcome plain = decode(false, 0.0, &plain_r);
  const Outcome old = decode(true, 0.0, &old_r);  // every failed fit invalid
  const Outcome now = decode(true, SgmOptions().refine_max_residual, &new_r);
  const size_t pixels = static_cast<size_t>(w - 48) * h;
  ASSERT_GT(plain.valid, pixels * 3 / 4) << "SGM itself must cover the plane";
  // The case: the fit test alone drops the windows between the dots.
  EXPECT_LT(old.valid, plain.valid * 8 / 10) << old.valid << " of " << plain.valid;
  // Flat windows between dots keep the plain disparity: the valid share does not collapse ...
  EXPECT_GT(now.valid, plain.valid * 85 / 100) << now.valid << " of " << plain.valid;
  EXPECT_GT(new_r.refine_kept, 0);
  // ... and accuracy holds: no worse than the plain disparities, the refined ones still better.
  EXPECT_LT(now.mae, 0.7 * plain.mae) << "plain " << plain.mae;
  EXPECT_LT(now.median, 0.1) << "plain " << plain.median;
  // Where the fit succeeds nothing changes: every pixel the fit test alone kept is the same.
  size_t changed = 0;
  for (size_t i = 0; i < old_r.disparity.size(); ++i)
    changed +=
        old_r.disparity.data()[i] > 0 && new_r.disparity.data()[i] != old_r.disparity.data()[i];
  EXPECT_EQ(changed, 0u);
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
