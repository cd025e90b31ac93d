#pragma once
// Reconstruction by reprojection: every frame's depth is back-projected along a trajectory and
// accumulated in a sparse voxel grid (one averaged point + colour per occupied voxel), which
// gives the voxel-downsampled point cloud written as reconstruction.ply.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl::recon {

struct FusionOptions {
  double voxel_size = 0.01;
  double min_depth = 0.1;
  // Farther depth is less reliable.
  double max_depth = 8.0;
  int stride = 1;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("voxel_size", voxel_size, "voxel edge of the downsampled reconstruction (m)");
    v("min_depth", min_depth, "ignore depth below this (m)");
    v("max_depth", max_depth, "ignore depth above this (m)");
    v("stride", stride, "pixel step in x and y when back-projecting");
  }
};

class VoxelCloud {
 public:
  explicit VoxelCloud(const FusionOptions& options = {});
  // Adds one frame. rgb may be null; otherwise it must have the depth's size.
  void AddFrame(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& camera,
                const SE3& world_from_cam);
  size_t size() const { return voxels_.size(); }
  // Averaged points and colours, in a deterministic (voxel key) order.
  void Extract(std::vector<Eigen::Vector3f>* points,
               std::vector<std::array<uint8_t, 3>>* colors) const;

 private:
  struct Voxel {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d color = Eigen::Vector3d::Zero();
    uint32_t count = 0;
  };
  FusionOptions options_;
  std::unordered_map<uint64_t, Voxel> voxels_;
};

}  // namespace nsl::recon
