#include "nslslam/eval/ate.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <numeric>
#include <tuple>

#include <Eigen/SVD>

#include "nslslam/core/error.h"
#include "nslslam/core/point_fit.h"

namespace nsl::eval {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Throws unless every stamp and pose is finite and the stamps are unique.
void CheckTrajectory(const Trajectory& traj, const char* name) {
  std::vector<double> stamps;
  stamps.reserve(traj.size());
  for (size_t i = 0; i < traj.size(); ++i) {
    Require(std::isfinite(traj[i].timestamp), name, " trajectory: timestamp of pose ", i,
            " is not finite");
    Require(traj[i].world_from_cam.AllFinite(), name, " trajectory: pose ", i,
            " (t = ", std::setprecision(17), traj[i].timestamp, ") is not finite");
    stamps.push_back(traj[i].timestamp);
  }
  std::sort(stamps.begin(), stamps.end());
  for (size_t i = 1; i < stamps.size(); ++i) {
    Require(stamps[i] != stamps[i - 1], name, " trajectory: repeated timestamp ",
            std::setprecision(17), stamps[i]);
  }
}

std::vector<double> Stamps(const Trajectory& traj) {
  std::vector<double> s;
  s.reserve(traj.size());
  for (const auto& p : traj) s.push_back(p.timestamp);
  return s;
}

Trajectory SortedByTime(const Trajectory& traj) {
  Trajectory sorted = traj;
  std::stable_sort(sorted.begin(), sorted.end(), [](const StampedPose& a, const StampedPose& b) {
    return a.timestamp < b.timestamp;
  });
  return sorted;
}

// numpy-style median of a copy.
double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t n = v.size();
  const size_t mid = n / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (n % 2 == 1) return upper;
  const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

// Shared by ComputeAte and ComputeReferenceGap; `what` and `gt_name` only shape messages.
AteResult AteCore(const Trajectory& gt, const Trajectory& est, double max_dt, Alignment align,
                  double offset, const char* what, const char* gt_name) {
  CheckTrajectory(gt, gt_name);
  CheckTrajectory(est, "est");
  AteResult r;
  r.align = align;
  r.matches = AssociateTimestamps(Stamps(gt), Stamps(est), max_dt, offset);
  r.pairs = static_cast<int>(r.matches.size());
  Require(r.pairs >= 2, what, " needs at least 2 associated pose pairs, got ", r.pairs, " (",
          gt_name, ": ", gt.size(), " poses, est: ", est.size(), " poses, max_dt ", max_dt,
          " s, offset ", offset, " s)");

  std::vector<Vec3> pg, pe;
  pg.reserve(r.matches.size());
  pe.reserve(r.matches.size());
  for (const auto& m : r.matches) {
    pg.push_back(gt[static_cast<size_t>(m.a)].world_from_cam.Translation());
    pe.push_back(est[static_cast<size_t>(m.b)].world_from_cam.Translation());
  }
  if (align == Alignment::kFirstFrame) {
    const auto& m0 = r.matches.front();
    r.gt_from_est = gt[static_cast<size_t>(m0.a)].world_from_cam *
                    est[static_cast<size_t>(m0.b)].world_from_cam.Inverse();
    r.scale = 1.0;
  } else {
    const PositionAlignment al = AlignPositions(pg, pe, align == Alignment::kSim3);
    r.gt_from_est = al.gt_from_est;
    r.scale = al.scale;
  }
  r.errors.reserve(pg.size());
  for (size_t i = 0; i < pg.size(); ++i) {
    r.errors.push_back((pg[i] - r.gt_from_est * (r.scale * pe[i])).norm());
  }
  const ErrorStats s = ComputeErrorStats(r.errors);
  r.rmse = s.rmse;
  r.mean = s.mean;
  r.median = s.median;
  r.std = s.std;
  r.min = s.min;
  r.max = s.max;
  return r;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

std::vector<TimestampMatch> AssociateTimestamps(const std::vector<double>& a_stamps,
                                                const std::vector<double>& b_stamps, double max_dt,
                                                double offset) {
  Require(std::isfinite(max_dt) && max_dt > 0,
          "timestamp association: max_dt must be positive, got ", max_dt);
  Require(std::isfinite(offset), "timestamp association: offset must be finite, got ", offset);
  for (size_t i = 0; i < a_stamps.size(); ++i) {
    Require(std::isfinite(a_stamps[i]), "timestamp association: first stamp ", i, " is not finite");
  }
  for (size_t j = 0; j < b_stamps.size(); ++j) {
    Require(std::isfinite(b_stamps[j]), "timestamp association: second stamp ", j,
            " is not finite");
  }
  const size_t m = b_stamps.size();
  // b sorted by value (then index); b + offset is then non-decreasing along the order, and for a
  // fixed a the computed difference |a - (b + offset)| grows monotonically away from a in both
  // directions (rounding is monotone), so each a's candidates form one contiguous run.
  std::vector<int> order(m);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int x, int y) {
    return b_stamps[static_cast<size_t>(x)] < b_stamps[static_cast<size_t>(y)];
  });
  std::vector<double> shifted(m);
  for (size_t k = 0; k < m; ++k) shifted[k] = b_stamps[static_cast<size_t>(order[k])] + offset;

