#pragma once
// Depth-map metrics against ground truth, per frame and over a sequence.
//
// A ground-truth pixel is valid when it is finite and min_depth < g (and g <= max_depth when
// max_depth > 0); an estimated pixel is valid when it is finite and e > 0. Metrics are computed
// over the pixels where both are valid (count = N_both):
//   rmse = sqrt(mean((e - g)^2)), mae = mean(|e - g|), absrel = mean(|e - g| / g),
//   delta_105 / delta_125 = fraction of pixels with max(e / g, g / e) < 1.05 / 1.25,
//   median_abs_error = the median of |e - g| (the mean of the two middle values when N_both is
//   even): robust to the few gross errors that dominate rmse and mae on real data,
//   valid_fraction = N_both / N_gt (the share of valid ground truth that the estimate covers).
// Undefined values are reported as 0, never NaN: with count == 0 (measured() is false: nothing
// was measured) every error metric is 0, and with gt_count == 0 valid_fraction is 0 as well.
// Check measured() and the counts before reading the metrics.

#include <cstdint>
#include <vector>

#include "nslslam/core/image.h"

namespace nsl::eval {

struct DepthMetricsOptions {
  double min_depth = 0.0;
  double max_depth = 0.0;

  // Throws nsl::Error naming the field, e.g. "min_depth must be non-negative".
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("min_depth", min_depth, "ground-truth depth must exceed this to count (m)");
    v("max_depth", max_depth, "ground-truth depth above this is ignored (m); 0 = no upper bound");
  }
};

struct DepthMetrics {
  int64_t gt_count = 0;                  // N_gt: valid ground-truth pixels
  int64_t count = 0;                     // N_both: valid in ground truth and estimate
  double rmse = 0, mae = 0, absrel = 0;  // metres, metres, ratio
  double delta_105 = 0, delta_125 = 0;   // fractions in [0, 1]
  double median_abs_error = 0;           // metres
  double valid_fraction = 0;             // N_both / N_gt

  // Whether any pixel was valid in both (count > 0); the error metrics are undefined otherwise.
  bool measured() const { return count > 0; }
};

namespace detail {
// Running sums behind the metrics (pixel counts and error sums).
struct DepthSums {
  int64_t gt_count = 0, count = 0, delta_105 = 0, delta_125 = 0;
  double sq = 0, abs = 0, rel = 0;
};

// The pooled median of |e - g| over many frames without keeping every pixel's error: a histogram
// of logarithmic bins, each 0.1 % wide (1 um .. 10 km; errors below 1 um count as 0, above as
// the last bin). Median() is within 0.05 % of the exact median (or below 1 um of it).
class AbsErrorHistogram {
 public:
  AbsErrorHistogram();
  void Add(double abs_error);
  int64_t count() const { return count_; }
  double Median() const;  // 0 when empty

 private:
  std::vector<int64_t> bins_;
  int64_t count_ = 0;
};
}  // namespace detail

// Metrics of one frame. Throws nsl::Error for invalid options or images of different sizes (the
// message names both sizes).
DepthMetrics ComputeDepthMetrics(const DepthImage& gt, const DepthImage& est,
                                 const DepthMetricsOptions& options = {});

// Sequence summary: `pooled` sums over all pixels of all frames (rmse = sqrt(total squared error /
// total count), valid_fraction = total N_both / total N_gt; median_abs_error is the median over
// all pixels, exact for one frame, from detail::AbsErrorHistogram for more); `frame_mean`
// averages the per-frame values, the error metrics over the frames with count > 0
// (frames_with_overlap of them) and valid_fraction over the frames with gt_count > 0
// (frames_with_gt). Both carry the total gt_count and count.
struct DepthSummary {
  int frames = 0;
  int frames_with_gt = 0;
  int frames_with_overlap = 0;
  DepthMetrics pooled;
  DepthMetrics frame_mean;
};

class DepthMetricsAccumulator {
 public:
  // Throws nsl::Error for invalid options.
  explicit DepthMetricsAccumulator(const DepthMetricsOptions& options = {});

  // Adds one frame and returns its metrics. Throws nsl::Error for images of different sizes (the
  // accumulator is then unchanged). Frames may differ in size from each other.
  const DepthMetrics& Add(const DepthImage& gt, const DepthImage& est);

  const std::vector<DepthMetrics>& frames() const { return frames_; }
  DepthSummary Summary() const;

 private:
  DepthMetricsOptions options_;
  detail::DepthSums total_;
  detail::AbsErrorHistogram histogram_;
  std::vector<DepthMetrics> frames_;
};

}  // namespace nsl::eval
