#pragma once
// Trajectory evaluation: timestamp association, absolute trajectory error (ATE), relative pose
// error (RPE) and the gap to a reference trajectory.
//
// The conventions follow the TUM RGB-D benchmark tools (associate.py, evaluate_ate.py,
// evaluate_rpe.py) so that numbers are comparable with published results:
// - Trajectories hold world_from_cam. "gt" poses live in the ground-truth world, "est" poses in the
//   estimate's world; an alignment gt_from_est maps the second onto the first.
// - Trajectories need not be sorted (they are treated as sets of stamped poses), but timestamps
//   must be finite and unique and poses finite; anything else throws nsl::Error.
// - Time offsets follow TUM's --offset: `offset` is added to the estimate's timestamps.

#include <string>
#include <vector>

#include "nslslam/core/enum_names.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/trajectory.h"

namespace nsl::eval {

// ---------------------------------------------------------------------------------------------
// Timestamp association

// One associated pair: indices into the two stamp lists (or trajectories) as given.
struct TimestampMatch {
  int a = -1;
  int b = -1;
};

// Greedy association as TUM's associate.py: every pair (i, j) with
// |a[i] - (b[j] + offset)| < max_dt is a candidate; candidates are visited by increasing difference
// (ties: smaller a stamp, then smaller b stamp, then smaller index i, then j) and accepted when
// neither i nor j is used yet. The result is sorted by a stamp (then b stamp, then indices).
// Inputs may be unsorted and may repeat stamps (each index is used at most once). Runs in
// O((n + m) log m + K log K) for K candidates. Throws nsl::Error for non-finite stamps, a
// non-positive or non-finite max_dt, or a non-finite offset.
std::vector<TimestampMatch> AssociateTimestamps(const std::vector<double>& a_stamps,
                                                const std::vector<double>& b_stamps, double max_dt,
                                                double offset = 0.0);

// ---------------------------------------------------------------------------------------------
// Summary statistics (as numpy: population std, median = mean of the two middle values for an
// even count). All zero for an empty input (count tells).
struct ErrorStats {
  int count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0;
};
ErrorStats ComputeErrorStats(const std::vector<double>& values);

// ---------------------------------------------------------------------------------------------
// Point-set alignment (Horn / Umeyama). Finds gt_from_est and scale minimising
// sum |gt[i] - gt_from_est * (scale * est[i])|^2; scale is fixed to 1 unless with_scale. This is
// TUM evaluate_ate.py's align() (with_scale = false) and Umeyama (1991) with scale. If the
// estimated points all coincide the rotation is undetermined: the result is then the identity
// rotation, scale 1 and the translation between the centroids. Throws nsl::Error for different
// sizes, an empty input or non-finite points.
struct PositionAlignment {
  SE3 gt_from_est;
  double scale = 1.0;
};
PositionAlignment AlignPositions(const std::vector<Vec3>& gt, const std::vector<Vec3>& est,
                                 bool with_scale);

// ---------------------------------------------------------------------------------------------
// Absolute trajectory error

// How the estimate is brought into the ground truth's frame before measuring.
enum class Alignment {
  kFirstFrame,  // the first associated pose (the paper's first-frame-aligned ATE)
  kSe3,         // rigid Horn / Umeyama on positions
  kSim3,        // Umeyama with scale
};

}  // namespace nsl::eval

template <>
struct nsl::EnumNames<nsl::eval::Alignment> {
  static constexpr std::pair<eval::Alignment, const char*> kNames[] = {
      {eval::Alignment::kFirstFrame, "first-frame"},
      {eval::Alignment::kSe3, "se3"},
      {eval::Alignment::kSim3, "sim3"}};
};

namespace nsl::eval {

struct AteOptions {
  double max_dt = 0.02;
  Alignment align = Alignment::kSe3;
  double offset = 0.0;

  // Throws nsl::Error naming the field, e.g. "max_dt must be positive".
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("max_dt", max_dt, "largest timestamp difference (s) for associating gt and estimate poses");
    v("align", align,
      "alignment before measuring: the first associated pose, rigid Horn/Umeyama on positions, "
      "or Umeyama with scale");
    v("offset", offset, "time offset (s) added to the estimate's timestamps");
  }
};

struct AteResult {
  int pairs = 0;
  Alignment align = Alignment::kSe3;
  // Statistics of `errors` (metres).
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0;
  // aligned(p_est) = gt_from_est * (scale * p_est); scale is 1 unless align is kSim3.
  double scale = 1.0;
  SE3 gt_from_est;
  // Associated pairs (a = gt index, b = est index, into the trajectories as given), by gt time.
  std::vector<TimestampMatch> matches;
  // |p_gt - aligned(p_est)| per associated pair, in the order of `matches`.
  std::vector<double> errors;
};

// Associates gt and est by timestamp (AssociateTimestamps(gt stamps, est stamps, max_dt, offset)),
// aligns as options.align says and measures translational errors.
// - first-frame: gt_from_est = gt_pose * est_pose^-1 of the first associated pair (the paper's
//   protocol; uses the full pose, not just positions).
// - se3 / sim3: AlignPositions over all associated positions.
// Throws nsl::Error for invalid options or trajectories, or fewer than 2 associated pairs (the
// message says how many).
AteResult ComputeAte(const Trajectory& gt, const Trajectory& est, const AteOptions& options);

