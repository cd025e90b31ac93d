#pragma once
// A COLMAP text model (cameras.txt, images.txt, points3D.txt) of a run's poses, for tools that
// start from one (Gaussian splatting, NeRF, COLMAP's own dense stages).
//
// COLMAP's conventions differ from ours in two places, both converted here:
// - images.txt holds cam_from_world (QW QX QY QZ TX TY TZ), our trajectories world_from_cam;
// - COLMAP puts the image's corner at (0, 0), so pixel centres at +0.5: cx, cy are shifted by 0.5
//   (ours are at integer coordinates, core/camera.h).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/se3.h"
#include "nslslam/io/ply.h"

namespace nsl::io {

struct ColmapImage {
  std::string name;  // relative to the image folder COLMAP is given
  SE3 world_from_cam;
};

// Writes the three files into `dir` (created), each atomically: one PINHOLE camera, one image per
// entry (ids from 1, with an empty 2D-point line: the points carry no tracks), one 3D point per
// entry of `points` (grey where it has no colours; error 0, empty track). Throws nsl::Error for
// a non-finite pose or point, naming it.
void WriteColmapTextModel(const std::string& dir, const PinholeCamera& camera,
                          const std::vector<ColmapImage>& images, const PointCloud& points);

}  // namespace nsl::io
