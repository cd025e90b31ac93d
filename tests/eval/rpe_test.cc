#include <gtest/gtest.h>

#include <cstdio>
#include <limits>
#include <random>

#include "nslslam/eval/ate.h"
#include "nslslam/io/trajectory_io.h"
#include "test_util.h"

namespace nsl::eval {
namespace {

using test::ExpectError;

constexpr double kDeg = 180.0 / M_PI;

// ---------------------------------------------------------------------------------------------
// TUM's find_closest_index

TEST(TumFindClosestIndex, HandTraces) {
  const std::vector<double> L = {0, 1, 2, 3, 4};
  EXPECT_EQ(TumFindClosestIndex(L, 2.4), 2);
  EXPECT_EQ(TumFindClosestIndex(L, 2.6), 3);
  EXPECT_EQ(TumFindClosestIndex(L, 3.0), 3);
  EXPECT_EQ(TumFindClosestIndex(L, -5.0), 0);
  EXPECT_EQ(TumFindClosestIndex(L, 100.0), 4);
  // Tie between 2 and 3: middle 2 is visited first (diff 0.5), middle 3 later is not strictly
  // better, so TUM returns 2.
  EXPECT_EQ(TumFindClosestIndex(L, 2.5), 2);
  // Tie between 0 and 1: index 0 is the initial best (0.5); visiting 1 is not strictly better.
  EXPECT_EQ(TumFindClosestIndex(L, 0.5), 0);
  EXPECT_EQ(TumFindClosestIndex({7.0}, 0.0), 0);
  // Repeated values (possible for unit m when the camera stands still).
  EXPECT_EQ(TumFindClosestIndex({0, 1, 1, 1, 2}, 1.0), 2);
  ExpectError([] { TumFindClosestIndex({}, 1.0); }, "empty list");
}

TEST(TumFindClosestIndex, FindsAClosestElementOfStrictlyIncreasingLists) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(0.0, 10.0);
  for (int trial = 0; trial < 500; ++trial) {
    std::vector<double> L(1 + trial % 40);
    for (auto& x : L) x = u(rng);
    std::sort(L.begin(), L.end());
    L.erase(std::unique(L.begin(), L.end()), L.end());
    const double t = u(rng) * 1.2 - 1.0;
    double best = std::numeric_limits<double>::infinity();
    for (double x : L) best = std::min(best, std::abs(x - t));
    const int k = TumFindClosestIndex(L, t);
    ASSERT_GE(k, 0);
    ASSERT_LT(k, static_cast<int>(L.size()));
    EXPECT_EQ(std::abs(L[static_cast<size_t>(k)] - t), best);
  }
}

// ---------------------------------------------------------------------------------------------
// RPE on synthetic data

Trajectory Linear(int n, double v, double w, double hz = 30.0) {
  Trajectory traj;
  for (int k = 0; k < n; ++k) {
    const double t = k / hz;
    traj.push_back({50.0 + t, SE3(so3::Exp(Vec3(0, 0, w * t)), Vec3(v * t, 0, 0))});
  }
  return traj;
}

Trajectory Transformed(const Trajectory& traj, const SE3& X) {
  Trajectory out;
  for (const auto& p : traj) out.push_back({p.timestamp, X * p.world_from_cam});
  return out;
}

TEST(Rpe, TranslationDriftGivesKnownError) {
  const Trajectory gt = Linear(300, 0.5, 0.0);
  const Trajectory est =
      Transformed(Linear(300, 0.6, 0.0), SE3(so3::Exp(Vec3(0.3, 1.0, -0.5)), Vec3(1, 2, 3)));
  const RpeResult r = ComputeRpe(gt, est, RpeOptions{});
  EXPECT_EQ(r.pairs, 300 - 31);  // i + 30 must be before the last index
  ASSERT_EQ(r.pair_errors.size(), static_cast<size_t>(r.pairs));
  for (const auto& p : r.pair_errors) {
    EXPECT_NEAR(p.est_stamp_1 - p.est_stamp_0, 1.0, 1e-9);
    EXPECT_EQ(p.gt_stamp_0, p.est_stamp_0);
    EXPECT_NEAR(p.trans, 0.1, 1e-9);
    EXPECT_NEAR(p.rot_deg, 0.0, 1e-5);
  }
  EXPECT_NEAR(r.trans_rmse, 0.1, 1e-9);
  EXPECT_NEAR(r.trans_mean, 0.1, 1e-9);
  EXPECT_NEAR(r.trans_median, 0.1, 1e-9);
  EXPECT_NEAR(r.trans_max, 0.1, 1e-9);
  EXPECT_NEAR(r.trans_std, 0.0, 1e-9);
  EXPECT_NEAR(r.rot_rmse_deg, 0.0, 1e-5);
}

TEST(Rpe, RotationDriftGivesKnownError) {
  const Trajectory gt = Linear(300, 0.0, 0.2);
  const Trajectory est = Transformed(Linear(300, 0.0, 0.25), SE3::Trans(0, 0, 9));
  const RpeResult r = ComputeRpe(gt, est, RpeOptions{});
  EXPECT_EQ(r.pairs, 269);
  EXPECT_NEAR(r.rot_rmse_deg, 0.05 * kDeg, 1e-6);
  EXPECT_NEAR(r.rot_mean_deg, 0.05 * kDeg, 1e-6);
  EXPECT_NEAR(r.rot_median_deg, 0.05 * kDeg, 1e-6);
  EXPECT_NEAR(r.rot_max_deg, 0.05 * kDeg, 1e-6);
  EXPECT_NEAR(r.rot_min_deg, 0.05 * kDeg, 1e-6);
  EXPECT_NEAR(r.trans_max, 0.0, 1e-9);
}

TEST(Rpe, IdenticalUpToWorldFrameHasZeroError) {
  const Trajectory gt = test::SmoothTrajectory(200);
  const Trajectory est = Transformed(gt, SE3(so3::Exp(Vec3(2, -1, 0.5)), Vec3(-4, 0, 1)));
  const RpeResult r = ComputeRpe(gt, est, RpeOptions{});
  EXPECT_LT(r.trans_max, 1e-9);
  EXPECT_LT(r.rot_max_deg, 1e-5);
}

// An independent reference on random perturbations: 4x4 matrices and a linear closest search
// (equal to TUM's on these strictly increasing, tie-free stamps).
TEST(Rpe, MatchesMatrixReferenceOnPerturbedTrajectory) {
  const Trajectory gt = test::SmoothTrajectory(240);
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  Trajectory est;
  for (const auto& p : gt) {
    Vec6 xi;
    for (int k = 0; k < 6; ++k) xi[k] = (k < 3 ? 0.01 : 0.02) * n(rng);
    est.push_back({p.timestamp + 0.002 * n(rng), SE3::Exp(xi) * p.world_from_cam});
  }
  const RpeResult r = ComputeRpe(gt, est, RpeOptions{});
  auto closest = [](const Trajectory& t, double s) {
    size_t best = 0;
    for (size_t k = 1; k < t.size(); ++k) {
      if (std::abs(t[k].timestamp - s) < std::abs(t[best].timestamp - s)) best = k;
    }
    return best;
  };
  size_t k = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    const size_t j = closest(est, est[i].timestamp + 1.0);
    if (j == est.size() - 1) continue;
    const size_t g0 = closest(gt, est[i].timestamp), g1 = closest(gt, est[j].timestamp);
    const Mat4 Ei = est[i].world_from_cam.Matrix(), Ej = est[j].world_from_cam.Matrix();
    const Mat4 Gi = gt[g0].world_from_cam.Matrix(), Gj = gt[g1].world_from_cam.Matrix();
    const Mat4 E = (Ej.inverse() * Ei).inverse() * (Gj.inverse() * Gi);
    const double trans = E.block<3, 1>(0, 3).norm();
    const double rot =
        std::acos(std::clamp((E.block<3, 3>(0, 0).trace() - 1.0) / 2.0, -1.0, 1.0)) * kDeg;
    ASSERT_LT(k, r.pair_errors.size());
    const RpePair& p = r.pair_errors[k++];
    EXPECT_EQ(p.est_stamp_0, est[i].timestamp);
    EXPECT_EQ(p.est_stamp_1, est[j].timestamp);
    EXPECT_EQ(p.gt_stamp_0, gt[g0].timestamp);
    EXPECT_EQ(p.gt_stamp_1, gt[g1].timestamp);
    EXPECT_NEAR(p.trans, trans, 1e-10);
    EXPECT_NEAR(p.rot_deg, rot, 1e-6);
  }
  EXPECT_EQ(k, r.pair_errors.size());
  EXPECT_GT(r.rot_rmse_deg, 0.5);
}

