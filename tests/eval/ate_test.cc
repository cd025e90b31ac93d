#include "nslslam/eval/ate.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <tuple>

#include "nslslam/io/trajectory_io.h"
#include "test_util.h"

namespace nsl::eval {
namespace {

using test::ExpectError;

// ---------------------------------------------------------------------------------------------
// Association

// The naive algorithm of TUM's associate.py over all n*m pairs, with the documented tie order.
std::vector<TimestampMatch> NaiveAssociate(const std::vector<double>& a,
                                           const std::vector<double>& b, double max_dt,
                                           double offset) {
  std::vector<std::tuple<double, double, double, int, int>> cand;
  for (size_t i = 0; i < a.size(); ++i) {
    for (size_t j = 0; j < b.size(); ++j) {
      const double d = std::abs(a[i] - (b[j] + offset));
      if (d < max_dt) cand.emplace_back(d, a[i], b[j], static_cast<int>(i), static_cast<int>(j));
    }
  }
  std::sort(cand.begin(), cand.end());
  std::set<int> used_a, used_b;
  std::vector<std::tuple<double, double, int, int>> kept;
  for (const auto& [d, sa, sb, i, j] : cand) {
    if (used_a.count(i) || used_b.count(j)) continue;
    used_a.insert(i);
    used_b.insert(j);
    kept.emplace_back(sa, sb, i, j);
  }
  std::sort(kept.begin(), kept.end());
  std::vector<TimestampMatch> out;
  for (const auto& k : kept) out.push_back({std::get<2>(k), std::get<3>(k)});
  return out;
}

void ExpectSameMatches(const std::vector<TimestampMatch>& x, const std::vector<TimestampMatch>& y,
                       const std::string& what) {
  ASSERT_EQ(x.size(), y.size()) << what;
  for (size_t k = 0; k < x.size(); ++k) {
    EXPECT_EQ(x[k].a, y[k].a) << what << " at " << k;
    EXPECT_EQ(x[k].b, y[k].b) << what << " at " << k;
  }
}

TEST(Associate, HandExample) {
  const std::vector<double> a = {0.0, 1.0, 2.0};
  const std::vector<double> b = {0.005, 0.9, 1.01, 5.0};
  const auto m = AssociateTimestamps(a, b, 0.02);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0].a, 0);
  EXPECT_EQ(m[0].b, 0);
  EXPECT_EQ(m[1].a, 1);
  EXPECT_EQ(m[1].b, 2);
}

TEST(Associate, GreedyTakesTheCloserPairFirst) {
  // b = 0.01 is 0.01 from a[0] and 0.005 from a[1]: it goes to a[1]; a[0] stays unmatched.
  const auto m = AssociateTimestamps({0.0, 0.015}, {0.01}, 0.02);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].a, 1);
  EXPECT_EQ(m[0].b, 0);
  // Chains: a0-b0 (0.004) is taken first, so a1 pairs with b1 even though b0 is closer to it.
  const auto c = AssociateTimestamps({0.0, 0.010}, {0.004, 0.0185}, 0.02);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0].a, 0);
  EXPECT_EQ(c[0].b, 0);
  EXPECT_EQ(c[1].a, 1);
  EXPECT_EQ(c[1].b, 1);
}

TEST(Associate, DifferenceMustBeStrictlyBelowMaxDt) {
  EXPECT_TRUE(AssociateTimestamps({1.0}, {1.5}, 0.5).empty());
  EXPECT_EQ(AssociateTimestamps({1.0}, {1.25}, 0.5).size(), 1u);
}

TEST(Associate, OffsetIsAddedToSecondList) {
  const auto m = AssociateTimestamps({10.0, 11.0}, {0.0, 1.0}, 0.02, 10.0);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0].a, 0);
  EXPECT_EQ(m[0].b, 0);
  EXPECT_TRUE(AssociateTimestamps({10.0, 11.0}, {0.0, 1.0}, 0.02).empty());
}

TEST(Associate, EmptyAndNoOverlap) {
  EXPECT_TRUE(AssociateTimestamps({}, {1.0}, 0.02).empty());
  EXPECT_TRUE(AssociateTimestamps({1.0}, {}, 0.02).empty());
  EXPECT_TRUE(AssociateTimestamps({1.0, 2.0}, {5.0, 6.0}, 0.02).empty());
}

