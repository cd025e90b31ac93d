#include "nslslam/eval/recon_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "test_util.h"

namespace nsl::eval {
namespace {

using test::ExpectError;

// ---------------------------------------------------------------------------------------------
// KD-tree against brute force

PointKdTree::Neighbor BruteForce(const std::vector<Vec3>& pts, const Vec3& q) {
  PointKdTree::Neighbor best;
  best.squared_distance = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < pts.size(); ++i) {
    const double d = SquaredDistance(q, pts[i]);
    if (d < best.squared_distance) {  // strict: the smallest index wins ties
      best.squared_distance = d;
      best.index = static_cast<int>(i);
    }
  }
  return best;
}

std::vector<Vec3> RandomCloud(std::mt19937& rng, int n, int kind) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 0.01);
  std::vector<Vec3> pts;
  for (int i = 0; i < n; ++i) {
    switch (kind) {
      case 0:  // uniform in a box
        pts.emplace_back(u(rng), u(rng), 0.1 * u(rng));
        break;
      case 1: {  // tight clusters with exact duplicates
        const double c = std::floor(4 * (u(rng) + 1));
        if (i > 0 && i % 5 == 0) {
          pts.push_back(pts[static_cast<size_t>(i / 2)]);
        } else {
          pts.emplace_back(c + g(rng), -c + g(rng), g(rng));
        }
        break;
      }
      case 2:  // an integer grid: many exactly equal distances
        pts.emplace_back(std::round(5 * u(rng)), std::round(5 * u(rng)), std::round(2 * u(rng)));
        break;
      default:  // a plane in 3-D (degenerate extent on one axis)
        pts.emplace_back(u(rng), 2.0 * u(rng), 0.5);
    }
  }
  return pts;
}

TEST(PointKdTree, AgreesExactlyWithBruteForce) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (int kind = 0; kind < 4; ++kind) {
    for (int n : {1, 2, 7, 8, 9, 100, 3000}) {
      const std::vector<Vec3> pts = RandomCloud(rng, n, kind);
      const PointKdTree tree(pts);
      ASSERT_EQ(tree.size(), static_cast<size_t>(n));
      std::vector<Vec3> queries;
      for (int k = 0; k < 300; ++k) queries.emplace_back(u(rng), u(rng), u(rng));
      for (int k = 0; k < 50; ++k) queries.push_back(pts[static_cast<size_t>(k) % pts.size()]);
      for (int k = 0; k < 50; ++k) {  // grid-like queries: ties between neighbours
        queries.emplace_back(std::round(10 * u(rng)) / 2, std::round(10 * u(rng)) / 2,
                             std::round(4 * u(rng)) / 2);
      }
      queries.emplace_back(100, -100, 50);  // far outside
      for (const Vec3& q : queries) {
        const auto a = tree.Nearest(q);
        const auto b = BruteForce(pts, q);
        ASSERT_EQ(a.squared_distance, b.squared_distance)
            << "kind " << kind << " n " << n << " q " << q.transpose();
        ASSERT_EQ(a.index, b.index) << "kind " << kind << " n " << n << " q " << q.transpose();
      }
    }
  }
}

TEST(PointKdTree, ParallelDistancesDoNotDependOnThreadCount) {
  std::mt19937 rng(2);
  const std::vector<Vec3> pts = RandomCloud(rng, 20000, 0);
  const std::vector<Vec3> queries = RandomCloud(rng, 10000, 0);
  const PointKdTree tree(pts);
  ThreadPool one(1), three(3);
  const std::vector<double> d1 = NearestDistances(tree, queries, one);
  const std::vector<double> d3 = NearestDistances(tree, queries, three);
  ASSERT_EQ(d1.size(), queries.size());
  EXPECT_EQ(d1, d3);
  for (size_t k = 0; k < queries.size(); k += 97) {
    EXPECT_EQ(d1[k], std::sqrt(BruteForce(pts, queries[k]).squared_distance));
  }
}

TEST(PointKdTree, RejectsBadInput) {
  ExpectError([] { PointKdTree t({{0, 0, 0}, {1, NAN, 0}}); }, "KD-tree point 1 is not finite");
  const PointKdTree empty(std::vector<Vec3>{});
  EXPECT_TRUE(empty.empty());
  ExpectError([&] { empty.Nearest(Vec3::Zero()); }, "empty tree");
  const PointKdTree one(std::vector<Vec3>{{1, 2, 3}});
  ExpectError([&] { one.Nearest(Vec3(0, INFINITY, 0)); }, "query point is not finite");
  ThreadPool pool(2);
  ExpectError(
      [&] {
        NearestDistances(one, {{0, 0, 0}, {NAN, 0, 0}}, pool);
      },
      "query point 1 is not finite");
  ExpectError([&] { NearestDistances(empty, {{0, 0, 0}}, pool); }, "empty");
}