TEST(Rpe, PairsWithoutNearbyGroundTruthAreSkipped) {
  // gt at 30 Hz without frames 100..149; the estimate is sampled a quarter frame later. With the
  // default limit (2 gt intervals) estimate frames 101..147 have no ground truth near enough, so
  // every pair touching them is dropped: i in [71, 147].
  const Trajectory full = Linear(300, 0.5, 0.1);
  Trajectory gt;
  for (int k = 0; k < 300; ++k) {
    if (k < 100 || k >= 150) gt.push_back(full[static_cast<size_t>(k)]);
  }
  Trajectory est = full;
  for (auto& p : est) p.timestamp += 0.25 / 30.0;
  const RpeResult r = ComputeRpe(gt, est, RpeOptions{});
  EXPECT_EQ(r.pairs, 269 - 77);
  // An explicit limit of 1.5 frames (0.05 s): frames 101..148 fail, i in [71, 148].
  RpeOptions opt;
  opt.max_dt = 0.05;
  EXPECT_EQ(ComputeRpe(gt, est, opt).pairs, 269 - 78);
}

TEST(Rpe, FrameAndMetreUnits) {
  const Trajectory gt = Linear(300, 0.5, 0.0);
  const Trajectory est = Linear(300, 0.6, 0.0);
  RpeOptions opt;
  opt.delta_unit = DeltaUnit::kFrames;
  opt.delta = 10;
  RpeResult r = ComputeRpe(gt, est, opt);
  EXPECT_EQ(r.pairs, 300 - 11);
  EXPECT_NEAR(r.trans_rmse, 0.1 * 10 / 30.0, 1e-9);
  // The estimate moves 0.02 m per frame: 0.3 m is 15 frames.
  opt.delta_unit = DeltaUnit::kMetres;
  opt.delta = 0.3;
  r = ComputeRpe(gt, est, opt);
  EXPECT_EQ(r.pairs, 300 - 16);
  EXPECT_NEAR(r.trans_rmse, 0.1 * 15 / 30.0, 1e-9);
  for (const auto& p : r.pair_errors) EXPECT_NEAR(p.est_stamp_1 - p.est_stamp_0, 0.5, 1e-9);
}