TEST(Associate, UnsortedInputGivesIndicesAsGivenSortedByA) {
  const std::vector<double> a = {3.0, 1.0, 2.0};
  const std::vector<double> b = {2.001, 0.999, 3.002};
  const auto m = AssociateTimestamps(a, b, 0.02);
  ASSERT_EQ(m.size(), 3u);
  EXPECT_EQ(m[0].a, 1);  // a = 1.0
  EXPECT_EQ(m[0].b, 1);
  EXPECT_EQ(m[1].a, 2);  // a = 2.0
  EXPECT_EQ(m[1].b, 0);
  EXPECT_EQ(m[2].a, 0);  // a = 3.0
  EXPECT_EQ(m[2].b, 2);
}

TEST(Associate, RejectsBadInput) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ExpectError([&] { AssociateTimestamps({1.0, nan}, {1.0}, 0.02); }, "first stamp 1 is not finite");
  ExpectError([&] { AssociateTimestamps({1.0}, {INFINITY}, 0.02); },
              "second stamp 0 is not finite");
  ExpectError([&] { AssociateTimestamps({1.0}, {1.0}, 0.0); }, "max_dt must be positive");
  ExpectError([&] { AssociateTimestamps({1.0}, {1.0}, -1.0); }, "max_dt must be positive");
  ExpectError([&] { AssociateTimestamps({1.0}, {1.0}, nan); }, "max_dt must be positive");
  ExpectError([&] { AssociateTimestamps({1.0}, {1.0}, 0.02, nan); }, "offset must be finite");
}

TEST(Associate, MatchesNaiveAlgorithmOnRandomInputs) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int total_matches = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = static_cast<int>(u(rng) * 80);
    const int m = static_cast<int>(u(rng) * 80);
    const int kind = trial % 4;
    std::vector<double> a, b;
    for (int i = 0; i < n; ++i) {
      if (kind == 0) a.push_back(1000.0 + i / 30.0 + 0.004 * u(rng));  // camera-like
      if (kind == 1) a.push_back(std::round(u(rng) * 300) * 0.01);     // quantised: ties
      if (kind == 2) a.push_back(u(rng) * 3.0);                        // uniform
      if (kind == 3) a.push_back(std::round(u(rng) * 40) * 0.005);     // duplicates
    }
    for (int j = 0; j < m; ++j) {
      if (kind == 0) b.push_back(1000.0 + j / 100.0 + 0.002 * u(rng));
      if (kind == 1) b.push_back(std::round(u(rng) * 300) * 0.01);
      if (kind == 2) b.push_back(u(rng) * 3.0);
      if (kind == 3) b.push_back(std::round(u(rng) * 40) * 0.005);
    }
    std::shuffle(a.begin(), a.end(), rng);
    std::shuffle(b.begin(), b.end(), rng);
    const double max_dt = std::vector<double>{0.005, 0.02, 0.1, 0.5}[trial % 7 % 4];
    const double offset = (trial % 3 == 0) ? 0.0 : (u(rng) - 0.5) * 0.05;
    const auto fast = AssociateTimestamps(a, b, max_dt, offset);
    const auto naive = NaiveAssociate(a, b, max_dt, offset);
    ExpectSameMatches(fast, naive, "trial " + std::to_string(trial));
    total_matches += static_cast<int>(fast.size());
  }
  EXPECT_GT(total_matches, 1000);  // the comparison is not vacuous
}

// ---------------------------------------------------------------------------------------------
// Statistics and alignment

TEST(ErrorStats, NumpyConventions) {
  const ErrorStats s = ComputeErrorStats({4.0, 1.0, 3.0, 2.0});
  EXPECT_EQ(s.count, 4);
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);           // mean of the two middle values
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));  // population std
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(30.0 / 4));
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 4.0);
  EXPECT_DOUBLE_EQ(ComputeErrorStats({3.0, 1.0, 2.0}).median, 2.0);
  EXPECT_DOUBLE_EQ(ComputeErrorStats({5.0}).std, 0.0);
  const ErrorStats e = ComputeErrorStats({});
  EXPECT_EQ(e.count, 0);
  EXPECT_EQ(e.rmse, 0.0);
  EXPECT_EQ(e.median, 0.0);
}

