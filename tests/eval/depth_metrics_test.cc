#include "nslslam/eval/depth_metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include "test_util.h"

namespace nsl::eval {
namespace {

using test::ExpectError;

DepthImage Make(int w, int h, const std::vector<float>& values) {
  DepthImage img(w, h);
  EXPECT_EQ(values.size(), img.size());
  img.pixels() = values;
  return img;
}

const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();

// gt valid: 1, 2, 8, 4, 2, 3 (0 and NaN are not); the estimate covers (1 -> 1.25), (4 -> 4) and
// (2 -> 2.25); 2 -> 0, 8 -> NaN and 3 -> inf are missing.
DepthImage Gt1() { return Make(4, 2, {1, 2, 0, 8, 4, kNaN, 2, 3}); }
DepthImage Est1() { return Make(4, 2, {1.25f, 0, 5, kNaN, 4, 3, 2.25f, kInf}); }

void ExpectAllFinite(const DepthMetrics& m) {
  for (double v : {m.rmse, m.mae, m.absrel, m.delta_105, m.delta_125, m.valid_fraction}) {
    EXPECT_TRUE(std::isfinite(v));
  }
}

TEST(DepthMetrics, HandComputedFrame) {
  const DepthMetrics m = ComputeDepthMetrics(Gt1(), Est1());
  EXPECT_EQ(m.gt_count, 6);
  EXPECT_EQ(m.count, 3);
  EXPECT_DOUBLE_EQ(m.rmse, std::sqrt(0.125 / 3));
  EXPECT_DOUBLE_EQ(m.mae, 0.5 / 3);
  EXPECT_DOUBLE_EQ(m.absrel, 0.125);           // (0.25 + 0 + 0.125) / 3
  EXPECT_DOUBLE_EQ(m.delta_105, 1.0 / 3);      // ratios 1.25, 1, 1.125
  EXPECT_DOUBLE_EQ(m.delta_125, 2.0 / 3);      // 1.25 is not < 1.25
  EXPECT_DOUBLE_EQ(m.median_abs_error, 0.25);  // errors 0.25, 0, 0.25
  EXPECT_DOUBLE_EQ(m.valid_fraction, 0.5);
}

// The naive definition: every |e - g| over the pixels valid in both, sorted, the middle value (the
// mean of the two middle ones for an even count).
double NaiveMedian(const std::vector<std::pair<DepthImage, DepthImage>>& frames) {
  std::vector<double> err;
  for (const auto& [gt, est] : frames)
    for (size_t k = 0; k < gt.size(); ++k) {
      const double g = gt.data()[k], e = est.data()[k];
      if (std::isfinite(g) && g > 0 && std::isfinite(e) && e > 0) err.push_back(std::abs(e - g));
    }
  if (err.empty()) return 0.0;
  std::sort(err.begin(), err.end());
  const size_t n = err.size();
  return n % 2 == 1 ? err[n / 2] : 0.5 * (err[n / 2 - 1] + err[n / 2]);
}

// A frame of random depths with holes in both and errors of a few millimetres (and a few gross).
std::pair<DepthImage, DepthImage> RandomFrame(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> z(0.3f, 4.0f), u(0.0f, 1.0f);
  std::normal_distribution<float> n(0.0f, 0.004f);
  DepthImage gt(w, h), est(w, h);
  for (size_t k = 0; k < gt.size(); ++k) {
    gt.data()[k] = u(rng) < 0.1f ? 0.0f : z(rng);
    est.data()[k] = u(rng) < 0.15f ? 0.0f : gt.data()[k] + n(rng) + (u(rng) < 0.02f ? 0.5f : 0.0f);
  }
  return {gt, est};
}

TEST(DepthMetrics, MedianAbsErrorIsTheNaiveMedian) {
  // Even count: errors 0.5, 0.25, 1, 2 -> (0.5 + 1) / 2.
  DepthMetrics m = ComputeDepthMetrics(Make(4, 1, {1, 2, 3, 4}), Make(4, 1, {1.5f, 2.25f, 4, 6}));
  EXPECT_EQ(m.count, 4);
  EXPECT_DOUBLE_EQ(m.median_abs_error, 0.75);
  // Odd and even counts of random frames: exactly the naive value.
  for (const auto& [w, h] : {std::pair{101, 37}, std::pair{64, 48}}) {
    const auto f = RandomFrame(w, h, static_cast<uint32_t>(w));
    m = ComputeDepthMetrics(f.first, f.second);
    EXPECT_EQ(m.median_abs_error, NaiveMedian({f})) << w << "x" << h << ", count " << m.count;
    EXPECT_GT(m.median_abs_error, 0.001);
  }
  EXPECT_EQ(ComputeDepthMetrics(Make(2, 1, {1, 1}), Make(2, 1, {0, 0})).median_abs_error, 0.0);
}

TEST(DepthMetricsAccumulator, PooledMedianOverFrames) {
  std::vector<std::pair<DepthImage, DepthImage>> frames;
  DepthMetricsAccumulator acc;
  double mean_of_medians = 0;
  for (uint32_t i = 0; i < 3; ++i) {
    frames.push_back(RandomFrame(90, 60, 7 + i));
    const DepthMetrics& f = acc.Add(frames.back().first, frames.back().second);
    EXPECT_EQ(f.median_abs_error, NaiveMedian({frames.back()}));
    mean_of_medians += f.median_abs_error / 3;
  }
  const DepthSummary s = acc.Summary();
  // Pooled over all pixels of all frames, from 0.1 %-wide bins: within 0.05 % of the naive value.
  const double naive = NaiveMedian(frames);
  EXPECT_NEAR(s.pooled.median_abs_error, naive, 5e-4 * naive);
  EXPECT_DOUBLE_EQ(s.frame_mean.median_abs_error, mean_of_medians);
  // One frame: the exact value.
  DepthMetricsAccumulator one;
  one.Add(frames[0].first, frames[0].second);
  EXPECT_EQ(one.Summary().pooled.median_abs_error, NaiveMedian({frames[0]}));
  // Exact estimates: errors of 0 fall in the bin below 1 um, which stands for 0.
  DepthMetricsAccumulator perfect;
  perfect.Add(frames[0].first, frames[0].first);
  perfect.Add(frames[1].first, frames[1].first);
  EXPECT_EQ(perfect.Summary().pooled.median_abs_error, 0.0);
}

TEST(DepthMetrics, RatioUsesBothDirections) {
  // e/g = 0.8 -> max(e/g, g/e) = 1.25: not within delta_125. 3.5/4 -> 1.143: within.
  const DepthMetrics m = ComputeDepthMetrics(Make(2, 1, {5, 4}), Make(2, 1, {4, 3.5f}));
  EXPECT_EQ(m.count, 2);
  EXPECT_DOUBLE_EQ(m.delta_125, 0.5);
  EXPECT_DOUBLE_EQ(m.delta_105, 0.0);
}

TEST(DepthMetrics, DepthRange) {
  DepthMetricsOptions opt;
  opt.min_depth = 1.5;  // drops g = 1
  DepthMetrics m = ComputeDepthMetrics(Gt1(), Est1(), opt);
  EXPECT_EQ(m.gt_count, 5);
  EXPECT_EQ(m.count, 2);
  EXPECT_DOUBLE_EQ(m.mae, 0.125);
  opt.max_depth = 3;  // keeps 2, 2, 3 (inclusive)
  m = ComputeDepthMetrics(Gt1(), Est1(), opt);
  EXPECT_EQ(m.gt_count, 3);
  EXPECT_EQ(m.count, 1);
  EXPECT_DOUBLE_EQ(m.rmse, 0.25);
  EXPECT_DOUBLE_EQ(m.valid_fraction, 1.0 / 3);
  // min_depth is exclusive.
  opt = DepthMetricsOptions{};
  opt.min_depth = 1.0;
  EXPECT_EQ(ComputeDepthMetrics(Gt1(), Est1(), opt).gt_count, 5);
}

TEST(DepthMetrics, EmptyCasesReportZerosNotNaN) {
  // No valid ground truth at all.
  DepthMetrics m = ComputeDepthMetrics(Make(2, 1, {0, kNaN}), Make(2, 1, {1, 1}));
  EXPECT_EQ(m.gt_count, 0);
  EXPECT_EQ(m.count, 0);
  EXPECT_FALSE(m.measured());
  ExpectAllFinite(m);
  EXPECT_EQ(m.rmse, 0.0);
  EXPECT_EQ(m.valid_fraction, 0.0);
  // Ground truth but no estimate.
  m = ComputeDepthMetrics(Make(2, 1, {1, 2}), Make(2, 1, {0, -1}));
  EXPECT_EQ(m.gt_count, 2);
  EXPECT_EQ(m.count, 0);
  EXPECT_FALSE(m.measured());
  ExpectAllFinite(m);
  // One pixel in both: measured.
  EXPECT_TRUE(ComputeDepthMetrics(Make(2, 1, {1, 2}), Make(2, 1, {0, 2})).measured());
  EXPECT_EQ(m.valid_fraction, 0.0);
  // Empty images.
  m = ComputeDepthMetrics(DepthImage(), DepthImage());
  EXPECT_EQ(m.gt_count, 0);
  ExpectAllFinite(m);
}

TEST(DepthMetrics, PerfectEstimate) {
  const DepthImage gt = Make(3, 1, {0.5f, 1.0f, 7.0f});
  const DepthMetrics m = ComputeDepthMetrics(gt, gt);
  EXPECT_EQ(m.count, 3);
  EXPECT_EQ(m.rmse, 0.0);
  EXPECT_EQ(m.absrel, 0.0);
  EXPECT_EQ(m.delta_105, 1.0);
  EXPECT_EQ(m.delta_125, 1.0);
  EXPECT_EQ(m.valid_fraction, 1.0);
}

TEST(DepthMetrics, RejectsSizeMismatchAndBadOptions) {
  ExpectError([] { ComputeDepthMetrics(DepthImage(4, 2), DepthImage(3, 2)); },
              "ground truth is 4x2 but the estimate is 3x2");
  DepthMetricsOptions opt;
  opt.min_depth = -1;
  ExpectError([&] { opt.Validate(); }, "min_depth must be non-negative");
  opt = DepthMetricsOptions{};
  opt.max_depth = NAN;
  ExpectError([&] { opt.Validate(); }, "max_depth must be non-negative");
  opt = DepthMetricsOptions{};
  opt.min_depth = 2;
  opt.max_depth = 1;
  ExpectError([&] { ComputeDepthMetrics(Gt1(), Est1(), opt); },
              "max_depth (1) must exceed min_depth (2)");
  ExpectError([&] { DepthMetricsAccumulator acc(opt); }, "max_depth");
}

TEST(DepthMetricsAccumulator, PooledAndFrameMean) {
  DepthMetricsAccumulator acc;
  acc.Add(Gt1(), Est1());
  // Frame 2: errors 1 and 0 on g = 2.
  const DepthMetrics& f2 = acc.Add(Make(2, 1, {2, 2}), Make(2, 1, {3, 2}));
  EXPECT_EQ(f2.count, 2);
  EXPECT_DOUBLE_EQ(f2.rmse, std::sqrt(0.5));
  // Frame 3: no ground truth. Frame 4: ground truth, no estimate.
  acc.Add(Make(2, 1, {0, 0}), Make(2, 1, {1, 1}));
  acc.Add(Make(1, 2, {1, 1}), Make(1, 2, {0, 0}));
  ExpectError([&] { acc.Add(DepthImage(2, 2), DepthImage(2, 1)); }, "2x2 but the estimate is 2x1");

  ASSERT_EQ(acc.frames().size(), 4u);
  EXPECT_EQ(acc.frames()[2].gt_count, 0);
  EXPECT_EQ(acc.frames()[3].gt_count, 2);
  EXPECT_EQ(acc.frames()[3].count, 0);

  const DepthSummary s = acc.Summary();
  EXPECT_EQ(s.frames, 4);
  EXPECT_EQ(s.frames_with_gt, 3);
  EXPECT_EQ(s.frames_with_overlap, 2);
  const DepthMetrics& p = s.pooled;
  EXPECT_EQ(p.gt_count, 10);
  EXPECT_EQ(p.count, 5);
  EXPECT_DOUBLE_EQ(p.rmse, std::sqrt(1.125 / 5));
  EXPECT_DOUBLE_EQ(p.mae, 1.5 / 5);
  EXPECT_DOUBLE_EQ(p.absrel, 0.875 / 5);
  EXPECT_DOUBLE_EQ(p.delta_105, 2.0 / 5);
  EXPECT_DOUBLE_EQ(p.delta_125, 3.0 / 5);
  EXPECT_DOUBLE_EQ(p.valid_fraction, 0.5);
  const DepthMetrics& m = s.frame_mean;
  EXPECT_EQ(m.gt_count, 10);
  EXPECT_EQ(m.count, 5);
  EXPECT_DOUBLE_EQ(m.rmse, (std::sqrt(0.125 / 3) + std::sqrt(0.5)) / 2);
  EXPECT_DOUBLE_EQ(m.mae, (0.5 / 3 + 0.5) / 2);
  EXPECT_DOUBLE_EQ(m.absrel, (0.125 + 0.25) / 2);
  EXPECT_DOUBLE_EQ(m.delta_105, (1.0 / 3 + 0.5) / 2);
  EXPECT_DOUBLE_EQ(m.delta_125, (2.0 / 3 + 0.5) / 2);
  EXPECT_DOUBLE_EQ(m.valid_fraction, (0.5 + 1.0 + 0.0) / 3);
  ExpectAllFinite(p);
  ExpectAllFinite(m);
}

TEST(DepthMetricsAccumulator, EmptyAccumulatorIsAllZero) {
  const DepthSummary s = DepthMetricsAccumulator().Summary();
  EXPECT_EQ(s.frames, 0);
  EXPECT_EQ(s.pooled.count, 0);
  EXPECT_FALSE(s.pooled.measured());
  ExpectAllFinite(s.pooled);
  ExpectAllFinite(s.frame_mean);
}

TEST(DepthMetricsAccumulator, OptionsApplyToEveryFrame) {
  DepthMetricsOptions opt;
  opt.max_depth = 2.5;
  DepthMetricsAccumulator acc(opt);
  acc.Add(Gt1(), Est1());  // keeps 1, 2, 2 -> both: (1, 1.25), (2, 2.25)
  EXPECT_EQ(acc.Summary().pooled.gt_count, 3);
  EXPECT_EQ(acc.Summary().pooled.count, 2);
  EXPECT_DOUBLE_EQ(acc.Summary().pooled.rmse, 0.25);
}

TEST(DepthMetricsOptions, VisitFieldsListsEveryField) {
  std::vector<std::string> names;
  DepthMetricsOptions opt;
  opt.VisitFields([&](const char* name, double&, const char*) { names.push_back(name); });
  EXPECT_EQ(names, (std::vector<std::string>{"min_depth", "max_depth"}));
  EXPECT_NO_THROW(opt.Validate());
}

}  // namespace
}  // namespace nsl::eval
