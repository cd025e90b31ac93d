#include "nslslam/io/colmap.h"

#include <filesystem>
#include <iomanip>
#include <limits>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/io/atomic_file.h"

namespace nsl::io {

void WriteColmapTextModel(const std::string& dir, const PinholeCamera& camera,
                          const std::vector<ColmapImage>& images, const PointCloud& points) {
  camera.Validate("COLMAP camera");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  Require(!ec, dir, ": cannot create the directory (", ec.message(), ")");
  const auto path = [&](const char* name) { return (std::filesystem::path(dir) / name).string(); };

  std::ostringstream cams;
  cams << std::setprecision(std::numeric_limits<double>::max_digits10);
  cams << "# Camera list with one line of data per camera:\n"
       << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
       << "# Number of cameras: 1\n"
       << "1 PINHOLE " << camera.width << " " << camera.height << " " << camera.fx << " "
       << camera.fy << " " << camera.cx + 0.5 << " " << camera.cy + 0.5 << "\n";

  std::ostringstream imgs;
  imgs << std::setprecision(std::numeric_limits<double>::max_digits10);
  imgs << "# Image list with two lines of data per image:\n"
       << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
       << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
       << "# Number of images: " << images.size() << ", mean observations per image: 0\n";
  for (size_t k = 0; k < images.size(); ++k) {
    const ColmapImage& im = images[k];
    Require(im.world_from_cam.AllFinite(), "COLMAP export: the pose of image '", im.name,
            "' is not finite");
    Require(!im.name.empty() && im.name.find_first_of(" \n") == std::string::npos,
            "COLMAP export: image name '", im.name, "' is empty or holds a space or newline");
    const SE3 cam_from_world = im.world_from_cam.Inverse();
    const Quat& q = cam_from_world.Quaternion();
    const Vec3 t = cam_from_world.Translation();
    imgs << k + 1 << " " << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << " " << t.x()
         << " " << t.y() << " " << t.z() << " 1 " << im.name << "\n\n";
  }

  std::ostringstream pts;
  pts << std::setprecision(std::numeric_limits<float>::max_digits10);
  pts << "# 3D point list with one line of data per point:\n"
      << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      << "# Number of points: " << points.size() << ", mean track length: 0\n";
  const bool colored = points.colors.size() == points.size();
  for (size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector3f& p = points.points[k];
    Require(p.allFinite(), "COLMAP export: point ", k, " is not finite");
    const std::array<uint8_t, 3> c =
        colored ? points.colors[k] : std::array<uint8_t, 3>{128, 128, 128};
    pts << k + 1 << " " << p.x() << " " << p.y() << " " << p.z() << " " << int{c[0]} << " "
        << int{c[1]} << " " << int{c[2]} << " 0\n";
  }
  WriteFileAtomically(path("cameras.txt"), cams.str());
  WriteFileAtomically(path("images.txt"), imgs.str());
  WriteFileAtomically(path("points3D.txt"), pts.str());
}

}  // namespace nsl::io