// ---------------------------------------------------------------------------------------------
// Mesh sampling

TriangleMesh UnitSquare(float z = 0.0f, float x0 = 0.0f, float x1 = 1.0f) {
  TriangleMesh m;
  m.vertices = {{x0, 0, z}, {x1, 0, z}, {x1, 1, z}, {x0, 1, z}};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

TEST(SampleMesh, DeterministicPerSeed) {
  const TriangleMesh m = UnitSquare();
  const auto a = SampleMeshUniform(m, 1000, 5);
  const auto b = SampleMeshUniform(m, 1000, 5);
  const auto c = SampleMeshUniform(m, 1000, 6);
  ASSERT_EQ(a.size(), 1000u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_TRUE(SampleMeshUniform(m, 0, 1).empty());
}

TEST(SampleMesh, SamplesLieOnTheTriangleUniformly) {
  TriangleMesh m;
  const Vec3 A(1, 2, 3), B(3, 2, 4), C(1, 5, 2);
  m.vertices = {A.cast<float>(), B.cast<float>(), C.cast<float>()};
  m.faces = {{0, 1, 2}};
  const auto s = SampleMeshUniform(m, 100000, 3);
  const Vec3 normal = (B - A).cross(C - A).normalized();
  Eigen::Matrix<double, 3, 2> E;
  E << B - A, C - A;
  Vec3 mean = Vec3::Zero();
  int in_centre = 0;
  for (const Vec3& p : s) {
    EXPECT_NEAR((p - A).dot(normal), 0.0, 1e-12);
    const Eigen::Vector2d uv = E.colPivHouseholderQr().solve(p - A);
    EXPECT_GE(uv.x(), -1e-12);
    EXPECT_GE(uv.y(), -1e-12);
    EXPECT_LE(uv.x() + uv.y(), 1 + 1e-12);
    // The medial triangle (vertices at the edge midpoints) holds a quarter of the area.
    if (uv.x() <= 0.5 && uv.y() <= 0.5 && uv.x() + uv.y() >= 0.5) ++in_centre;
    mean += p;
  }
  mean /= static_cast<double>(s.size());
  EXPECT_LT((mean - (A + B + C) / 3).norm(), 0.01);
  EXPECT_NEAR(in_centre / 100000.0, 0.25, 0.01);
}

TEST(SampleMesh, ProportionalToAreaAndSkipsDegenerateFaces) {
  TriangleMesh m;
  // Face 0: area 0.5 at z = 0; face 1: area 1.5 at z = 1; face 2: zero area far away.
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0},    {0, 0, 1},
                {3, 0, 1}, {0, 1, 1}, {10, 10, 10}, {11, 10, 10}};
  m.faces = {{0, 1, 2}, {3, 4, 5}, {6, 7, 6}};
  const auto s = SampleMeshUniform(m, 100000, 11);
  int upper = 0;
  for (const Vec3& p : s) {
    ASSERT_LT(p.x(), 9.0);
    if (p.z() > 0.5) ++upper;
  }
  EXPECT_NEAR(upper / 100000.0, 0.75, 0.01);
}

TEST(SampleMesh, RejectsBadMeshes) {
  TriangleMesh m = UnitSquare();
  m.faces.push_back({0, 4, 1});
  ExpectError([&] { SampleMeshUniform(m, 10, 0); },
              "mesh face 2 has vertex index 4 outside [0, 4)");
  m = UnitSquare();
  m.faces[1][2] = -1;
  ExpectError([&] { SampleMeshUniform(m, 10, 0); }, "mesh face 1 has vertex index -1");
  m = UnitSquare();
  m.vertices[3].y() = NAN;
  ExpectError([&] { SampleMeshUniform(m, 10, 0); }, "mesh vertex 3 is not finite");
  m = UnitSquare();
  m.faces.clear();
  ExpectError([&] { SampleMeshUniform(m, 10, 0); }, "no faces");
  m = UnitSquare();
  m.faces = {{0, 0, 1}, {2, 2, 2}};
  ExpectError([&] { SampleMeshUniform(m, 10, 0); }, "zero total area");
  ExpectError([&] { SampleMeshUniform(UnitSquare(), -1, 0); }, "non-negative");
}

// ---------------------------------------------------------------------------------------------
// Reconstruction metrics

