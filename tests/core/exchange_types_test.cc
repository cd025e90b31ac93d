// The core helpers that modules share: the point-set fit, the voxel key, the Gaussian exchange
// type, enum names and the stopwatch.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <random>
#include <thread>

#include "nslslam/core/enum_names.h"
#include "nslslam/core/gaussians.h"
#include "nslslam/core/point_fit.h"
#include "nslslam/core/rig.h"
#include "nslslam/core/timer.h"
#include "nslslam/core/voxel_key.h"
#include "test_util.h"

namespace nsl {
namespace {

std::vector<Vec3> RandomPoints(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  std::vector<Vec3> p(static_cast<size_t>(n));
  for (auto& x : p) x = Vec3(u(rng), u(rng), u(rng) + 3.0);
  return p;
}

TEST(PointSetFit, RecoversRigidAndSimilarityTransformsOnASubset) {
  const SE3 T(so3::Exp(Vec3(0.3, -0.2, 0.5)), Vec3(0.4, -1.0, 2.0));
  const std::vector<Vec3> a = RandomPoints(50, 1);
  std::vector<Vec3> b, b_scaled;
  for (const Vec3& p : a) {
    b.push_back(T * p);
    b_scaled.push_back(T * (1.7 * p));
  }
  const PointSetFit rigid = FitPointSets(a, b, nullptr, false);
  EXPECT_LT((rigid.b_from_a.Inverse() * T).Log().norm(), 1e-9);
  EXPECT_EQ(rigid.scale, 1.0);
  const PointSetFit sim = FitPointSets(a, b_scaled, nullptr, true);
  EXPECT_NEAR(sim.scale, 1.7, 1e-9);
  EXPECT_LT((sim.b_from_a.Inverse() * T).Log().norm(), 1e-9);
  // Only the listed pairs count: corrupt the others.
  std::vector<Vec3> b_bad = b;
  std::vector<int> subset;
  for (int i = 0; i < 50; ++i) {
    if (i % 3 == 0)
      subset.push_back(i);
    else
      b_bad[static_cast<size_t>(i)] += Vec3(5, 0, 0);
  }
  const PointSetFit sub = FitPointSets(a, b_bad, &subset, false);
  EXPECT_LT((sub.b_from_a.Inverse() * T).Log().norm(), 1e-9);
  // A rotation never comes out as a reflection, even for mirrored data.
  std::vector<Vec3> mirrored;
  for (const Vec3& p : a) mirrored.push_back(Vec3(-p.x(), p.y(), p.z()));
  EXPECT_NEAR(FitPointSets(a, mirrored, nullptr, false).b_from_a.Rotation().determinant(), 1.0,
              1e-12);
}

TEST(PointSetFit, CoincidentAndEmptySetsGiveTheCentroidShift) {
  const std::vector<Vec3> a(4, Vec3(1, 2, 3)), b(4, Vec3(0, 0, 1));
  const PointSetFit f = FitPointSets(a, b, nullptr, true);
  EXPECT_LT((f.b_from_a.Rotation() - Mat3::Identity()).norm(), 1e-15);
  EXPECT_LT((f.b_from_a.Translation() - Vec3(-1, -2, -2)).norm(), 1e-15);
  EXPECT_EQ(f.scale, 1.0);
  const PointSetFit empty = FitPointSets({}, {}, nullptr, false);
  EXPECT_LT(empty.b_from_a.Log().norm(), 1e-15);
}

TEST(VoxelKey, CellsPackInto21BitsAndNeighboursDiffer) {
  EXPECT_EQ(PackVoxelKey(0, 0, 0), (uint64_t{1} << 62) | (uint64_t{1} << 41) | (uint64_t{1} << 20));
  EXPECT_NE(PackVoxelKey(1, 0, 0), PackVoxelKey(0, 1, 0));
  EXPECT_NE(PackVoxelKey(0, 0, -1), PackVoxelKey(0, 0, 0));
  // The largest cells stay in their own 21 bits: no axis spills into the next.
  const int64_t hi = kVoxelKeyOffset - 1, lo = -kVoxelKeyOffset;
  EXPECT_EQ(PackVoxelKey(hi, lo, 0) >> 42, static_cast<uint64_t>(2 * kVoxelKeyOffset - 1));
  EXPECT_EQ((PackVoxelKey(hi, lo, 0) >> 21) & ((1u << 21) - 1), 0u);
  // A point's voxel: floor of the coordinate over the edge, negative coordinates included.
  EXPECT_EQ(VoxelKeyOf(Eigen::Vector3f(0.015f, -0.001f, 0.0f), 100.0), PackVoxelKey(1, -1, 0));
  // Unpacking gives the cells back, at the range's ends too.
  for (const VoxelCell& c : {VoxelCell(0, 0, 0), VoxelCell(-3, 7, -1), VoxelCell(hi, lo, hi)})
    EXPECT_EQ(UnpackVoxelKey(PackVoxelKey(c.x(), c.y(), c.z())), c);
}

TEST(GaussianSet, ValidateNamesTheArrayAndAppendConcatenates) {
  GaussianSet g;
  g.means = {Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(1, 0, 1)};
  g.covariances.assign(2, Eigen::Matrix3f::Identity());
  g.opacities = {0.5f, 0.9f};
  g.Validate();
  GaussianSet h = g;
  h.Append(g);
  EXPECT_EQ(h.size(), 4u);
  EXPECT_EQ(h.opacities.size(), 4u);
  h.Validate();
  g.opacities.pop_back();
  test::ExpectErrorContaining([&] { g.Validate(); }, {"opacities", "1 entries", "means 2"});
  g.opacities = {0.5f, 0.9f};
  g.means[1].x() = NAN;
  test::ExpectErrorContaining([&] { g.Validate(); }, {"mean 1", "not finite"});
}

TEST(GaussianSet, NormalisedCovarianceFromScalesIsScaleFree) {
  const Eigen::Quaternionf q(Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1, 2, 3).normalized()));
  const Eigen::Matrix3f c1 =
      NormalizedCovarianceFromScales(q, Eigen::Vector3f(0.01f, 0.1f, 0.2f), 1e-3f);
  const Eigen::Matrix3f c2 =
      NormalizedCovarianceFromScales(q, Eigen::Vector3f(0.1f, 1.0f, 2.0f), 1e-3f);
  EXPECT_LT((c1 - c2).norm(), 1e-5f);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> es(c1);
  EXPECT_NEAR(es.eigenvalues()(0), 0.01f, 1e-5f);  // (0.01 / 0.1)^2, above the floor
  EXPECT_NEAR(es.eigenvalues()(1), 1.0f, 1e-5f);
  EXPECT_NEAR(es.eigenvalues()(2), 1.0f, 1e-5f);  // clamped to 1
  EXPECT_NEAR(Sigmoid(Logit(0.3f)), 0.3f, 1e-6f);
  EXPECT_FLOAT_EQ(Logit(0.3), Logit(0.3f));
}

TEST(EnumNames, ConvertBothWaysAndNameTheChoices) {
  EXPECT_STREQ(ToName(SlMode::kStereo), "stereo");
  EXPECT_EQ(ParseName<SlMode>("projector"), SlMode::kProjector);
  EXPECT_FALSE(ParseName<SlMode>("Projector").has_value());
  EXPECT_EQ(ChoicesOf<SlMode>(), "projector | stereo | none");
  test::ExpectErrorContaining(
      [] { ParseNameOrFail<SlMode>("laser", "synth --mode"); },
      {"synth --mode must be one of projector | stereo | none, got 'laser'"});
}

TEST(Stopwatch, MeasuresElapsedTimeAndRestarts) {
  Stopwatch w;
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const double ms = w.Ms();
  EXPECT_GE(ms, 19.0);
  EXPECT_NEAR(w.Seconds() * 1e3, ms, 50.0);
  w.Restart();
  EXPECT_LT(w.Ms(), ms);
}

}  // namespace
}  // namespace nsl