  struct Candidate {
    double diff;
    int i, j;
  };
  std::vector<Candidate> cand;
  for (size_t i = 0; i < a_stamps.size(); ++i) {
    const double a = a_stamps[i];
    const size_t k0 =
        static_cast<size_t>(std::lower_bound(shifted.begin(), shifted.end(), a) - shifted.begin());
    for (size_t k = k0; k < m; ++k) {
      const int j = order[k];
      const double d = std::abs(a - (b_stamps[static_cast<size_t>(j)] + offset));
      if (!(d < max_dt)) break;
      cand.push_back({d, static_cast<int>(i), j});
    }
    for (size_t k = k0; k-- > 0;) {
      const int j = order[k];
      const double d = std::abs(a - (b_stamps[static_cast<size_t>(j)] + offset));
      if (!(d < max_dt)) break;
      cand.push_back({d, static_cast<int>(i), j});
    }
  }
  auto key = [&](const Candidate& c) {
    return std::make_tuple(c.diff, a_stamps[static_cast<size_t>(c.i)],
                           b_stamps[static_cast<size_t>(c.j)], c.i, c.j);
  };
  std::sort(cand.begin(), cand.end(),
            [&](const Candidate& x, const Candidate& y) { return key(x) < key(y); });

  std::vector<char> used_a(a_stamps.size(), 0), used_b(m, 0);
  std::vector<TimestampMatch> matches;
  for (const auto& c : cand) {
    if (used_a[static_cast<size_t>(c.i)] || used_b[static_cast<size_t>(c.j)]) continue;
    used_a[static_cast<size_t>(c.i)] = 1;
    used_b[static_cast<size_t>(c.j)] = 1;
    matches.push_back({c.i, c.j});
  }
  auto mkey = [&](const TimestampMatch& x) {
    return std::make_tuple(a_stamps[static_cast<size_t>(x.a)], b_stamps[static_cast<size_t>(x.b)],
                           x.a, x.b);
  };
  std::sort(matches.begin(), matches.end(),
            [&](const TimestampMatch& x, const TimestampMatch& y) { return mkey(x) < mkey(y); });
  return matches;
}

// ---------------------------------------------------------------------------------------------

ErrorStats ComputeErrorStats(const std::vector<double>& values) {
  ErrorStats s;
  s.count = static_cast<int>(values.size());
  if (values.empty()) return s;
  const double n = static_cast<double>(values.size());
  double sum = 0, sum_sq = 0;
  s.min = values.front();
  s.max = values.front();
  for (double v : values) {
    sum += v;
    sum_sq += v * v;
    s.min = std::min(s.min, v);
    s.max = std::max(s.max, v);
  }
  s.mean = sum / n;
  s.rmse = std::sqrt(sum_sq / n);
  double var = 0;
  for (double v : values) var += (v - s.mean) * (v - s.mean);
  s.std = std::sqrt(var / n);
  s.median = Median(values);
  return s;
}

// ---------------------------------------------------------------------------------------------

