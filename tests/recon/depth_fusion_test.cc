#include "nslslam/recon/depth_fusion.h"

#include <gtest/gtest.h>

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

TEST(VoxelCloud, RejectsMismatchedInput) {
  VoxelCloud cloud;
  const PinholeCamera cam(50, 50, 31.5, 23.5, 64, 48);
  test::ExpectErrorContaining([&] { cloud.AddFrame(DepthImage(10, 10), nullptr, cam, SE3()); },
                              {"10x10", "64x48"});
  FusionOptions o;
  o.voxel_size = 0;
  test::ExpectErrorContaining([&] { VoxelCloud c(o); }, {"voxel_size must be"});
}

}  // namespace
}  // namespace nsl::recon