TEST(AlignPositions, RecoversRigidAndSimilarityTransforms) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Vec3> est;
  for (int i = 0; i < 50; ++i) est.emplace_back(n(rng), n(rng), 0.5 * n(rng));
  const SE3 T(so3::Exp(Vec3(0.3, -1.2, 2.0)), Vec3(1, -2, 3));
  for (double scale : {1.0, 0.37, 2.5}) {
    std::vector<Vec3> gt;
    for (const auto& p : est) gt.push_back(T * (scale * p));
    const PositionAlignment sim = AlignPositions(gt, est, true);
    EXPECT_NEAR(sim.scale, scale, 1e-12);
    EXPECT_LT(test::RotationDistanceRad(sim.gt_from_est, T), 1e-12);
    EXPECT_LT((sim.gt_from_est.Translation() - T.Translation()).norm(), 1e-12);
    const PositionAlignment rigid = AlignPositions(gt, est, false);
    EXPECT_EQ(rigid.scale, 1.0);
    if (scale == 1.0) {
      EXPECT_LT(test::RotationDistanceRad(rigid.gt_from_est, T), 1e-12);
    }
  }
}

TEST(AlignPositions, ReflectionIsNeverReturned) {
  // A mirrored point set: the best proper rotation, not the reflection.
  std::vector<Vec3> est = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}, {2, 0.5, -1}};
  std::vector<Vec3> gt;
  for (const auto& p : est) gt.emplace_back(-p.x(), p.y(), p.z());
  const PositionAlignment a = AlignPositions(gt, est, false);
  EXPECT_NEAR(a.gt_from_est.Rotation().determinant(), 1.0, 1e-12);
}

TEST(AlignPositions, DegenerateAndBadInput) {
  // All estimated points coincide: identity rotation, centroid translation.
  const PositionAlignment a = AlignPositions({{1, 0, 0}, {3, 0, 0}}, {{5, 5, 5}, {5, 5, 5}}, true);
  EXPECT_EQ(a.scale, 1.0);
  EXPECT_LT((a.gt_from_est.Translation() - Vec3(-3, -5, -5)).norm(), 1e-12);
  ExpectError([] { AlignPositions({{0, 0, 0}}, {}, false); }, "1 gt points but 0 estimated");
  ExpectError([] { AlignPositions({}, {}, false); }, "no points");
  ExpectError([] { AlignPositions({{0, 0, NAN}}, {{0, 0, 0}}, false); }, "point pair 0");
}

// ---------------------------------------------------------------------------------------------
// ATE on synthetic data with known ground truth

// Noise that the optimal alignment cannot absorb: zero mean and uncorrelated with the centred
// positions (projected off span{1, x, y, z}). Then Umeyama recovers the true transform exactly
// and the residuals are exactly the noise.
std::vector<Vec3> OrthogonalNoise(const std::vector<Vec3>& pos, double sigma, uint32_t seed) {
  const int n = static_cast<int>(pos.size());
  Eigen::MatrixXd A(n, 4);
  Eigen::MatrixXd N(n, 3);
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, sigma);
  for (int i = 0; i < n; ++i) {
    A.row(i) << 1.0, pos[static_cast<size_t>(i)].transpose();
    N.row(i) << g(rng), g(rng), g(rng);
  }
  const Eigen::MatrixXd P = N - A * (A.transpose() * A).ldlt().solve(A.transpose() * N);
  std::vector<Vec3> out;
  for (int i = 0; i < n; ++i) out.emplace_back(P.row(i).transpose());
  return out;
}

struct SyntheticPair {
  Trajectory gt, est;
  std::vector<Vec3> noise;
};

// gt = T * (scale * est) + noise, with est stamps jittered by up to 5 ms.
SyntheticPair MakeAlignedPair(const SE3& gt_from_est, double scale, double sigma) {
  SyntheticPair s;
  s.est = test::SmoothTrajectory(300);
  std::vector<Vec3> pos;
  for (const auto& p : s.est) pos.push_back(p.world_from_cam.Translation());
  s.noise = OrthogonalNoise(pos, sigma, 11);
  for (size_t i = 0; i < s.est.size(); ++i) {
    const SE3& e = s.est[i].world_from_cam;
    const Vec3 p = gt_from_est * (scale * e.Translation()) + s.noise[i];
    s.gt.push_back({s.est[i].timestamp, SE3(gt_from_est.Rotation() * e.Rotation(), p)});
    s.est[i].timestamp += 0.005 * std::sin(7.0 * static_cast<double>(i));
  }
  return s;
}

