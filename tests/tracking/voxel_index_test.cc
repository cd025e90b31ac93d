#include "nslslam/tracking/voxel_index.h"

#include <gtest/gtest.h>

#include <random>

#include "test_util.h"

namespace nsl::tracking {
namespace {

std::vector<Vec3f> RandomPoints(int n, uint32_t seed, float extent) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-extent, extent);
  std::vector<Vec3f> p(static_cast<size_t>(n));
  for (auto& v : p) v = Vec3f(u(rng), u(rng), 0.3f * u(rng));
  // Duplicates and exact ties exercise the tie-break.
  for (int i = 0; i < n / 20; ++i) p[static_cast<size_t>(i + n / 2)] = p[static_cast<size_t>(i)];
  return p;
}

TEST(VoxelHashIndex, NearestEqualsBruteForce) {
  const auto pts = RandomPoints(3000, 1, 1.0f);
  const auto queries = RandomPoints(2000, 2, 1.2f);
  for (double cell : {0.02, 0.05, 0.2}) {
    const VoxelHashIndex index(pts, cell);
    for (float r : {0.01f, 0.03f, 0.05f, 0.15f}) {
      for (const auto& q : queries) {
        const Neighbor a = index.Nearest(q, r);
        const Neighbor b = BruteForceNearest(pts, q, r);
        ASSERT_EQ(a.index, b.index) << "cell " << cell << " r " << r;
        if (b.index >= 0) {
          ASSERT_EQ(a.squared_distance, b.squared_distance);
        }
      }
    }
  }
}

TEST(VoxelHashIndex, KNearestEqualsBruteForce) {
  const auto pts = RandomPoints(2000, 3, 1.0f);
  const auto queries = RandomPoints(500, 4, 1.1f);
  const VoxelHashIndex index(pts, 0.05);
  std::vector<Neighbor> a(10), b(10);
  for (float r : {0.04f, 0.2f, std::numeric_limits<float>::infinity()}) {
    for (const auto& q : queries) {
      const int na = index.KNearest(q, 10, r, a.data());
      const int nb = BruteForceKNearest(pts, q, 10, r, b.data());
      ASSERT_EQ(na, nb);
      for (int i = 0; i < na; ++i) {
        ASSERT_EQ(a[static_cast<size_t>(i)].index, b[static_cast<size_t>(i)].index);
        ASSERT_EQ(a[static_cast<size_t>(i)].squared_distance,
                  b[static_cast<size_t>(i)].squared_distance);
      }
    }
  }
  // Queries far outside the data still find exact neighbours (rings grow to cover the data).
  const Vec3f far(5, 5, 5);
  ASSERT_EQ(index.KNearest(far, 3, std::numeric_limits<float>::infinity(), a.data()), 3);
  BruteForceKNearest(pts, far, 3, std::numeric_limits<float>::infinity(), b.data());
  for (int i = 0; i < 3; ++i) EXPECT_EQ(a[static_cast<size_t>(i)].index, b[static_cast<size_t>(i)].index);
}

TEST(VoxelHashIndex, EmptyAndInvalid) {
  const VoxelHashIndex empty(std::vector<Vec3f>{}, 0.1);
  EXPECT_EQ(empty.Nearest(Vec3f::Zero(), 1.0f).index, -1);
  Neighbor out[2];
  EXPECT_EQ(empty.KNearest(Vec3f::Zero(), 2, 1.0f, out), 0);
  const VoxelHashIndex one(std::vector<Vec3f>{Vec3f(0, 0, 0)}, 0.1);
  EXPECT_EQ(one.Nearest(Vec3f(0.05f, 0, 0), 0.04f).index, -1);
  EXPECT_EQ(one.Nearest(Vec3f(0.05f, 0, 0), 0.06f).index, 0);
  EXPECT_EQ(one.Nearest(Vec3f(NAN, 0, 0), 1.0f).index, -1);
  test::ExpectErrorContaining([] { VoxelHashIndex(std::vector<Vec3f>{Vec3f(0, 0, 0)}, 0.0); },
                              {"cell size"});
  test::ExpectErrorContaining(
      [] { VoxelHashIndex(std::vector<Vec3f>{Vec3f(0, NAN, 0)}, 0.1); }, {"point 0"});
}

}  // namespace
}  // namespace nsl::tracking
