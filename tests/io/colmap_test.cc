#include "nslslam/io/colmap.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_util.h"

namespace nsl::io {
namespace {

// The data lines of a COLMAP text file (comments and, for images.txt, the 2D-point lines skipped).
std::vector<std::vector<std::string>> DataLines(const std::string& path, bool images) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> out;
  bool points_line = false;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] == '#') continue;
    if (images && points_line) {
      points_line = false;
      continue;
    }
    std::istringstream s(line);
    std::vector<std::string> f;
    for (std::string w; s >> w;) f.push_back(w);
    out.push_back(f);
    points_line = images;
  }
  return out;
}

// A point projected with the exported camera and pose lands where ours projects it, half a pixel
// on (COLMAP's pixel centres are at +0.5); the files hold what COLMAP's reader expects.
TEST(Colmap, TheModelProjectsPointsWhereOurCameraDoesInColmapsPixelConvention) {
  test::TempDir dir;
  const PinholeCamera cam(500, 510, 319.5, 239.5, 640, 480);
  const SE3 world_from_cam(so3::Exp(Vec3(0.3, -0.7, 0.2)), Vec3(1.0, -2.0, 0.5));
  PointCloud pts;
  pts.points = {Eigen::Vector3f(0.1f, 0.2f, 3.0f), Eigen::Vector3f(-1.0f, 0.0f, 2.0f)};
  pts.colors = {{10, 20, 30}, {40, 50, 60}};
  WriteColmapTextModel(dir / "model", cam, {{"a.png", world_from_cam}, {"b.png", SE3()}}, pts);

  const auto cams = DataLines(dir / "model/cameras.txt", false);
  ASSERT_EQ(cams.size(), 1u);
  ASSERT_EQ(cams[0].size(), 8u);
  EXPECT_EQ(cams[0][1], "PINHOLE");
  const double fx = std::stod(cams[0][4]), fy = std::stod(cams[0][5]);
  const double cx = std::stod(cams[0][6]), cy = std::stod(cams[0][7]);

  const auto imgs = DataLines(dir / "model/images.txt", true);
  ASSERT_EQ(imgs.size(), 2u);
  ASSERT_EQ(imgs[0].size(), 10u);
  EXPECT_EQ(imgs[0][0], "1");
  EXPECT_EQ(imgs[0][8], "1");
  EXPECT_EQ(imgs[0][9], "a.png");
  const Quat q(std::stod(imgs[0][1]), std::stod(imgs[0][2]), std::stod(imgs[0][3]),
               std::stod(imgs[0][4]));
  const Vec3 t(std::stod(imgs[0][5]), std::stod(imgs[0][6]), std::stod(imgs[0][7]));
  EXPECT_NEAR(q.norm(), 1.0, 1e-12);

  const Vec3 world = world_from_cam * Vec3(0.2, -0.1, 2.5);  // in front of the camera
  const Vec3 in_cam = q.toRotationMatrix() * world + t;      // COLMAP: cam_from_world
  const Eigen::Vector2d colmap(fx * in_cam.x() / in_cam.z() + cx,
                               fy * in_cam.y() / in_cam.z() + cy);
  const Eigen::Vector2d ours = cam.Project(world_from_cam.Inverse() * world);
  EXPECT_NEAR(colmap.x(), ours.x() + 0.5, 1e-9);
  EXPECT_NEAR(colmap.y(), ours.y() + 0.5, 1e-9);

  const auto p3 = DataLines(dir / "model/points3D.txt", false);
  ASSERT_EQ(p3.size(), 2u);
  ASSERT_EQ(p3[1].size(), 8u);  // no track
  EXPECT_EQ(p3[1][0], "2");
  EXPECT_FLOAT_EQ(std::stof(p3[1][1]), -1.0f);
  EXPECT_EQ(p3[1][4] + " " + p3[1][5] + " " + p3[1][6], "40 50 60");

  // Bad input names what is wrong.
  test::ExpectErrorContaining(
      [&] {
        WriteColmapTextModel(dir / "bad", cam, {{"has space.png", SE3()}}, PointCloud());
      },
      {"has space.png"});
  pts.points[1].x() = NAN;
  test::ExpectErrorContaining(
      [&] {
        WriteColmapTextModel(dir / "bad", cam, {{"a.png", SE3()}}, pts);
      },
      {"point 1"});
}

}  // namespace
}  // namespace nsl::io
