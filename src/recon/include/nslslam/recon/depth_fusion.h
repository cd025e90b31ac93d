#pragma once
// Reconstruction by reprojection: every frame's depth is back-projected along a trajectory and
// accumulated in a sparse voxel grid (one averaged point + colour per occupied voxel), which
// gives the voxel-downsampled point cloud written as reconstruction.ply.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/voxel_slots.h"
#include "nslslam/recon/tsdf.h"

namespace nsl::recon {

struct FusionOptions {
  double voxel_size = 0.01;
  double min_depth = 0.1;
  // Farther depth is less reliable.
  double max_depth = 8.0;
  int stride = 1;
  // The optional TSDF mesh (reconstruction_mesh.ply), integrated after the run along the final
  // trajectory: a second pass over the depth.
  bool mesh = false;
  TsdfOptions tsdf;
  // With the backend: the memory the per-keyframe segments may hold (SegmentedCloud); the oldest
  // segments beyond it are dropped and their frames read again at the end.
  double segment_memory_mb = 512;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("voxel_size", voxel_size, "voxel edge of the downsampled reconstruction (m)");
    v("min_depth", min_depth, "ignore depth below this (m)");
    v("max_depth", max_depth, "ignore depth above this (m)");
    v("stride", stride, "pixel step in x and y when back-projecting");
    v("mesh", mesh,
      "also write a TSDF mesh (reconstruction_mesh.ply; a second pass over the depth)");
    v("mesh_voxel_size", tsdf.voxel_size, "TSDF mesh: voxel edge (m)");
    v("mesh_truncation", tsdf.truncation, "TSDF mesh: truncation distance (m)");
    v("mesh_stride", tsdf.stride, "TSDF mesh: pixel step of the integrated rays");
    v("segment_memory_mb", segment_memory_mb,
      "with the backend: memory for per-keyframe segments; older ones are re-read at the end (MB)");
  }
};

// An occupied voxel's averaged point and colour with the number of samples behind them.
struct FusedPoint {
  Eigen::Vector3f mean;
  Eigen::Vector3f color;  // 0..255
  uint32_t count = 0;
};

class VoxelCloud {
 public:
  explicit VoxelCloud(const FusionOptions& options = {});
  // Adds one frame. rgb may be null; otherwise it must have the depth's size.
  void AddFrame(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& camera,
                const SE3& world_from_cam);
  // Adds averaged points (weighted by their counts) moved by world_from_points.
  void AddPoints(const std::vector<FusedPoint>& points, const SE3& world_from_points);
  size_t size() const { return voxels_.size(); }
  // The averaged points, in a deterministic (voxel key) order.
  std::vector<FusedPoint> Points() const;
  // Averaged points and colours, in a deterministic (voxel key) order.
  void Extract(std::vector<Eigen::Vector3f>* points,
               std::vector<std::array<uint8_t, 3>>* colors) const;

 private:
  struct Voxel {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d color = Eigen::Vector3d::Zero();
    uint32_t count = 0;
  };
  // The voxel holding p (null beyond the key range).
  Voxel* VoxelAt(const Vec3& p);
  // The slots of voxels_ in the order of their keys (the output order: independent of the order
  // in which the voxels were first seen).
  std::vector<uint32_t> SlotsByKey() const;
  FusionOptions options_;
  VoxelSlots slots_;
  std::vector<Voxel> voxels_;  // by slot
};

// A reconstruction that can follow a corrected trajectory: frames are fused relative to their
// segment's key pose (a backend keyframe's tracked pose), and at the end each segment is placed
// at its key's corrected pose, so every frame lands where the final trajectory puts it (a frame's
// pose along the backend is its keyframe's corrected pose composed with its tracked pose relative
// to that keyframe). Closed segments keep only their averaged points, within
// FusionOptions::segment_memory_mb: beyond it the oldest are dropped (Dropped), and their frames
// must be fused again at their final poses by the caller.
class SegmentedCloud {
 public:
  explicit SegmentedCloud(const FusionOptions& options = {});
  int key() const { return open_.key; }  // the open segment's
  // Whether the segment `key` was dropped to bound memory.
  bool Dropped(int key) const;
  // The memory the closed segments hold (what segment_memory_mb bounds).
  size_t ClosedBytes() const;
  // Closes the open segment and starts one keyed `key` at world_from_key (frames before the first
  // segment belong to key -1 at the identity).
  void StartSegment(int key, const SE3& world_from_key);
  void AddFrame(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& camera,
                const SE3& world_from_cam);
  // Every segment placed at place(key, world_from_key) and fused into one cloud.
  VoxelCloud Place(const std::function<SE3(int key, const SE3& world_from_key)>& place) const;

 private:
  struct Segment {
    int key = -1;
    SE3 world_from_key;
    std::vector<FusedPoint> points;
  };
  FusionOptions options_;
  std::vector<Segment> closed_;  // oldest first; dropped ones hold no points
  std::vector<int> dropped_;
  size_t closed_points_ = 0;
  size_t first_kept_ = 0;  // closed_[i] for i < first_kept_ are dropped
  Segment open_;
  VoxelCloud open_cloud_;
};

}  // namespace nsl::recon