// ---------------------------------------------------------------------------------------------
// Relative pose error, as TUM evaluate_rpe.py --fixed_delta (without random subsampling: all pairs
// are used).
//
// With the estimate sorted by time and index_est = its timestamps (unit s), frame numbers 0..n-1
// (unit f) or the distance travelled so far (unit m), every estimate i is paired with
// j = TumFindClosestIndex(index_est, index_est[i] + delta); the pair is dropped when j is the last
// index. Each estimate stamp (plus offset) gets the closest gt stamp; the pair is dropped when
// either gap exceeds max_dt (0 = twice the median gt sampling interval, as TUM). The error is
// E = (est_j^-1 est_i)^-1 (gt_j^-1 gt_i); its translation norm and rotation angle
// arccos(clamp((trace(R) - 1) / 2, -1, 1)) are the pair's errors.

// What the RPE's pair distance delta counts.
enum class DeltaUnit {
  kSeconds,  // time between the two poses
  kFrames,   // estimate rows between them
  kMetres,   // distance travelled along the estimate between them
};

}  // namespace nsl::eval

template <>
struct nsl::EnumNames<nsl::eval::DeltaUnit> {
  static constexpr std::pair<eval::DeltaUnit, const char*> kNames[] = {
      {eval::DeltaUnit::kSeconds, "s"},
      {eval::DeltaUnit::kFrames, "f"},
      {eval::DeltaUnit::kMetres, "m"}};
};

namespace nsl::eval {

struct RpeOptions {
  double delta = 1.0;
  DeltaUnit delta_unit = DeltaUnit::kSeconds;
  // 0 (twice the median gt interval) is what TUM's RPE tool uses.
  double max_dt = 0.0;
  double offset = 0.0;

  // Throws nsl::Error naming the field, e.g. "delta must be positive".
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("delta", delta, "distance between the two poses of a pair, in delta_unit");
    v("delta_unit", delta_unit, "unit of delta: seconds, frames or metres travelled");
    v("max_dt", max_dt,
      "largest gap (s) between an estimate stamp and its closest gt stamp; 0 = twice the median "
      "gt interval");
    v("offset", offset, "time offset (s) added to the estimate's timestamps");
  }
};

struct RpePair {
  double est_stamp_0 = 0, est_stamp_1 = 0;  // estimate stamps of poses i and j
  double gt_stamp_0 = 0, gt_stamp_1 = 0;    // the closest gt stamps
  double trans = 0;                         // metres
  double rot_deg = 0;                       // degrees
};

struct RpeResult {
  int pairs = 0;
  double trans_rmse = 0, trans_mean = 0, trans_median = 0, trans_std = 0, trans_min = 0,
         trans_max = 0;
  double rot_rmse_deg = 0, rot_mean_deg = 0, rot_median_deg = 0, rot_std_deg = 0, rot_min_deg = 0,
         rot_max_deg = 0;
  std::vector<RpePair> pair_errors;  // in order of estimate index i
};

// Throws nsl::Error for invalid options or trajectories, a gt or estimate with fewer than 2 poses,
// or fewer than 2 evaluated pairs (the message says how many).
RpeResult ComputeRpe(const Trajectory& gt, const Trajectory& est, const RpeOptions& options);

// TUM evaluate_rpe.py's find_closest_index, replicated exactly: a binary search over the sorted
// list that returns the visited midpoint closest to t (the first one visited among equally close
// ones; the first visited exact match returns immediately). The list should be non-decreasing;
// throws nsl::Error when it is empty.
int TumFindClosestIndex(const std::vector<double>& sorted, double t);

// ---------------------------------------------------------------------------------------------
// Gap to a reference trajectory (real sequences without ground truth, e.g. a T265 track): the
// mean translation gap between associated poses after first-frame alignment. A sequence counts as
// failed when the mean gap exceeds failure_gap_m (the paper: 0.3 m).

struct ReferenceGapOptions {
  double max_dt = 0.02;
  double failure_gap_m = 0.3;
  double offset = 0.0;

  // Throws nsl::Error naming the field, e.g. "failure_gap_m must be positive".
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("max_dt", max_dt, "largest timestamp difference (s) for associating reference and estimate");
    v("failure_gap_m", failure_gap_m,
      "a sequence failed when its mean gap to the reference exceeds this (m)");
    v("offset", offset, "time offset (s) added to the estimate's timestamps");
  }
};

struct ReferenceGapResult {
  int pairs = 0;
  double mean_gap = 0, median_gap = 0, max_gap = 0;  // metres
  double failure_gap_m = 0;
  bool failed = false;  // mean_gap > failure_gap_m
};

// Throws nsl::Error for invalid options or trajectories, or fewer than 2 associated pairs.
ReferenceGapResult ComputeReferenceGap(const Trajectory& reference, const Trajectory& est,
                                       const ReferenceGapOptions& options);

}  // namespace nsl::eval