PositionAlignment AlignPositions(const std::vector<Vec3>& gt, const std::vector<Vec3>& est,
                                 bool with_scale) {
  Require(gt.size() == est.size(), "position alignment: ", gt.size(), " gt points but ", est.size(),
          " estimated points");
  Require(!gt.empty(), "position alignment: no points");
  for (size_t i = 0; i < gt.size(); ++i)
    Require(gt[i].allFinite() && est[i].allFinite(), "position alignment: point pair ", i,
            " is not finite");
  const PointSetFit fit = FitPointSets(est, gt, nullptr, with_scale);
  return PositionAlignment{fit.b_from_a, fit.scale};
}

// ---------------------------------------------------------------------------------------------

void AteOptions::Validate() const {
  Require(std::isfinite(max_dt) && max_dt > 0, "max_dt must be positive, got ", max_dt);
  Require(std::isfinite(offset), "offset must be finite, got ", offset);
}

AteResult ComputeAte(const Trajectory& gt, const Trajectory& est, const AteOptions& options) {
  options.Validate();
  return AteCore(gt, est, options.max_dt, options.align, options.offset, "ATE", "gt");
}

// ---------------------------------------------------------------------------------------------

void RpeOptions::Validate() const {
  Require(std::isfinite(delta) && delta > 0, "delta must be positive, got ", delta);
  Require(std::isfinite(max_dt) && max_dt >= 0,
          "max_dt must be non-negative (0 = twice the median gt interval), got ", max_dt);
  Require(std::isfinite(offset), "offset must be finite, got ", offset);
}

int TumFindClosestIndex(const std::vector<double>& sorted, double t) {
  Require(!sorted.empty(), "closest-index search in an empty list");
  size_t beginning = 0;
  size_t end = sorted.size();
  double difference = std::abs(sorted[0] - t);
  size_t best = 0;
  while (beginning < end) {
    const size_t middle = (beginning + end) / 2;
    const double d = std::abs(sorted[middle] - t);
    if (d < difference) {
      difference = d;
      best = middle;
    }
    if (t == sorted[middle]) return static_cast<int>(middle);
    if (sorted[middle] > t) {
      end = middle;
    } else {
      beginning = middle + 1;
    }
  }
  return static_cast<int>(best);
}