TEST(Ate, Se3AlignmentRecoversTransformAndNoise) {
  const SE3 T(so3::Exp(Vec3(0.4, -0.2, 1.9)), Vec3(2.0, -1.0, 0.5));
  const SyntheticPair s = MakeAlignedPair(T, 1.0, 0.01);
  AteOptions opt;
  opt.align = Alignment::kSe3;
  const AteResult r = ComputeAte(s.gt, s.est, opt);
  EXPECT_EQ(r.pairs, 300);
  EXPECT_EQ(r.align, Alignment::kSe3);
  EXPECT_EQ(r.scale, 1.0);
  EXPECT_LT(test::RotationDistanceRad(r.gt_from_est, T), 1e-10);
  EXPECT_LT((r.gt_from_est.Translation() - T.Translation()).norm(), 1e-10);
  ASSERT_EQ(r.errors.size(), 300u);
  std::vector<double> expected;
  for (size_t k = 0; k < r.matches.size(); ++k) {
    EXPECT_EQ(r.matches[k].a, static_cast<int>(k));
    EXPECT_EQ(r.matches[k].b, static_cast<int>(k));
    EXPECT_NEAR(r.errors[k], s.noise[k].norm(), 1e-10);
    expected.push_back(s.noise[k].norm());
  }
  const ErrorStats es = ComputeErrorStats(expected);
  EXPECT_NEAR(r.rmse, es.rmse, 1e-10);
  EXPECT_NEAR(r.mean, es.mean, 1e-10);
  EXPECT_NEAR(r.median, es.median, 1e-10);
  EXPECT_NEAR(r.std, es.std, 1e-10);
  EXPECT_NEAR(r.min, es.min, 1e-10);
  EXPECT_NEAR(r.max, es.max, 1e-10);
  EXPECT_GT(r.rmse, 0.005);  // the noise is really there
}

TEST(Ate, Sim3AlignmentRecoversScale) {
  const SE3 T(so3::Exp(Vec3(-1.0, 0.5, 0.25)), Vec3(0.3, 4.0, -2.0));
  const double scale = 2.7;
  const SyntheticPair s = MakeAlignedPair(T, scale, 0.01);
  AteOptions opt;
  opt.align = Alignment::kSim3;
  const AteResult r = ComputeAte(s.gt, s.est, opt);
  EXPECT_NEAR(r.scale, scale, 1e-10);
  EXPECT_LT(test::RotationDistanceRad(r.gt_from_est, T), 1e-10);
  EXPECT_LT((r.gt_from_est.Translation() - T.Translation()).norm(), 1e-9);
  for (size_t k = 0; k < r.errors.size(); ++k) EXPECT_NEAR(r.errors[k], s.noise[k].norm(), 1e-10);
  // A rigid alignment cannot explain the scale.
  opt.align = Alignment::kSe3;
  const AteResult rigid = ComputeAte(s.gt, s.est, opt);
  EXPECT_EQ(rigid.scale, 1.0);
  EXPECT_GT(rigid.rmse, 10 * r.rmse);
}

TEST(Ate, FirstFrameAlignsTheFirstAssociatedPose) {
  const Trajectory gt = test::SmoothTrajectory(200);
  const SE3 X(so3::Exp(Vec3(0.1, 0.2, -2.5)), Vec3(5, 6, 7));  // est_world_from_gt_world
  Trajectory est;
  std::vector<Vec3> drift;
  for (size_t i = 10; i < gt.size(); ++i) {  // the estimate starts 10 frames late
    const double s = static_cast<double>(i - 10);
    drift.emplace_back(0.001 * s, -0.0005 * s, 0.0002 * s * s / 100);
    const SE3& g = gt[i].world_from_cam;
    est.push_back({gt[i].timestamp, X * SE3(g.Rotation(), g.Translation() + drift.back())});
  }
  AteOptions opt;
  opt.align = Alignment::kFirstFrame;
  const AteResult r = ComputeAte(gt, est, opt);
  EXPECT_EQ(r.pairs, 190);
  EXPECT_EQ(r.matches.front().a, 10);
  EXPECT_EQ(r.matches.front().b, 0);
  EXPECT_LT(test::RotationDistanceRad(r.gt_from_est, X.Inverse()), 1e-12);
  EXPECT_LT((r.gt_from_est.Translation() - X.Inverse().Translation()).norm(), 1e-12);
  for (size_t k = 0; k < r.errors.size(); ++k) EXPECT_NEAR(r.errors[k], drift[k].norm(), 1e-12);
  EXPECT_EQ(r.errors.front(), r.min);
  EXPECT_NEAR(r.max, drift.back().norm(), 1e-12);
  // Without drift the error vanishes.
  Trajectory exact;
  for (const auto& p : gt) exact.push_back({p.timestamp, X * p.world_from_cam});
  EXPECT_LT(ComputeAte(gt, exact, opt).max, 1e-12);
}

