// SGM: the optimised matcher against a straightforward reference, on integers.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "nslslam/core/error.h"
#include "nslslam/depth/sgm.h"
#include "test_util.h"

namespace nsl::depth {
namespace {

// ---- the naive reference: every step written out, int arithmetic --------------------------------
struct Naive {
  int w, h, count, dmin;
  std::vector<int> S;       // [y][x][k]
  std::vector<int> raw;     // dmin + argmin
  std::vector<float> disp;  // after uniqueness / LR / sub-pixel (no speckle)
};

uint64_t NaiveCensus(const ImageU8& im, int x, int y, const SgmOptions& o) {
  auto at = [&](int xx, int yy) {
    return static_cast<int>(
        im(std::clamp(xx, 0, im.width() - 1), std::clamp(yy, 0, im.height() - 1)));
  };
  const int rx = o.census_width / 2, ry = o.census_height / 2;
  std::vector<std::pair<int, int>> win;
  for (int dy = -ry; dy <= ry; ++dy)
    for (int dx = -rx; dx <= rx; ++dx)
      if (dx != 0 || dy != 0) win.push_back({dx, dy});
  uint64_t code = 0;
  if (o.census == Census::kFull) {
    for (size_t i = 0; i < win.size(); ++i)
      if (at(x + win[i].first, y + win[i].second) < at(x, y)) code |= uint64_t{1} << i;
  } else {
    for (size_t i = 0; i < win.size() / 2; ++i)
      if (at(x + win[i].first, y + win[i].second) < at(x - win[i].first, y - win[i].second))
        code |= uint64_t{1} << i;
  }
  return code;
}

Naive RunNaive(const ImageU8& left, const ImageU8& right, const DisparityRange& r,
               const SgmOptions& o) {
  Naive n{left.width(), left.height(), r.count, r.min, {}, {}, {}};
  const int w = n.w, h = n.h, D = n.count, bits = o.CensusBits();
  std::vector<uint64_t> cl(w * h), cr(w * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      cl[y * w + x] = NaiveCensus(left, x, y, o);
      cr[y * w + x] = NaiveCensus(right, x, y, o);
    }
  auto C = [&](int x, int y, int k) {
    const int xr = x - r.min - k;
    if (xr < 0) return bits;
    return __builtin_popcountll(cl[y * w + x] ^ cr[y * w + xr]);
  };
  std::vector<std::pair<int, int>> dirs = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
  if (o.paths == 8) dirs.insert(dirs.end(), {{1, 1}, {-1, 1}, {1, -1}, {-1, -1}});
  n.S.assign(static_cast<size_t>(w) * h * D, 0);
  for (const auto& [dx, dy] : dirs) {
    std::vector<int> L(static_cast<size_t>(w) * h * D, -1);
    // Visit pixels so that p - r is always done before p.
    const int y0 = dy >= 0 ? 0 : h - 1, ys = dy >= 0 ? 1 : -1;
    const int x0 = dx >= 0 ? 0 : w - 1, xs = dx >= 0 ? 1 : -1;
    for (int yi = 0, y = y0; yi < h; ++yi, y += ys)
      for (int xi = 0, x = x0; xi < w; ++xi, x += xs) {
        const int px = x - dx, py = y - dy;
        int* l = &L[(static_cast<size_t>(y) * w + x) * D];
        if (px < 0 || py < 0 || px >= w || py >= h) {
          for (int k = 0; k < D; ++k) l[k] = C(x, y, k);
        } else {
          const int* q = &L[(static_cast<size_t>(py) * w + px) * D];
          const int mp = *std::min_element(q, q + D);
          for (int k = 0; k < D; ++k) {
            int m = std::min(q[k], mp + o.p2);
            if (k > 0) m = std::min(m, q[k - 1] + o.p1);
            if (k + 1 < D) m = std::min(m, q[k + 1] + o.p1);
            l[k] = C(x, y, k) + m - mp;
          }
        }
        for (int k = 0; k < D; ++k) n.S[(static_cast<size_t>(y) * w + x) * D + k] += l[k];
      }
  }
  n.raw.assign(static_cast<size_t>(w) * h, 0);
  n.disp.assign(static_cast<size_t>(w) * h, 0.0f);
  for (int y = 0; y < h; ++y) {
    const int* row = &n.S[static_cast<size_t>(y) * w * D];
    auto s = [&](int x, int k) { return row[x * D + k]; };
    for (int x = 0; x < w; ++x) {
      int kb = 0;
      for (int k = 1; k < D; ++k)
        if (s(x, k) < s(x, kb)) kb = k;
      n.raw[y * w + x] = r.min + kb;
      int second = 0xFFFF;
      for (int k = 0; k < D; ++k)
        if (std::abs(k - kb) > 1) second = std::min(second, s(x, k));
      if (kb == 0 || kb == D - 1) continue;
      if (o.uniqueness > 0 &&
          static_cast<float>(s(x, kb)) > static_cast<float>(1.0 - o.uniqueness) * second)
        continue;
      if (o.lr_max_diff >= 0) {
        const int q = x - kb;  // right pixel (before dmin): costs S(q + k, k)
        int rmin = 1 << 30, near = 1 << 30;
        for (int k = 0; k < D; ++k) {
          if (q + k < 0 || q + k >= w) continue;
          rmin = std::min(rmin, s(q + k, k));
          if (std::abs(k - kb) <= o.lr_max_diff) near = std::min(near, s(q + k, k));
        }
        if (near > rmin) continue;
      }
      float d = static_cast<float>(r.min + kb);
      if (o.subpixel) {
        const int c0 = s(x, kb - 1), c1 = s(x, kb), c2 = s(x, kb + 1);
        const int den = c0 + c2 - 2 * c1;
        if (den > 0) d += static_cast<float>(c0 - c2) / static_cast<float>(2 * den);
      }
      if (d > 0) n.disp[y * w + x] = d;
    }
  }
  return n;
}

// A dot pattern and a left view of a slanted plane with a box in front (disparities 8..30).
void MakePair(int w, int h, uint32_t seed, ImageU8* left, ImageU8* right) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(0, 12);
  std::bernoulli_distribution dot(0.15);
  right->Reset(w, h, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      (*right)(x, y) = static_cast<uint8_t>(dot(rng) ? 200 : 30 + noise(rng));
  left->Reset(w, h, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      int d = 8 + x / 8;
      if (x > w / 3 && x < w / 2 && y > h / 4 && y < 3 * h / 4) d = 30;
      const int xr = std::max(0, x - d);
      (*left)(x, y) = static_cast<uint8_t>(std::min(255, (*right)(xr, y) * 3 / 4 + noise(rng)));
    }
}

struct Case {
  const char* kernel;
  int threads;
  int paths;
  const char* census;
};

class SgmExact : public ::testing::TestWithParam<Case> {};

TEST_P(SgmExact, AggregatedCostsAndDisparitiesMatchTheNaiveReference) {
  const Case c = GetParam();
  if (!SgmKernelAvailable(c.kernel)) GTEST_SKIP() << "no " << c.kernel << " on this CPU/build";
  ImageU8 left, right;
  MakePair(97, 23, 7, &left, &right);
  SgmOptions o;
  o.paths = c.paths;
  o.census = *ParseName<Census>(c.census);
  o.speckle_size = 0;
  // The reference stops at the parabola (sgm_refine_test.cc and sgm_smooth_test.cc have the rest).
  o.refine = false;
  o.smooth = false;
  const DisparityRange r{3, 64};
  const Naive ref = RunNaive(left, right, r, o);
  ThreadPool pool(c.threads);
  SgmMatcher m(o, pool, c.kernel);
  m.KeepAggregatedCosts(true);
  SgmResult out;
  for (int rep = 0; rep < 2; ++rep) {  // the second run reuses every buffer
    m.Match(left, right, r, &out);
    const std::vector<uint16_t>& S = m.aggregated_costs();
    ASSERT_EQ(S.size(), ref.S.size());
    size_t bad = 0;
    for (size_t i = 0; i < S.size(); ++i) bad += S[i] != ref.S[i];
    EXPECT_EQ(bad, 0u) << "aggregated costs differ";
    size_t bad_raw = 0, bad_disp = 0;
    for (int y = 0; y < left.height(); ++y)
      for (int x = 0; x < left.width(); ++x) {
        bad_raw += out.raw(x, y) != ref.raw[y * left.width() + x];
        bad_disp += out.disparity(x, y) != ref.disp[y * left.width() + x];
      }
    EXPECT_EQ(bad_raw, 0u);
    EXPECT_EQ(bad_disp, 0u);
  }
  // The stages one by one (census of every row first, as the micro-benchmarks run them) give
  // the fused decode's result.
  SgmResult staged;
  m.Census(left, right);
  m.Aggregate(r, &staged);
  m.PostProcess(r, &staged);
  EXPECT_TRUE(staged.raw == out.raw);
  EXPECT_TRUE(staged.disparity == out.disparity);
}

INSTANTIATE_TEST_SUITE_P(
    Kernels, SgmExact,
    ::testing::Values(Case{"scalar", 1, 8, "census"}, Case{"sse2", 2, 8, "census"},
                      Case{"avx2", 2, 8, "census"}, Case{"avx2", 1, 8, "census"},
                      Case{"avx2", 3, 4, "census"}, Case{"sse2", 1, 4, "cs_census"},
                      Case{"avx2", 2, 8, "cs_census"}, Case{"scalar", 2, 4, "cs_census"},
                      Case{"avx512", 2, 8, "census"}, Case{"avx512", 1, 8, "census"},
                      Case{"avx512", 3, 4, "census"}, Case{"avx512", 2, 8, "cs_census"},
                      Case{"avx512", 1, 4, "cs_census"}),
    [](const ::testing::TestParamInfo<Case>& i) {
      return std::string(i.param.kernel) + "_t" + std::to_string(i.param.threads) + "_p" +
             std::to_string(i.param.paths) + "_" + i.param.census;
    });

TEST(Sgm, KernelsAgreeOnALargerFrame) {
  ImageU8 left, right;
  MakePair(320, 90, 3, &left, &right);
  SgmOptions o;
  // Integers and the parabola agree exactly; the refinement and the smoothing to float rounding.
  o.refine = false;
  o.smooth = false;
  ThreadPool pool(2);
  for (const char* kernel : {"auto", "avx2", "avx512"}) {
    if (!SgmKernelAvailable(kernel)) continue;
    SgmMatcher a(o, pool, "scalar"), b(o, pool, kernel);
    SgmResult ra, rb;
    // 96 and 224 disparities (the default depth range at 848x480: 7 AVX2 registers per pixel)
    // are no multiple of 64: the avx512 set hands them to the avx2 one.
    for (const DisparityRange r : {DisparityRange{0, 96}, DisparityRange{4, 224},
                                   DisparityRange{0, 128}, DisparityRange{5, 64}}) {
      a.Match(left, right, r, &ra);
      b.Match(left, right, r, &rb);
      EXPECT_TRUE(ra.raw == rb.raw) << kernel << " " << r.count;
      EXPECT_TRUE(ra.disparity == rb.disparity) << kernel << " " << r.count;
    }
  }
  // A frame narrower than one AVX-512 register (its census runs on the avx2 set).
  MakePair(48, 20, 4, &left, &right);
  for (const char* kernel : {"avx2", "avx512"}) {
    if (!SgmKernelAvailable(kernel)) continue;
    SgmMatcher a(o, pool, "scalar"), b(o, pool, kernel);
    SgmResult ra, rb;
    a.Match(left, right, {0, 32}, &ra);
    b.Match(left, right, {0, 32}, &rb);
    EXPECT_TRUE(ra.raw == rb.raw) << kernel;
    EXPECT_TRUE(ra.disparity == rb.disparity) << kernel;
  }
}

// Speckle removal, written out: one BFS over the whole image, regions smaller than min_size go.
void NaiveSpeckles(int w, int h, int min_size, float max_diff, std::vector<float>* disp) {
  std::vector<int> label(static_cast<size_t>(w) * h, 0);
  int next = 0;
  for (int s = 0; s < w * h; ++s) {
    if ((*disp)[s] <= 0.0f || label[s] != 0) continue;
    std::vector<int> region = {s};
    label[s] = ++next;
    for (size_t i = 0; i < region.size(); ++i) {
      const int q = region[i], x = q % w, y = q / w;
      const int nbs[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& nb : nbs) {
        if (nb[0] < 0 || nb[0] >= w || nb[1] < 0 || nb[1] >= h) continue;
        const int n = nb[1] * w + nb[0];
        if (label[n] != 0 || (*disp)[n] <= 0.0f || std::fabs((*disp)[n] - (*disp)[q]) > max_diff)
          continue;
        label[n] = next;
        region.push_back(n);
      }
    }
    if (static_cast<int>(region.size()) < min_size)
      for (int q : region) (*disp)[q] = 0.0f;
  }
}

TEST(Sgm, BandedSpeckleRemovalMatchesOneBfs) {
  // Piecewise-constant disparities with noise, holes and thin regions that cross the bands.
  const int w = 131, h = 97;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> d(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float v = 10.0f + static_cast<float>((x / 9 + y / 7) % 5) * 3.0f;
      if (x % 23 == 0) v = 40.0f;  // one-pixel columns through every band
      if (u(rng) < 0.15f) v = 0.0f;
      if (u(rng) < 0.1f) v += 5.0f * u(rng);
      d[static_cast<size_t>(y) * w + x] = v;
    }
  SgmOptions o;
  o.speckle_size = 40;
  o.smooth = false;  // speckle removal alone
  std::vector<float> expected = d;
  NaiveSpeckles(w, h, o.speckle_size, static_cast<float>(o.speckle_max_diff), &expected);
  size_t removed = 0, kept = 0;
  for (size_t i = 0; i < d.size(); ++i) {
    removed += d[i] > 0.0f && expected[i] == 0.0f;
    kept += expected[i] > 0.0f;
  }
  ASSERT_GT(removed, 500u);  // the case is not trivial
  ASSERT_GT(kept, 2000u);
  for (int threads : {1, 2, 3, 5}) {
    ThreadPool pool(threads);
    SgmMatcher m(o, pool);
    SgmResult r;
    for (int rep = 0; rep < 2; ++rep) {
      r.disparity.Reset(w, h, 0.0f);
      r.confidence.Reset(w, h, 0.5f);
      std::copy(d.begin(), d.end(), r.disparity.data());
      for (size_t i = 0; i < d.size(); ++i)
        if (d[i] == 0.0f) r.confidence.data()[i] = 0.0f;
      m.PostProcess({0, 32}, &r);
      size_t bad = 0;
      for (size_t i = 0; i < d.size(); ++i) {
        bad += r.disparity.data()[i] != expected[i];
        bad += (r.disparity.data()[i] == 0.0f) != (r.confidence.data()[i] == 0.0f);
      }
      EXPECT_EQ(bad, 0u) << threads << " threads";
    }
  }
}

TEST(Sgm, FusedDecodeEqualsTheStagesWithSpeckleRemoval) {
  // Match labels the speckle regions inside the aggregation passes (two bands meeting wherever
  // the passes met); the stages run the banded removal that is tested against one BFS above.
  ImageU8 left, right;
  MakePair(203, 71, 9, &left, &right);
  SgmOptions o;
  o.speckle_size = 60;
  for (int threads : {1, 2, 3}) {
    ThreadPool pool(threads);
    SgmMatcher m(o, pool);
    SgmResult fused, staged;
    for (int rep = 0; rep < 2; ++rep) {
      m.Match(left, right, {0, 64}, &fused);
      m.Census(left, right);
      m.Aggregate({0, 64}, &staged);
      m.PostProcess({0, 64}, &staged, &left, &right);
      EXPECT_TRUE(fused.disparity == staged.disparity) << threads << " threads";
      EXPECT_TRUE(fused.confidence == staged.confidence) << threads << " threads";
    }
  }
}

TEST(Sgm, InvalidPixelsAreZeroAndNeverGuessed) {
  ImageU8 left, right;
  MakePair(128, 48, 11, &left, &right);
  ThreadPool pool(2);
  SgmOptions o;
  SgmMatcher m(o, pool);
  SgmResult r;
  m.Match(left, right, {0, 64}, &r);
  size_t valid = 0;
  for (size_t i = 0; i < r.disparity.size(); ++i) {
    const float d = r.disparity.data()[i];
    ASSERT_TRUE(std::isfinite(d));
    ASSERT_GE(d, 0.0f);
    if (d == 0.0f) {
      EXPECT_EQ(r.confidence.data()[i], 0.0f);
    } else {
      ++valid;
      EXPECT_GT(r.confidence.data()[i], 0.0f);
      EXPECT_LE(r.confidence.data()[i], 1.0f);
    }
  }
  EXPECT_GT(valid, r.disparity.size() / 3);
  // No texture at all: every disparity is equally good, nothing is valid.
  const ImageU8 flat(128, 48, 90);
  m.Match(flat, flat, {0, 64}, &r);
  for (float d : r.disparity.pixels()) ASSERT_EQ(d, 0.0f);
}

TEST(Sgm, OptionsValidationNamesTheField) {
  auto expect_error = [](auto mutate, const std::string& field) {
    SgmOptions o;
    mutate(o);
    try {
      o.Validate();
      ADD_FAILURE() << "no error for " << field;
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).rfind(field + " ", 0), 0u) << e.what();
    }
  };
  SgmOptions ok;
  EXPECT_NO_THROW(ok.Validate());
  expect_error([](SgmOptions& o) { o.min_depth = 0; }, "min_depth");
  expect_error([](SgmOptions& o) { o.max_depth = 0.1; }, "max_depth");
  EXPECT_FALSE(ParseName<Census>("sad").has_value());  // an enum: the config edge refuses names
  expect_error([](SgmOptions& o) { o.census_width = 8; }, "census_width");
  expect_error([](SgmOptions& o) { o.census_height = 0; }, "census_height");
  expect_error([](SgmOptions& o) { o.census_width = 11; }, "census_width");  // 76 bits
  expect_error([](SgmOptions& o) { o.p1 = -1; }, "p1");
  expect_error([](SgmOptions& o) { o.p2 = 5; }, "p2");
  expect_error([](SgmOptions& o) { o.p2 = 200; }, "p2");  // 200 + 62 > 255
  expect_error([](SgmOptions& o) { o.paths = 6; }, "paths");
  expect_error([](SgmOptions& o) { o.uniqueness = 1.0; }, "uniqueness");
  expect_error([](SgmOptions& o) { o.speckle_size = -1; }, "speckle_size");
  expect_error([](SgmOptions& o) { o.speckle_max_diff = -1; }, "speckle_max_diff");
  expect_error([](SgmOptions& o) { o.refine_width = 4; }, "refine_width");
  expect_error([](SgmOptions& o) { o.refine_width = 17; }, "refine_width");
  expect_error([](SgmOptions& o) { o.refine_height = -1; }, "refine_height");
  expect_error([](SgmOptions& o) { o.refine_passes = 0; }, "refine_passes");
  expect_error([](SgmOptions& o) { o.refine_min_fit = 1.0; }, "refine_min_fit");
  expect_error([](SgmOptions& o) { o.refine_min_fit = std::nan(""); }, "refine_min_fit");
  expect_error([](SgmOptions& o) { o.smooth_radius = 0; }, "smooth_radius");
  expect_error([](SgmOptions& o) { o.smooth_radius = 9; }, "smooth_radius");
  expect_error([](SgmOptions& o) { o.smooth_step = 0; }, "smooth_step");
  expect_error([](SgmOptions& o) { o.smooth_step = 3; }, "smooth_step");  // does not divide 4
  expect_error([](SgmOptions& o) { o.smooth_max_diff = 0; }, "smooth_max_diff");
  expect_error([](SgmOptions& o) { o.smooth_min_share = 0; }, "smooth_min_share");
  expect_error([](SgmOptions& o) { o.smooth_min_share = 1.5; }, "smooth_min_share");
}