RpeResult ComputeRpe(const Trajectory& gt_in, const Trajectory& est_in, const RpeOptions& options) {
  options.Validate();
  CheckTrajectory(gt_in, "gt");
  CheckTrajectory(est_in, "est");
  Require(gt_in.size() >= 2, "RPE needs at least 2 gt poses, got ", gt_in.size());
  Require(est_in.size() >= 2, "RPE needs at least 2 estimated poses, got ", est_in.size());
  const Trajectory gt = SortedByTime(gt_in);
  const Trajectory est = SortedByTime(est_in);
  const std::vector<double> stamps_gt = Stamps(gt);
  const std::vector<double> stamps_est = Stamps(est);
  const size_t n = est.size();

  std::vector<double> index_est;
  if (options.delta_unit == DeltaUnit::kSeconds) {
    index_est = stamps_est;
  } else if (options.delta_unit == DeltaUnit::kFrames) {
    index_est.resize(n);
    for (size_t i = 0; i < n; ++i) index_est[i] = static_cast<double>(i);
  } else {  // metres: distance travelled along the estimate
    index_est.resize(n);
    index_est[0] = 0.0;
    for (size_t i = 1; i < n; ++i) {
      index_est[i] =
          index_est[i - 1] +
          (est[i].world_from_cam.Translation() - est[i - 1].world_from_cam.Translation()).norm();
    }
  }

  std::vector<double> gt_intervals;
  gt_intervals.reserve(stamps_gt.size() - 1);
  for (size_t k = 1; k < stamps_gt.size(); ++k) {
    gt_intervals.push_back(stamps_gt[k] - stamps_gt[k - 1]);
  }
  const double max_gap = options.max_dt > 0 ? options.max_dt : 2.0 * Median(gt_intervals);

  RpeResult r;
  std::vector<double> trans, rot;
  for (size_t i = 0; i < n; ++i) {
    const size_t j =
        static_cast<size_t>(TumFindClosestIndex(index_est, index_est[i] + options.delta));
    if (j == n - 1) continue;
    const double t0 = stamps_est[i] + options.offset;
    const double t1 = stamps_est[j] + options.offset;
    const size_t g0 = static_cast<size_t>(TumFindClosestIndex(stamps_gt, t0));
    const size_t g1 = static_cast<size_t>(TumFindClosestIndex(stamps_gt, t1));
    if (std::abs(stamps_gt[g0] - t0) > max_gap || std::abs(stamps_gt[g1] - t1) > max_gap) continue;

    const SE3& e0 = est[i].world_from_cam;
    const SE3& e1 = est[j].world_from_cam;
    const SE3& q0 = gt[g0].world_from_cam;
    const SE3& q1 = gt[g1].world_from_cam;
    // Relative motions e1^-1 e0 and q1^-1 q0, then the error (e1^-1 e0)^-1 (q1^-1 q0), with
    // rotation matrices as TUM's 4x4 arithmetic.
    const Mat3 Re1t = e1.Rotation().transpose();
    const Mat3 Rq1t = q1.Rotation().transpose();
    const Mat3 Rel_e = Re1t * e0.Rotation();
    const Vec3 tel_e = Re1t * (e0.Translation() - e1.Translation());
    const Mat3 Rel_q = Rq1t * q0.Rotation();
    const Vec3 tel_q = Rq1t * (q0.Translation() - q1.Translation());
    const Mat3 R_err = Rel_e.transpose() * Rel_q;
    const Vec3 t_err = Rel_e.transpose() * (tel_q - tel_e);
    const double c = std::clamp((R_err.trace() - 1.0) / 2.0, -1.0, 1.0);

    RpePair p;
    p.est_stamp_0 = stamps_est[i];
    p.est_stamp_1 = stamps_est[j];
    p.gt_stamp_0 = stamps_gt[g0];
    p.gt_stamp_1 = stamps_gt[g1];
    p.trans = t_err.norm();
    p.rot_deg = std::acos(c) * kRadToDeg;
    trans.push_back(p.trans);
    rot.push_back(std::acos(c));
    r.pair_errors.push_back(p);
  }
  r.pairs = static_cast<int>(r.pair_errors.size());
  Require(r.pairs >= 2, "RPE needs at least 2 pose pairs with ground truth, got ", r.pairs,
          " (gt: ", gt.size(), " poses, est: ", est.size(), " poses, delta ", options.delta, " ",
          ToName(options.delta_unit), ", max gt gap ", max_gap, " s)");
  const ErrorStats st = ComputeErrorStats(trans);
  r.trans_rmse = st.rmse;
  r.trans_mean = st.mean;
  r.trans_median = st.median;
  r.trans_std = st.std;
  r.trans_min = st.min;
  r.trans_max = st.max;
  const ErrorStats sr = ComputeErrorStats(rot);
  r.rot_rmse_deg = sr.rmse * kRadToDeg;
  r.rot_mean_deg = sr.mean * kRadToDeg;
  r.rot_median_deg = sr.median * kRadToDeg;
  r.rot_std_deg = sr.std * kRadToDeg;
  r.rot_min_deg = sr.min * kRadToDeg;
  r.rot_max_deg = sr.max * kRadToDeg;
  return r;
}

// ---------------------------------------------------------------------------------------------

void ReferenceGapOptions::Validate() const {
  Require(std::isfinite(max_dt) && max_dt > 0, "max_dt must be positive, got ", max_dt);
  Require(std::isfinite(failure_gap_m) && failure_gap_m > 0, "failure_gap_m must be positive, got ",
          failure_gap_m);
  Require(std::isfinite(offset), "offset must be finite, got ", offset);
}

ReferenceGapResult ComputeReferenceGap(const Trajectory& reference, const Trajectory& est,
                                       const ReferenceGapOptions& options) {
  options.Validate();
  const AteResult ate = AteCore(reference, est, options.max_dt, Alignment::kFirstFrame,
                                options.offset, "reference gap", "reference");
  ReferenceGapResult r;
  r.pairs = ate.pairs;
  r.mean_gap = ate.mean;
  r.median_gap = ate.median;
  r.max_gap = ate.max;
  r.failure_gap_m = options.failure_gap_m;
  r.failed = r.mean_gap > options.failure_gap_m;
  return r;
}

}  // namespace nsl::eval