TEST(Ate, UnsortedInputGivesTheSameResult) {
  const SyntheticPair s = MakeAlignedPair(SE3::Trans(1, 2, 3), 1.0, 0.02);
  Trajectory gt = s.gt, est = s.est;
  std::mt19937 rng(5);
  std::shuffle(gt.begin(), gt.end(), rng);
  std::shuffle(est.begin(), est.end(), rng);
  for (const Alignment align : {Alignment::kFirstFrame, Alignment::kSe3, Alignment::kSim3}) {
    AteOptions opt;
    opt.align = align;
    const AteResult a = ComputeAte(s.gt, s.est, opt);
    const AteResult b = ComputeAte(gt, est, opt);
    EXPECT_EQ(a.pairs, b.pairs);
    EXPECT_NEAR(a.rmse, b.rmse, 1e-12) << ToName(align);
    EXPECT_NEAR(a.max, b.max, 1e-12) << ToName(align);
    // Matches index the shuffled inputs and still pair the same stamps.
    for (size_t k = 0; k < b.matches.size(); ++k) {
      EXPECT_EQ(gt[static_cast<size_t>(b.matches[k].a)].timestamp,
                s.gt[static_cast<size_t>(a.matches[k].a)].timestamp);
      EXPECT_EQ(est[static_cast<size_t>(b.matches[k].b)].timestamp,
                s.est[static_cast<size_t>(a.matches[k].b)].timestamp);
    }
  }
}

TEST(Ate, MaxDtAndOffsetControlAssociation) {
  // 30 Hz, the estimate stamped 25 ms late: 25 ms from its own gt pose, 8.3 ms from the next.
  Trajectory gt = test::SmoothTrajectory(100);
  Trajectory est = gt;
  for (auto& p : est) p.timestamp += 0.025;
  AteOptions opt;
  opt.max_dt = 0.005;
  ExpectError([&] { ComputeAte(gt, est, opt); }, "got 0");
  // With 20 ms each estimate pairs with the following gt pose (the last one has none).
  opt.max_dt = 0.02;
  AteResult r = ComputeAte(gt, est, opt);
  EXPECT_EQ(r.pairs, 99);
  EXPECT_EQ(r.matches.front().a, 1);
  EXPECT_EQ(r.matches.front().b, 0);
  // The offset undoes the delay.
  opt.max_dt = 0.005;
  opt.offset = -0.025;
  r = ComputeAte(gt, est, opt);
  EXPECT_EQ(r.pairs, 100);
  EXPECT_LT(r.max, 1e-9);
}

TEST(Ate, NeedsTwoPairs) {
  const Trajectory gt = test::SmoothTrajectory(10);
  Trajectory one = {gt[3]};
  ExpectError([&] { ComputeAte(gt, one, AteOptions{}); },
              "at least 2 associated pose pairs, got 1");
  Trajectory two = {gt[3], gt[7]};
  for (const Alignment align : {Alignment::kFirstFrame, Alignment::kSe3, Alignment::kSim3}) {
    AteOptions opt;
    opt.align = align;
    const AteResult r = ComputeAte(gt, two, opt);
    EXPECT_EQ(r.pairs, 2);
    EXPECT_LT(r.max, 1e-9) << ToName(align);
  }
  ExpectError([&] { ComputeAte(gt, {}, AteOptions{}); }, "got 0");
  ExpectError([&] { ComputeAte({}, gt, AteOptions{}); }, "got 0");
}

