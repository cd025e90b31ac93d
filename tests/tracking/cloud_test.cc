#include "nslslam/tracking/cloud.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include "test_util.h"

namespace nsl::tracking {
namespace {

// sigma(z) = 1.2 mm + 1.9 mm/m^2 (z - 0.4)^2; weights relative to sigma at the mean depth.
TEST(Cloud, DepthNoiseWeightsFallWithTheSquareOfTheNoise) {
  PreparedCloud c;
  c.points = {Vec3f(0, 0, 1.0f), Vec3f(0.1f, 0, 3.0f)};
  GicpOptions o;
  SetDepthNoiseWeights(o, c);
  EXPECT_TRUE(c.weights.empty());  // none: every point alike
  o.depth_noise = DepthNoise::kQuadratic;
  SetDepthNoiseWeights(o, c);
  ASSERT_EQ(c.weights.size(), 2u);
  auto sigma = [](double z) { return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4); };
  const double ref = sigma(2.0);
  EXPECT_NEAR(c.weights[0], ref * ref / (sigma(1.0) * sigma(1.0)), 1e-5);
  EXPECT_NEAR(c.weights[1], ref * ref / (sigma(3.0) * sigma(3.0)), 1e-5);
  EXPECT_GT(c.weights[0], 8 * c.weights[1]);
  o.noise_sigma0 = 0;
  test::ExpectErrorContaining([&] { o.Validate(); }, {"noise_sigma0"});
}

TEST(Cloud, PlaneGetsPlaneToPlaneCovariance) {
  const PinholeCamera cam(100, 100, 49.5, 39.5, 100, 80);
  DepthImage depth(100, 80, 2.0f);
  depth(3, 3) = 0.0f;
  depth(4, 4) = std::nanf("");
  CloudOptions o;
  o.pixel_stride = 1;
  o.voxel_size = 0.05;
  ThreadPool pool(2);
  const PreparedCloud c = PrepareDepthCloud(depth, nullptr, cam, o, &pool);
  ASSERT_GT(c.size(), 100u);
  ASSERT_EQ(c.covariances.size(), c.size());
  for (size_t i = 0; i < c.size(); ++i) {
    EXPECT_NEAR(c.points[i].z(), 2.0f, 1e-4f);
    // Normal along -z (towards the camera), covariance ~ diag(1, 1, floor).
    EXPECT_GT(-c.normals[i].z(), 0.999f);
    const Vec3f n = c.normals[i];
    EXPECT_NEAR(n.dot(c.covariances[i] * n), o.eigen_floor, 1e-4);
    EXPECT_NEAR(c.covariances[i].trace(), 2 + o.eigen_floor, 0.2);
  }
  // Voxel averaging: at most one point per 5 cm voxel of the 2 m wall (~2 m x 1.6 m).
  EXPECT_LE(c.size(), 41u * 33u);
  // Thinning to max_points.
  o.max_points = 50;
  EXPECT_LE(PrepareDepthCloud(depth, nullptr, cam, o, &pool).size(), 50u);
  test::ExpectErrorContaining(
      [&] { PrepareDepthCloud(DepthImage(10, 10), nullptr, cam, o, &pool); }, {"10x10", "100x80"});
}

TEST(Cloud, ScaleRotationNormalisationMatchesEigenNormalisation) {
  const Eigen::Quaternionf q = Eigen::Quaternionf(0.9f, 0.1f, -0.3f, 0.2f).normalized();
  const Vec3f s(0.04f, 0.01f, 0.002f);
  const Mat3f R = q.toRotationMatrix();
  const Mat3f raw = R * s.cwiseProduct(s).asDiagonal() * R.transpose();
  const Mat3f a = NormalizeCovariance(raw, 1e-3f);
  const Mat3f b = NormalizedCovarianceFromScales(q, s, 1e-3f);
  EXPECT_LT((a - b).norm(), 1e-4f);
  // Middle eigenvalue 1, largest clamped to 1, smallest (0.002/0.01)^2 = 0.04.
  Eigen::SelfAdjointEigenSolver<Mat3f> es(a);
  EXPECT_NEAR(es.eigenvalues()(0), 0.04f, 1e-4f);
  EXPECT_NEAR(es.eigenvalues()(1), 1.0f, 1e-4f);
  EXPECT_NEAR(es.eigenvalues()(2), 1.0f, 1e-4f);
  // Degenerate input: identity.
  EXPECT_LT((NormalizeCovariance(Mat3f::Zero(), 1e-3f) - Mat3f::Identity()).norm(), 1e-6f);
}

}  // namespace
}  // namespace nsl::tracking