TEST(ReconMetrics, HandComputedSmallClouds) {
  ThreadPool pool(2);
  const std::vector<Vec3> gt = {{0, 0, 0}, {1, 0, 0}};
  const std::vector<Vec3> est = {{0, 0, 0.01}, {5, 0, 0}};
  const ReconResult r = ComputeReconMetrics(est, gt, ReconOptions{}, pool);
  EXPECT_EQ(r.est_points, 2);
  EXPECT_EQ(r.gt_points, 2);
  EXPECT_EQ(r.threshold, 0.05);
  EXPECT_DOUBLE_EQ(r.precision, 0.5);
  EXPECT_DOUBLE_EQ(r.recall, 0.5);
  EXPECT_DOUBLE_EQ(r.fscore, 0.5);
  EXPECT_DOUBLE_EQ(r.accuracy_mean, (0.01 + 4.0) / 2);
  EXPECT_DOUBLE_EQ(r.accuracy_median, (0.01 + 4.0) / 2);
  EXPECT_DOUBLE_EQ(r.completion_mean, (0.01 + std::sqrt(1.0001)) / 2);
  EXPECT_DOUBLE_EQ(r.completion_median, (0.01 + std::sqrt(1.0001)) / 2);
  // Precision and recall differ: F is their harmonic mean.
  const std::vector<Vec3> est3 = {{0, 0, 0.01}, {5, 0, 0}, {6, 0, 0}};
  const ReconResult r3 = ComputeReconMetrics(est3, gt, ReconOptions{}, pool);
  EXPECT_DOUBLE_EQ(r3.precision, 1.0 / 3);
  EXPECT_DOUBLE_EQ(r3.recall, 0.5);
  EXPECT_DOUBLE_EQ(r3.fscore, 2 * (1.0 / 3) * 0.5 / (1.0 / 3 + 0.5));
  EXPECT_DOUBLE_EQ(r3.accuracy_median, 4.0);
}

TEST(ReconMetrics, ThresholdIsStrict) {
  ThreadPool pool(1);
  ReconOptions opt;
  opt.threshold = 0.5;
  const std::vector<Vec3> est = {Vec3(0, 0, 0.5)}, gt = {Vec3(0, 0, 0)};
  const ReconResult r = ComputeReconMetrics(est, gt, opt, pool);
  EXPECT_EQ(r.precision, 0.0);
  opt.threshold = 0.5000001;
  EXPECT_EQ(ComputeReconMetrics(est, gt, opt, pool).precision, 1.0);
}

TEST(ReconMetrics, IdenticalAndShiftedMeshes) {
  ThreadPool pool(2);
  ReconOptions opt;
  opt.mesh_samples = 20000;
  const TriangleMesh gt = UnitSquare();
  ReconResult r = ComputeReconMetrics(gt, gt, opt, pool);
  EXPECT_EQ(r.est_points, 20000);
  EXPECT_EQ(r.gt_points, 20000);
  EXPECT_EQ(r.precision, 1.0);
  EXPECT_EQ(r.recall, 1.0);
  EXPECT_EQ(r.fscore, 1.0);
  EXPECT_LT(r.accuracy_mean, 0.01);
  // Parallel planes 3 cm apart: everything matches, distances are at least 3 cm.
  r = ComputeReconMetrics(UnitSquare(0.03), gt, opt, pool);
  EXPECT_EQ(r.fscore, 1.0);
  EXPECT_GE(r.accuracy_median, 0.03 - 1e-12);
  EXPECT_LT(r.accuracy_median, 0.032);
  // 10 cm apart: nothing matches.
  r = ComputeReconMetrics(UnitSquare(0.1), gt, opt, pool);
  EXPECT_EQ(r.precision, 0.0);
  EXPECT_EQ(r.recall, 0.0);
  EXPECT_EQ(r.fscore, 0.0);
  EXPECT_NEAR(r.completion_mean, 0.1, 0.002);
}

TEST(ReconMetrics, PartialReconstructionLowersRecallOnly) {
  ThreadPool pool(3);
  ReconOptions opt;
  opt.mesh_samples = 40000;
  const ReconResult r = ComputeReconMetrics(UnitSquare(0, 0, 0.5), UnitSquare(), opt, pool);
  EXPECT_EQ(r.precision, 1.0);
  // gt points with x < 0.55 are within 5 cm of the half square (the band is 0.05 wide).
  EXPECT_NEAR(r.recall, 0.55, 0.01);
  EXPECT_NEAR(r.fscore, 2 * r.recall / (1 + r.recall), 1e-12);
  EXPECT_LT(r.accuracy_mean, 0.01);
  EXPECT_NEAR(r.completion_median, 0.0, 0.01);  // more than half the gt is covered
  EXPECT_GT(r.completion_mean, 0.05);
}

