#include "nslslam/recon/tsdf.h"

#include <gtest/gtest.h>

#include "test_util.h"

namespace nsl::recon {
namespace {

constexpr double kRadius = 0.5;
const Vec3 kCentre(0.05, -0.03, 2.0);

// The depth (along the optical axis) of a sphere seen from world_from_cam; 0 where a ray misses.
DepthImage SphereDepth(const PinholeCamera& cam, const SE3& world_from_cam) {
  DepthImage d(cam.width, cam.height, 0.0f);
  const Vec3 o = world_from_cam.Translation();
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const Vec3 ray_cam = cam.Backproject(x, y, 1.0);
      const Vec3 dir = world_from_cam.Rotation() * ray_cam;  // z = 1 in the camera
      const Vec3 oc = o - kCentre;
      const double a = dir.squaredNorm(), b = 2 * oc.dot(dir),
                   c = oc.squaredNorm() - kRadius * kRadius;
      const double disc = b * b - 4 * a * c;
      if (disc < 0) continue;
      d(x, y) = static_cast<float>((-b - std::sqrt(disc)) / (2 * a));  // the camera z of the hit
    }
  return d;
}

TEST(TsdfVolume, TheMeshOfASphereLiesOnItAndFacesTheCameras) {
  const PinholeCamera cam(120, 120, 79.5, 59.5, 160, 120);
  TsdfOptions o;
  o.voxel_size = 0.02;
  o.truncation = 0.06;
  o.stride = 1;
  TsdfVolume tsdf(o);
  ImageRgb8 rgb(160, 120);
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) rgb(x, y) = Rgb8{200, 100, 50};
  for (const SE3& pose : {SE3(), SE3::Trans(0.1, 0, 0), SE3::Trans(-0.05, 0.08, 0.05)})
    tsdf.Integrate(SphereDepth(cam, pose), &rgb, cam, pose);
  const TriangleMesh mesh = tsdf.ExtractMesh();
  ASSERT_GT(mesh.faces.size(), 500u);
  ASSERT_EQ(mesh.normals.size(), mesh.vertices.size());
  ASSERT_EQ(mesh.colors.size(), mesh.vertices.size());
  double worst = 0, sum = 0;
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Vec3 p = mesh.vertices[i].cast<double>();
    const double e = std::abs((p - kCentre).norm() - kRadius);
    worst = std::max(worst, e);
    sum += e;
    // The normals point out of the sphere (towards the free space the cameras saw).
    EXPECT_GT(mesh.normals[i].cast<double>().dot((p - kCentre).normalized()), 0.7) << i;
    EXPECT_EQ(mesh.colors[i][0], 200);
  }
  // Linear interpolation of a projective distance: exact where the surface faces the cameras,
  // within half a voxel at grazing views near the silhouette.
  EXPECT_LT(sum / mesh.vertices.size(), 0.002);
  EXPECT_LT(worst, 0.5 * o.voxel_size);
  // Every face is wound with the outward normal, and vertices on shared edges are shared.
  for (const auto& f : mesh.faces) {
    const Vec3 a = mesh.vertices[f[0]].cast<double>(), b = mesh.vertices[f[1]].cast<double>(),
               c = mesh.vertices[f[2]].cast<double>();
    EXPECT_GT((b - a).cross(c - a).dot((a + b + c) / 3 - kCentre), 0);
  }
  EXPECT_LT(mesh.vertices.size(), mesh.faces.size());
}

TEST(TsdfVolume, BadOptionsAndInputAreErrors) {
  TsdfOptions o;
  o.truncation = o.voxel_size;
  test::ExpectErrorContaining([&] { TsdfVolume t(o); }, {"mesh_truncation"});
  TsdfVolume t;
  const PinholeCamera cam(50, 50, 31.5, 23.5, 64, 48);
  test::ExpectErrorContaining([&] { t.Integrate(DepthImage(10, 10), nullptr, cam, SE3()); },
                              {"10x10", "64x48"});
  EXPECT_TRUE(t.ExtractMesh().faces.empty());
}

}  // namespace
}  // namespace nsl::recon