TEST(Rpe, UnsortedInputGivesTheSameResult) {
  const Trajectory gt = test::SmoothTrajectory(150);
  Trajectory est = Transformed(Linear(150, 0.3, 0.2), SE3::Trans(1, 0, 0));
  for (size_t k = 0; k < est.size(); ++k) est[k].timestamp = gt[k].timestamp + 0.001;
  const RpeResult a = ComputeRpe(gt, est, RpeOptions{});
  Trajectory g2 = gt, e2 = est;
  std::mt19937 rng(4);
  std::shuffle(g2.begin(), g2.end(), rng);
  std::shuffle(e2.begin(), e2.end(), rng);
  const RpeResult b = ComputeRpe(g2, e2, RpeOptions{});
  EXPECT_EQ(a.pairs, b.pairs);
  EXPECT_EQ(a.trans_rmse, b.trans_rmse);
  EXPECT_EQ(a.rot_rmse_deg, b.rot_rmse_deg);
}

TEST(Rpe, RejectsBadInput) {
  const Trajectory gt = Linear(100, 0.5, 0.0);
  ExpectError([&] { ComputeRpe({gt[0]}, gt, RpeOptions{}); }, "at least 2 gt poses, got 1");
  ExpectError([&] { ComputeRpe(gt, {gt[0]}, RpeOptions{}); }, "at least 2 estimated poses, got 1");
  // No overlap in time: no pair has ground truth.
  Trajectory late = gt;
  for (auto& p : late) p.timestamp += 1000;
  ExpectError([&] { ComputeRpe(gt, late, RpeOptions{}); }, "got 0");
  // Too short for a 1 s window: 31 frames give no pair.
  ExpectError([&] { ComputeRpe(gt, Linear(31, 0.5, 0), RpeOptions{}); }, "got 0");
  RpeOptions opt;
  opt.delta = 0;
  ExpectError([&] { ComputeRpe(gt, gt, opt); }, "delta must be positive");
  opt = RpeOptions{};
  EXPECT_FALSE(ParseName<DeltaUnit>("rad").has_value());  // an enum: the config edge refuses it
  opt = RpeOptions{};
  opt.max_dt = -1;
  ExpectError([&] { ComputeRpe(gt, gt, opt); }, "max_dt must be non-negative");
  Trajectory bad = gt;
  bad[7].world_from_cam = SE3(Quat::Identity(), Vec3(INFINITY, 0, 0));
  ExpectError([&] { ComputeRpe(gt, bad, RpeOptions{}); }, "est trajectory: pose 7");
}

