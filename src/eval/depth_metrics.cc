#include "nslslam/eval/depth_metrics.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "nslslam/core/error.h"

namespace nsl::eval {
namespace {

// Also collects |e - g| of every pixel counted into `abs_errors` (cleared first).
detail::DepthSums Accumulate(const DepthImage& gt, const DepthImage& est,
                             const DepthMetricsOptions& options, std::vector<double>* abs_errors) {
  Require(gt.SameSize(est), "depth metrics: ground truth is ", gt.width(), "x", gt.height(),
          " but the estimate is ", est.width(), "x", est.height());
  detail::DepthSums s;
  abs_errors->clear();
  const double lo = options.min_depth;
  const double hi = options.max_depth > 0 ? options.max_depth : INFINITY;
  const float* g = gt.data();
  const float* e = est.data();
  for (size_t k = 0; k < gt.size(); ++k) {
    const double gv = g[k];
    if (!std::isfinite(gv) || !(gv > lo) || !(gv <= hi)) continue;
    ++s.gt_count;
    const double ev = e[k];
    if (!std::isfinite(ev) || !(ev > 0)) continue;
    ++s.count;
    const double diff = ev - gv;
    s.sq += diff * diff;
    s.abs += std::abs(diff);
    abs_errors->push_back(std::abs(diff));
    s.rel += std::abs(diff) / gv;
    const double ratio = std::max(ev / gv, gv / ev);
    if (ratio < 1.05) ++s.delta_105;
    if (ratio < 1.25) ++s.delta_125;
  }
  return s;
}

// The median (the mean of the two middle values for an even count); reorders `v`.
double MedianOf(std::vector<double>& v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  return 0.5 * (*std::max_element(v.begin(), v.begin() + static_cast<ptrdiff_t>(mid)) + upper);
}

constexpr double kHistMin = 1e-6;     // metres: bin 0 holds the errors below
constexpr double kHistRatio = 1.001;  // bin width, relative
constexpr double kHistMax = 1e4;      // metres: the last bin holds the errors above

DepthMetrics FromSums(const detail::DepthSums& s) {
  DepthMetrics m;
  m.gt_count = s.gt_count;
  m.count = s.count;
  if (s.count > 0) {
    const double n = static_cast<double>(s.count);
    m.rmse = std::sqrt(s.sq / n);
    m.mae = s.abs / n;
    m.absrel = s.rel / n;
    m.delta_105 = static_cast<double>(s.delta_105) / n;
    m.delta_125 = static_cast<double>(s.delta_125) / n;
  }
  if (s.gt_count > 0) {
    m.valid_fraction = static_cast<double>(s.count) / static_cast<double>(s.gt_count);
  }
  return m;
}

}  // namespace

void DepthMetricsOptions::Validate() const {
  Require(std::isfinite(min_depth) && min_depth >= 0, "min_depth must be non-negative, got ",
          min_depth);
  Require(std::isfinite(max_depth) && max_depth >= 0,
          "max_depth must be non-negative (0 = no upper bound), got ", max_depth);
  Require(max_depth == 0 || max_depth > min_depth, "max_depth (", max_depth,
          ") must exceed min_depth (", min_depth, ") or be 0");
}

namespace detail {

AbsErrorHistogram::AbsErrorHistogram()
    : bins_(
          static_cast<size_t>(std::ceil(std::log(kHistMax / kHistMin) / std::log(kHistRatio))) + 2,
          0) {}

void AbsErrorHistogram::Add(double abs_error) {
  size_t bin = 0;
  if (abs_error >= kHistMin) {
    const double k = std::floor(std::log(abs_error / kHistMin) / std::log(kHistRatio));
    bin = 1 + static_cast<size_t>(std::min(k, static_cast<double>(bins_.size() - 2)));
  }
  ++bins_[bin];
  ++count_;
}

double AbsErrorHistogram::Median() const {
  if (count_ == 0) return 0.0;
  // The value at a rank: the geometric centre of its bin (0 for bin 0).
  auto at_rank = [&](int64_t rank) {
    int64_t seen = 0;
    for (size_t b = 0; b < bins_.size(); ++b) {
      seen += bins_[b];
      if (seen > rank) return b == 0 ? 0.0 : kHistMin * std::pow(kHistRatio, b - 0.5);
    }
    return kHistMax;
  };
  return 0.5 * (at_rank((count_ - 1) / 2) + at_rank(count_ / 2));
}

}  // namespace detail

DepthMetrics ComputeDepthMetrics(const DepthImage& gt, const DepthImage& est,
                                 const DepthMetricsOptions& options) {
  options.Validate();
  std::vector<double> errors;
  DepthMetrics m = FromSums(Accumulate(gt, est, options, &errors));
  m.median_abs_error = MedianOf(errors);
  return m;
}

DepthMetricsAccumulator::DepthMetricsAccumulator(const DepthMetricsOptions& options)
    : options_(options) {
  options_.Validate();
}

const DepthMetrics& DepthMetricsAccumulator::Add(const DepthImage& gt, const DepthImage& est) {
  std::vector<double> errors;
  const detail::DepthSums s = Accumulate(gt, est, options_, &errors);
  for (double e : errors) histogram_.Add(e);
  total_.gt_count += s.gt_count;
  total_.count += s.count;
  total_.delta_105 += s.delta_105;
  total_.delta_125 += s.delta_125;
  total_.sq += s.sq;
  total_.abs += s.abs;
  total_.rel += s.rel;
  frames_.push_back(FromSums(s));
  frames_.back().median_abs_error = MedianOf(errors);
  return frames_.back();
}

DepthSummary DepthMetricsAccumulator::Summary() const {
  DepthSummary out;
  out.frames = static_cast<int>(frames_.size());
  out.pooled = FromSums(total_);
  out.pooled.median_abs_error =
      frames_.size() == 1 ? frames_.front().median_abs_error : histogram_.Median();
  DepthMetrics& fm = out.frame_mean;
  fm.gt_count = total_.gt_count;
  fm.count = total_.count;
  for (const DepthMetrics& f : frames_) {
    if (f.gt_count > 0) {
      ++out.frames_with_gt;
      fm.valid_fraction += f.valid_fraction;
    }
    if (f.count > 0) {
      ++out.frames_with_overlap;
      fm.rmse += f.rmse;
      fm.mae += f.mae;
      fm.absrel += f.absrel;
      fm.delta_105 += f.delta_105;
      fm.delta_125 += f.delta_125;
      fm.median_abs_error += f.median_abs_error;
    }
  }
  if (out.frames_with_gt > 0) fm.valid_fraction /= out.frames_with_gt;
  if (out.frames_with_overlap > 0) {
    const double n = out.frames_with_overlap;
    fm.rmse /= n;
    fm.mae /= n;
    fm.absrel /= n;
    fm.delta_105 /= n;
    fm.delta_125 /= n;
    fm.median_abs_error /= n;
  }
  return out;
}

}  // namespace nsl::eval