TEST(Ate, RejectsBadTrajectoriesAndOptions) {
  const Trajectory gt = test::SmoothTrajectory(10);
  Trajectory bad = gt;
  bad[3].timestamp = std::numeric_limits<double>::quiet_NaN();
  ExpectError([&] { ComputeAte(bad, gt, AteOptions{}); }, "gt trajectory: timestamp of pose 3");
  bad = gt;
  bad[4].world_from_cam = SE3(Quat::Identity(), Vec3(0, NAN, 0));
  ExpectError([&] { ComputeAte(gt, bad, AteOptions{}); }, "est trajectory: pose 4");
  bad = gt;
  bad[5].timestamp = bad[2].timestamp;
  ExpectError([&] { ComputeAte(gt, bad, AteOptions{}); }, "est trajectory: repeated timestamp");

  // The alignment is an enum: only its names convert (the config edge names the field).
  EXPECT_FALSE(ParseName<Alignment>("sim2").has_value());
  EXPECT_EQ(ParseName<Alignment>("first-frame"), Alignment::kFirstFrame);
  EXPECT_STREQ(ToName(Alignment::kSim3), "sim3");
  ExpectError([&] { ParseNameOrFail<Alignment>("sim2", "--align"); },
              "--align must be one of first-frame | se3 | sim3, got 'sim2'");
  AteOptions opt;
  opt.max_dt = 0;
  ExpectError([&] { ComputeAte(gt, gt, opt); }, "max_dt must be positive");
  opt = AteOptions{};
  opt.offset = INFINITY;
  ExpectError([&] { opt.Validate(); }, "offset must be finite");
}

struct FieldCollector {
  std::vector<std::string> names;
  template <typename T>
  void operator()(const char* name, T&, const char* help) {
    names.push_back(name);
    EXPECT_GT(std::string(help).size(), 5u) << name;
  }
};

TEST(Options, VisitFieldsListsEveryField) {
  FieldCollector a;
  AteOptions ate;
  ate.VisitFields(a);
  EXPECT_EQ(a.names, (std::vector<std::string>{"max_dt", "align", "offset"}));
  FieldCollector r;
  RpeOptions rpe;
  rpe.VisitFields(r);
  EXPECT_EQ(r.names, (std::vector<std::string>{"delta", "delta_unit", "max_dt", "offset"}));
  FieldCollector g;
  ReferenceGapOptions gap;
  gap.VisitFields(g);
  EXPECT_EQ(g.names, (std::vector<std::string>{"max_dt", "failure_gap_m", "offset"}));
  EXPECT_NO_THROW(ate.Validate());
  EXPECT_NO_THROW(rpe.Validate());
  EXPECT_NO_THROW(gap.Validate());
  EXPECT_EQ(ate.max_dt, 0.02);
  EXPECT_EQ(ate.align, Alignment::kSe3);
  EXPECT_EQ(gap.failure_gap_m, 0.3);
}

// ---------------------------------------------------------------------------------------------
// The TUM reference result on real data (skipped without ../shared/data).

TEST(Ate, ReproducesTumEvaluateAteOnFreiburg1Xyz) {
  const std::string gt_path = test::SharedTrajectory("freiburg1_xyz-groundtruth.txt");
  const std::string est_path = test::SharedTrajectory("freiburg1_xyz-rgbdslam.txt");
  if (!test::FileExists(gt_path) || !test::FileExists(est_path)) {
    GTEST_SKIP() << "reference data not found at " << gt_path;
  }
  const Trajectory gt = io::ReadTumTrajectory(gt_path);
  const Trajectory est = io::ReadTumTrajectory(est_path);
  AteOptions opt;
  opt.align = Alignment::kSe3;
  opt.max_dt = 0.02;
  const AteResult r = ComputeAte(gt, est, opt);
  EXPECT_EQ(r.pairs, 786);
  EXPECT_NEAR(r.rmse, 0.013473, 1e-5);
  EXPECT_NEAR(r.mean, 0.012029, 1e-5);
  EXPECT_NEAR(r.median, 0.011176, 1e-5);
  EXPECT_NEAR(r.max, 0.034727, 1e-5);
  RecordProperty("fr1_xyz_ate_rmse", std::to_string(r.rmse));
  std::printf(
      "fr1_xyz ATE se3: pairs %d rmse %.7f mean %.7f median %.7f std %.7f min %.7f max %.7f\n",
      r.pairs, r.rmse, r.mean, r.median, r.std, r.min, r.max);
  // The other alignments are at least as bad as se3 on positions only where they should be.
  opt.align = Alignment::kSim3;
  const AteResult s = ComputeAte(gt, est, opt);
  EXPECT_LE(s.rmse, r.rmse + 1e-12);
  opt.align = Alignment::kFirstFrame;
  const AteResult f = ComputeAte(gt, est, opt);
  EXPECT_GE(f.rmse, r.rmse);
  std::printf("fr1_xyz ATE sim3 rmse %.7f (scale %.6f), first-frame rmse %.7f\n", s.rmse, s.scale,
              f.rmse);
}

}  // namespace
}  // namespace nsl::eval