TEST(Sgm, DisparityRangeFromDepthRange) {
  // fx * B = 44.2: 10 m -> 4.42 px, 0.2 m -> 221 px.
  const DisparityRange r = DisparityRangeFor({44.2, 0.0}, 0.2, 10.0, 848);
  EXPECT_EQ(r.min, 4);
  EXPECT_EQ(r.count % 32, 0);
  EXPECT_GE(r.max(), 221);
  EXPECT_LT(r.max(), 221 + 32);
  const DisparityRange clipped = DisparityRangeFor({200.0, 0.0}, 0.2, 10.0, 848);  // 20..1000 px
  EXPECT_EQ(clipped.count, 256);
  EXPECT_EQ(clipped.min, 20);
  EXPECT_THROW(DisparityRangeFor({-1, 0.0}, 0.2, 10, 848), Error);
  EXPECT_THROW(DisparityRangeFor({44.2, std::nan("")}, 0.2, 10, 848), Error);
}

// cx_right - cx_left = c shifts every disparity by -c: d = fx * B / z - c.
TEST(Sgm, DisparityRangeShiftsByThePrincipalPointOffset) {
  // c = -20: 24.42..241 px.
  const DisparityRange lower = DisparityRangeFor({44.2, -20.0}, 0.2, 10.0, 848);
  EXPECT_EQ(lower.min, 24);
  EXPECT_GE(lower.max(), 241);
  EXPECT_LT(lower.max(), 241 + 32);
  // c = +20: -15.58..201 px; the matcher searches from 0 (depths beyond 44.2 / 20 m are lost).
  const DisparityRange higher = DisparityRangeFor({44.2, 20.0}, 0.2, 10.0, 848);
  EXPECT_EQ(higher.min, 0);
  EXPECT_GE(higher.max(), 201);
  EXPECT_LT(higher.max(), 201 + 32);
  // c = +300: every depth of 0.2..10 m has a disparity below 0 -> refused, naming the offset.
  test::ExpectErrorContaining(
      [] {
        DisparityRangeFor({44.2, 300.0}, 0.2, 10.0, 848);
      },
      {"cx_right - cx_left = 300", "min_depth", "0.2..10 m"});
  // c = -900: every disparity lies beyond the 848 px image.
  test::ExpectErrorContaining(
      [] {
        DisparityRangeFor({44.2, -900.0}, 0.2, 10.0, 848);
      },
      {"cx_right - cx_left = -900", "image width 848"});
}

}  // namespace
}  // namespace nsl::depth