TEST(Rpe, ReproducesTumEvaluateRpeOnFreiburg1Xyz) {
  const std::string gt_path = test::SharedTrajectory("freiburg1_xyz-groundtruth.txt");
  const std::string est_path = test::SharedTrajectory("freiburg1_xyz-rgbdslam.txt");
  if (!test::FileExists(gt_path) || !test::FileExists(est_path)) {
    GTEST_SKIP() << "reference data not found at " << gt_path;
  }
  const Trajectory gt = io::ReadTumTrajectory(gt_path);
  const Trajectory est = io::ReadTumTrajectory(est_path);
  const RpeResult r = ComputeRpe(gt, est, RpeOptions{});
  EXPECT_NEAR(r.rot_rmse_deg, 0.93448, 1e-4);
  std::printf(
      "fr1_xyz RPE 1 s: pairs %d trans rmse %.7f mean %.7f median %.7f max %.7f; rot rmse %.6f "
      "mean %.6f median %.6f max %.6f deg\n",
      r.pairs, r.trans_rmse, r.trans_mean, r.trans_median, r.trans_max, r.rot_rmse_deg,
      r.rot_mean_deg, r.rot_median_deg, r.rot_max_deg);
}

// ---------------------------------------------------------------------------------------------
// Reference gap

TEST(ReferenceGap, ExactEstimateDoesNotFail) {
  const Trajectory ref = test::SmoothTrajectory(300);
  const Trajectory est = Transformed(ref, SE3(so3::Exp(Vec3(0.5, 0.1, 3.0)), Vec3(3, 2, 1)));
  const ReferenceGapResult r = ComputeReferenceGap(ref, est, ReferenceGapOptions{});
  EXPECT_EQ(r.pairs, 300);
  EXPECT_LT(r.mean_gap, 1e-12);
  EXPECT_FALSE(r.failed);
  EXPECT_EQ(r.failure_gap_m, 0.3);
}

TEST(ReferenceGap, DriftDecidesFailure) {
  const Trajectory ref = test::SmoothTrajectory(300);
  const SE3 X(so3::Exp(Vec3(0, 0, 1)), Vec3(1, 1, 1));
  auto drifted = [&](double rate) {
    Trajectory est;
    for (size_t i = 0; i < ref.size(); ++i) {
      const SE3& p = ref[i].world_from_cam;
      est.push_back(
          {ref[i].timestamp,
           X * SE3(p.Rotation(), p.Translation() + Vec3(rate * static_cast<double>(i), 0, 0))});
    }
    return est;
  };
  // Mean gap = rate * mean(i) = rate * 149.5.
  ReferenceGapResult r = ComputeReferenceGap(ref, drifted(0.002), ReferenceGapOptions{});
  EXPECT_NEAR(r.mean_gap, 0.299, 1e-12);
  EXPECT_NEAR(r.median_gap, 0.299, 1e-12);
  EXPECT_NEAR(r.max_gap, 0.598, 1e-12);
  EXPECT_FALSE(r.failed);
  r = ComputeReferenceGap(ref, drifted(0.0021), ReferenceGapOptions{});
  EXPECT_NEAR(r.mean_gap, 0.0021 * 149.5, 1e-12);
  EXPECT_TRUE(r.failed);
  ReferenceGapOptions lenient;
  lenient.failure_gap_m = 0.5;
  EXPECT_FALSE(ComputeReferenceGap(ref, drifted(0.0021), lenient).failed);
}

TEST(ReferenceGap, RejectsBadInput) {
  const Trajectory ref = test::SmoothTrajectory(20);
  ExpectError([&] { ComputeReferenceGap(ref, {}, ReferenceGapOptions{}); },
              "reference gap needs at least 2 associated pose pairs, got 0");
  ReferenceGapOptions opt;
  opt.failure_gap_m = 0;
  ExpectError([&] { ComputeReferenceGap(ref, ref, opt); }, "failure_gap_m must be positive");
  opt = ReferenceGapOptions{};
  opt.max_dt = -0.1;
  ExpectError([&] { ComputeReferenceGap(ref, ref, opt); }, "max_dt must be positive");
  Trajectory bad = ref;
  bad[2].timestamp = NAN;
  ExpectError([&] { ComputeReferenceGap(bad, ref, ReferenceGapOptions{}); },
              "reference trajectory: timestamp of pose 2");
}

}  // namespace
}  // namespace nsl::eval