TEST(ReconMetrics, PointsAgainstMeshUsesSeed) {
  ThreadPool pool(2);
  ReconOptions opt;
  opt.mesh_samples = 5000;
  const std::vector<Vec3> est = SampleMeshUniform(UnitSquare(0.02), 3000, 99);
  const ReconResult a = ComputeReconMetrics(est, UnitSquare(), opt, pool);
  const ReconResult b = ComputeReconMetrics(est, UnitSquare(), opt, pool);
  EXPECT_EQ(a.gt_points, 5000);
  EXPECT_EQ(a.accuracy_mean, b.accuracy_mean);
  EXPECT_EQ(a.completion_mean, b.completion_mean);
  opt.seed = 1;
  const ReconResult c = ComputeReconMetrics(est, UnitSquare(), opt, pool);
  EXPECT_NE(a.completion_mean, c.completion_mean);
}

TEST(ReconMetrics, EmptyEstimateAndEmptyGroundTruth) {
  ThreadPool pool(2);
  const std::vector<Vec3> gt = {{0, 0, 0}, {1, 0, 0}};
  const ReconResult r = ComputeReconMetrics(std::vector<Vec3>{}, gt, ReconOptions{}, pool);
  EXPECT_EQ(r.est_points, 0);
  EXPECT_FALSE(r.measured());
  EXPECT_TRUE(ComputeReconMetrics(gt, gt, ReconOptions{}, pool).measured());
  EXPECT_EQ(r.gt_points, 2);
  EXPECT_EQ(r.precision, 0.0);
  EXPECT_EQ(r.recall, 0.0);
  EXPECT_EQ(r.fscore, 0.0);
  for (double v : {r.accuracy_mean, r.accuracy_median, r.completion_mean, r.completion_median}) {
    EXPECT_EQ(v, 0.0);
  }
  // A mesh without faces (or without area) is an empty estimate.
  ReconOptions opt;
  opt.mesh_samples = 100;
  TriangleMesh none = UnitSquare();
  none.faces.clear();
  EXPECT_EQ(ComputeReconMetrics(none, UnitSquare(), opt, pool).est_points, 0);
  none.faces = {{0, 0, 0}};
  EXPECT_EQ(ComputeReconMetrics(none, UnitSquare(), opt, pool).fscore, 0.0);
  none.faces = {{0, 0, 9}};
  ExpectError([&] { ComputeReconMetrics(none, UnitSquare(), opt, pool); }, "outside [0, 4)");

  ExpectError([&] { ComputeReconMetrics(gt, std::vector<Vec3>{}, ReconOptions{}, pool); },
              "ground truth has no points");
  TriangleMesh no_gt = UnitSquare();
  no_gt.faces.clear();
  ExpectError([&] { ComputeReconMetrics(gt, no_gt, opt, pool); }, "no faces");
}

TEST(ReconMetrics, RejectsBadInputAndOptions) {
  ThreadPool pool(1);
  const std::vector<Vec3> ok = {{0, 0, 0}, {1, 0, 0}};
  const std::vector<Vec3> bad = {{0, 0, 0}, {1, 0, 0}, {0, 0, NAN}, {0, 0, 0}};
  ExpectError([&] { ComputeReconMetrics(bad, ok, ReconOptions{}, pool); },
              "estimated point 2 is not finite");
  ExpectError([&] { ComputeReconMetrics(ok, bad, ReconOptions{}, pool); },
              "ground-truth point 2 is not finite");
  ReconOptions opt;
  opt.threshold = 0;
  ExpectError([&] { ComputeReconMetrics(ok, ok, opt, pool); }, "threshold must be positive");
  opt = ReconOptions{};
  opt.mesh_samples = 0;
  ExpectError([&] { opt.Validate(); }, "mesh_samples must be at least 1");
  opt = ReconOptions{};
  opt.seed = -3;
  ExpectError([&] { opt.Validate(); }, "seed must be non-negative");
}

struct FieldNames {
  std::vector<std::string> names;
  template <typename T>
  void operator()(const char* name, T&, const char*) {
    names.push_back(name);
  }
};

TEST(ReconOptions, VisitFieldsListsEveryField) {
  FieldNames f;
  ReconOptions opt;
  opt.VisitFields(f);
  EXPECT_EQ(f.names, (std::vector<std::string>{"threshold", "mesh_samples", "seed"}));
  EXPECT_NO_THROW(opt.Validate());
  EXPECT_EQ(opt.threshold, 0.05);
  EXPECT_EQ(opt.mesh_samples, 200000);
}

}  // namespace
}  // namespace nsl::eval
