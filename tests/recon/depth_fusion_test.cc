#include "nslslam/recon/depth_fusion.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>

#include "nslslam/core/voxel_key.h"
#include "test_util.h"

namespace nsl::recon {
namespace {

TEST(VoxelCloud, FlatWallAtKnownDistanceFromTwoPoses) {
  const PinholeCamera cam(50, 50, 31.5, 23.5, 64, 48);
  DepthImage depth(64, 48, 2.0f);
  depth(0, 0) = 0.0f;   // invalid pixels are skipped
  depth(1, 0) = 50.0f;  // too far
  FusionOptions o;
  o.voxel_size = 0.05;
  VoxelCloud cloud(o);
  cloud.AddFrame(depth, nullptr, cam, SE3());
  const size_t n1 = cloud.size();
  cloud.AddFrame(depth, nullptr, cam, SE3());  // the same view again: no new voxels
  EXPECT_EQ(cloud.size(), n1);
  // A camera 1 m back sees the wall at 3 m; the wall is at world z = 2 in both.
  cloud.AddFrame(DepthImage(64, 48, 3.0f), nullptr, cam, SE3::Trans(0, 0, -1));
  std::vector<Eigen::Vector3f> pts;
  cloud.Extract(&pts, nullptr);
  ASSERT_GT(pts.size(), n1);
  for (const auto& p : pts) EXPECT_NEAR(p.z(), 2.0f, 1e-5f);
  // Voxel downsampling: no two points share a voxel.
  for (size_t i = 1; i < pts.size(); ++i) EXPECT_GT((pts[i] - pts[i - 1]).norm(), 0.0f);
}

// The hashed cloud against a naive one (std::map by voxel key, the same sums in the same pixel
// order): bitwise the same points and colours, over many voxels and frames, a growing table and
// voxels revisited from other poses.
TEST(VoxelCloud, MatchesANaiveMapOfVoxels) {
  const PinholeCamera cam(120, 120, 79.5, 59.5, 160, 120);
  FusionOptions o;
  o.voxel_size = 0.02;
  VoxelCloud cloud(o);
  std::map<uint64_t, std::array<double, 7>> naive;  // sum xyz, colour rgb, count
  DepthImage depth(160, 120);
  ImageRgb8 rgb(160, 120);
  for (int f = 0; f < 4; ++f) {
    for (int y = 0; y < 120; ++y)
      for (int x = 0; x < 160; ++x) {
        depth(x, y) =
            (x + y) % 37 == 0 ? 0.0f : 1.0f + 0.01f * static_cast<float>((x * 7 + y * 3 + f) % 97);
        rgb(x, y) = Rgb8{static_cast<uint8_t>(x), static_cast<uint8_t>(y), static_cast<uint8_t>(f)};
      }
    const SE3 world_from_cam = SE3::Trans(0.05 * f, -0.02 * f, 0.1 * f);
    cloud.AddFrame(depth, &rgb, cam, world_from_cam);
    for (int y = 0; y < 120; ++y)
      for (int x = 0; x < 160; ++x) {
        const float z = depth(x, y);
        if (!(z > o.min_depth && z < o.max_depth)) continue;
        const Vec3 p = world_from_cam * cam.Backproject(x, y, z);
        const Vec3 q = p / o.voxel_size;
        auto& v = naive[PackVoxelKey(static_cast<int64_t>(std::floor(q.x())),
                                     static_cast<int64_t>(std::floor(q.y())),
                                     static_cast<int64_t>(std::floor(q.z())))];
        for (int k = 0; k < 3; ++k) v[k] += p[k];
        v[3] += rgb(x, y).r;
        v[4] += rgb(x, y).g;
        v[5] += rgb(x, y).b;
        v[6] += 1;
      }
  }
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::array<uint8_t, 3>> colors;
  cloud.Extract(&pts, &colors);
  ASSERT_GT(naive.size(), 5000u);
  ASSERT_EQ(pts.size(), naive.size());
  size_t i = 0;
  for (const auto& [key, v] : naive) {
    const Eigen::Vector3f mean = (Vec3(v[0], v[1], v[2]) / v[6]).cast<float>();
    ASSERT_EQ(pts[i], mean) << "voxel " << i;
    for (int k = 0; k < 3; ++k)
      ASSERT_EQ(colors[i][k],
                static_cast<uint8_t>(std::lround(std::clamp(v[3 + k] / v[6], 0.0, 255.0))));
    ++i;
  }
}

TEST(VoxelCloud, RejectsMismatchedInput) {
  VoxelCloud cloud;
  const PinholeCamera cam(50, 50, 31.5, 23.5, 64, 48);
  test::ExpectErrorContaining([&] { cloud.AddFrame(DepthImage(10, 10), nullptr, cam, SE3()); },
                              {"10x10", "64x48"});
  FusionOptions o;
  o.voxel_size = 0;
  test::ExpectErrorContaining([&] { VoxelCloud c(o); }, {"voxel_size must be"});
}

// A slanted wall seen from poses that turn about their keyframe (pure translations by whole
// voxels, so that moving a segment maps voxels onto voxels): each segment placed at its key's
// corrected pose gives the cloud fused directly along the corrected trajectory.
TEST(SegmentedCloud, SegmentsPlacedAtCorrectedKeysMatchFusionAlongTheCorrectedPoses) {
  const PinholeCamera cam(50, 50, 31.5, 23.5, 64, 48);
  DepthImage depth(64, 48);
  ImageRgb8 rgb(64, 48);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) {
      depth(x, y) = 2.013f + 0.011f * x + 0.007f * y;
      rgb(x, y) = Rgb8{static_cast<uint8_t>(4 * x), static_cast<uint8_t>(5 * y), 77};
    }
  FusionOptions o;
  o.voxel_size = 0.05;
  const SE3 key_a = SE3::Trans(0.10, 0, 0), key_b = SE3::Trans(0.35, -0.05, 0.2);
  const std::vector<SE3> in_a = {SE3(), SE3::Exp((Vec6() << 0, 0.03, 0, 0.01, 0, 0).finished())};
  const std::vector<SE3> in_b = {SE3(), SE3::Exp((Vec6() << 0.02, 0, 0.01, 0, 0.02, 0).finished())};
  // The backend moves key b by whole voxels and leaves key a.
  const SE3 corrected_b = SE3::Trans(0.15, 0.05, -0.10) * key_b;
  SegmentedCloud segments(o);
  VoxelCloud tracked(o), corrected(o);
  segments.StartSegment(0, key_a);
  for (const SE3& rel : in_a) {
    segments.AddFrame(depth, &rgb, cam, key_a * rel);
    tracked.AddFrame(depth, &rgb, cam, key_a * rel);
    corrected.AddFrame(depth, &rgb, cam, key_a * rel);
  }
  segments.StartSegment(7, key_b);
  for (const SE3& rel : in_b) {
    segments.AddFrame(depth, &rgb, cam, key_b * rel);
    tracked.AddFrame(depth, &rgb, cam, key_b * rel);
    corrected.AddFrame(depth, &rgb, cam, corrected_b * rel);
  }
  const auto expect_same = [](const VoxelCloud& a, const VoxelCloud& b) {
    const std::vector<FusedPoint> pa = a.Points(), pb = b.Points();
    ASSERT_EQ(pa.size(), pb.size());
    for (size_t i = 0; i < pa.size(); ++i) {
      EXPECT_LT((pa[i].mean - pb[i].mean).norm(), 1e-5f) << i;
      EXPECT_LT((pa[i].color - pb[i].color).norm(), 1e-3f) << i;
      EXPECT_EQ(pa[i].count, pb[i].count) << i;
    }
  };
  const auto as_tracked = [](int, const SE3& world_from_key) { return world_from_key; };
  expect_same(segments.Place(as_tracked), tracked);
  const VoxelCloud placed = segments.Place([&](int key, const SE3& world_from_key) {
    EXPECT_TRUE(key == 0 || key == 7) << key;
    return key == 7 ? corrected_b : world_from_key;
  });
  expect_same(placed, corrected);
  EXPECT_NE(placed.Points().size(), 0u);
}

// Beyond its memory the oldest closed segments are dropped (the caller reads their frames again);
// the open segment and the newer ones stay.
TEST(SegmentedCloud, SegmentsBeyondTheMemoryBudgetAreDroppedOldestFirst) {
  const PinholeCamera cam(50, 50, 31.5, 23.5, 64, 48);
  FusionOptions o;
  o.voxel_size = 0.05;
  o.segment_memory_mb = 2.5 * 64 * 48 * sizeof(FusedPoint) / 1e6;  // room for about two frames
  SegmentedCloud segments(o);
  const DepthImage depth(64, 48, 2.0f);
  for (int key = 0; key < 5; ++key) {
    segments.StartSegment(key, SE3::Trans(3.0 * key, 0, 0));  // disjoint walls: no shared voxels
    segments.AddFrame(depth, nullptr, cam, SE3::Trans(3.0 * key, 0, 0));
    // Dropped segments give their memory back.
    EXPECT_LE(static_cast<double>(segments.ClosedBytes()), o.segment_memory_mb * 1e6) << key;
  }
  EXPECT_GT(segments.ClosedBytes(), 0u);
  size_t one = 0;
  {
    VoxelCloud single(o);
    single.AddFrame(depth, nullptr, cam, SE3());
    one = single.size();
  }
  ASSERT_LT(2 * one * sizeof(FusedPoint), o.segment_memory_mb * 1e6);  // two closed ones fit
  EXPECT_FALSE(segments.Dropped(4));                                   // open
  EXPECT_FALSE(segments.Dropped(3));
  int dropped = 0;
  for (int key = 0; key < 3; ++key) dropped += segments.Dropped(key) ? 1 : 0;
  EXPECT_GE(dropped, 1);
  EXPECT_TRUE(segments.Dropped(0));
  const VoxelCloud placed =
      segments.Place([](int, const SE3& world_from_key) { return world_from_key; });
  EXPECT_EQ(placed.size(), (5 - dropped) * one);
}

}  // namespace
}  // namespace nsl::recon
