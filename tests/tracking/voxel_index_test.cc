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
  for (int i = 0; i < 3; ++i)
    EXPECT_EQ(a[static_cast<size_t>(i)].index, b[static_cast<size_t>(i)].index);
}

TEST(VoxelHashIndex, KNearestOfIndexedEqualsKNearest) {
  // Random points (with duplicates) and a denser surface-like set, cells small and large, so that
  // both the batched path and its KNearest fallback run.
  std::vector<std::vector<Vec3f>> sets = {RandomPoints(2000, 5, 1.0f)};
  std::vector<Vec3f> plane;
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 60; ++x)
      plane.emplace_back(0.01f * x, 0.01f * y + 0.001f * x, 1.0f + 0.002f * ((x * 7 + y * 3) % 5));
  sets.push_back(plane);
  const std::vector<std::vector<double>> cells = {{0.05, 0.1, 0.3}, {0.005, 0.02, 0.08}};
  for (size_t set = 0; set < sets.size(); ++set) {
    const std::vector<Vec3f>& pts = sets[set];
    for (double cell : cells[set]) {
      const VoxelHashIndex index(pts, cell);
      for (int k : {1, 4, 10}) {
        const size_t ku = static_cast<size_t>(k);
        std::vector<Neighbor> all(pts.size() * ku);
        std::vector<int> counts(pts.size(), -1);
        // In uneven blocks: a cell split between blocks must not matter.
        for (size_t b = 0; b < pts.size(); b += 97)
          index.KNearestOfIndexed(b, b + 97, k, all.data(), counts.data());
        std::vector<Neighbor> ref(ku);
        for (size_t i = 0; i < pts.size(); ++i) {
          const int n =
              index.KNearest(pts[i], k, std::numeric_limits<float>::infinity(), ref.data());
          ASSERT_EQ(counts[i], n) << "cell " << cell << " k " << k << " point " << i;
          for (size_t m = 0; m < static_cast<size_t>(n); ++m) {
            ASSERT_EQ(all[i * ku + m].index, ref[m].index) << "cell " << cell << " point " << i;
            ASSERT_EQ(all[i * ku + m].squared_distance, ref[m].squared_distance);
          }
        }
      }
    }
  }
}

TEST(VoxelHashIndex, KNearestOfIndexedNearEqualsKNearestWithinTheNearRadius) {
  const auto pts = RandomPoints(2000, 12, 1.0f);
  for (double cell : {0.03, 0.1, 0.3}) {
    const VoxelHashIndex index(pts, cell);
    for (int k : {1, 9}) {
      const size_t ku = static_cast<size_t>(k);
      std::vector<Neighbor> all(pts.size() * ku);
      std::vector<int> counts(pts.size(), -1);
      for (size_t b = 0; b < pts.size(); b += 97)
        index.KNearestOfIndexedNear(b, b + 97, k, all.data(), counts.data());
      std::vector<Neighbor> ref(ku);
      for (size_t i = 0; i < pts.size(); ++i) {
        const int n = BruteForceKNearest(pts, pts[i], k, index.NearRadius(), ref.data());
        ASSERT_EQ(counts[i], n) << "cell " << cell << " k " << k << " point " << i;
        for (size_t m = 0; m < static_cast<size_t>(n); ++m) {
          ASSERT_EQ(all[i * ku + m].index, ref[m].index) << "cell " << cell << " point " << i;
          ASSERT_EQ(all[i * ku + m].squared_distance, ref[m].squared_distance);
        }
      }
    }
  }
}

TEST(VoxelHashIndex, NearestFromASeedEqualsNearest) {
  const auto pts = RandomPoints(3000, 7, 1.0f);
  const auto queries = RandomPoints(1500, 8, 1.1f);
  std::mt19937 rng(9);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(pts.size()) - 1);
  for (double cell : {0.02, 0.05, 0.2}) {
    const VoxelHashIndex index(pts, cell);
    for (float r : {0.03f, 0.05f, 0.15f}) {
      for (const auto& q : queries) {
        const Neighbor ref = index.Nearest(q, r);
        // A random seed (mostly outside r: ignored), the true nearest, and a near one.
        std::vector<int> seeds = {pick(rng), -1};
        if (ref.index >= 0) seeds.push_back(ref.index);
        Neighbor two[2];
        if (index.KNearest(q, 2, r, two) == 2) seeds.push_back(two[1].index);
        for (int s : seeds) {
          Neighbor seed;
          seed.index = s;
          if (s >= 0) seed.squared_distance = SquaredDistanceF(q, pts[static_cast<size_t>(s)]);
          const Neighbor a = index.NearestFrom(q, r, seed);
          ASSERT_EQ(a.index, ref.index) << "cell " << cell << " r " << r << " seed " << s;
          if (ref.index >= 0) {
            ASSERT_EQ(a.squared_distance, ref.squared_distance);
          }
        }
      }
    }
  }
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
  test::ExpectErrorContaining([] { VoxelHashIndex(std::vector<Vec3f>{Vec3f(0, NAN, 0)}, 0.1); },
                              {"point 0"});
}

}  // namespace
}  // namespace nsl::tracking
