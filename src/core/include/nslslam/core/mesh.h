#pragma once
// An indexed triangle mesh: what PLY and OBJ files hold, what synthesis ray-casts and writes as
// scene.ply, and what the reconstruction metrics sample. Normals and colours are per vertex
// (each empty or vertices.size()).

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

namespace nsl {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3f> normals;
  std::vector<std::array<uint8_t, 3>> colors;
  std::vector<std::array<int32_t, 3>> faces;
};

}  // namespace nsl
