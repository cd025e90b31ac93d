#pragma once
// A truncated signed distance volume (sparse, hashed voxels) integrated from depth images along a
// trajectory, and its zero level set as a triangle mesh (reconstruction_mesh.ply). Each frame's
// depth pixels allocate the voxels within the truncation band along their rays; every touched
// voxel is then updated once from the depth its centre projects to (the projective distance, as
// KinectFusion). The mesh comes from marching tetrahedra (six per voxel cube, along the cube's
// main diagonal), so no case table is needed; vertices on shared edges are shared.

#include <Eigen/Core>
#include <cstdint>
#include <unordered_map>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/mesh.h"
#include "nslslam/core/se3.h"

namespace nsl::recon {

struct TsdfOptions {
  double voxel_size = 0.02;
  double truncation = 0.06;  // m; at least two voxels
  double min_depth = 0.1, max_depth = 5.0;
  int stride = 2;  // pixel step of the allocating rays
  void Validate() const;
};

class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfOptions& options = {});
  // rgb may be null; otherwise it must have the depth's size.
  void Integrate(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& camera,
                 const SE3& world_from_cam);
  size_t size() const { return voxels_.size(); }
  // The zero crossing of the observed voxels (every corner of a cube observed and within the
  // band), with per-vertex colours (when integrated with colour) and normals along the gradient.
  TriangleMesh ExtractMesh() const;

 private:
  struct Voxel {
    float tsdf = 1, weight = 0;
    Eigen::Vector3f color = Eigen::Vector3f::Zero();  // 0..255, weighted mean
  };
  TsdfOptions options_;
  std::unordered_map<uint64_t, Voxel> voxels_;
  bool colored_ = false;  // some frame came with colour
};

}  // namespace nsl::recon
