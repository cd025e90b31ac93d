#pragma once
// One 64-bit key per voxel of a regular grid: three signed cell indices, each offset by 2^20 and
// masked to 21 bits (cells -2^20 .. 2^20 - 1; at 1 cm voxels that is +-10 km). Every hashed
// voxel grid in nslslam (map seeding, target thinning, reconstruction, the depth keyframe map, the
// nearest-neighbour index) packs its keys here, so they agree and none overflows into its
// neighbour's bits.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>

namespace nsl {

inline constexpr int64_t kVoxelKeyOffset = int64_t{1} << 20;

inline uint64_t PackVoxelKey(int64_t x, int64_t y, int64_t z) {
  constexpr uint64_t kMask = (uint64_t{1} << 21) - 1;
  return ((static_cast<uint64_t>(x + kVoxelKeyOffset) & kMask) << 42) |
         ((static_cast<uint64_t>(y + kVoxelKeyOffset) & kMask) << 21) |
         (static_cast<uint64_t>(z + kVoxelKeyOffset) & kMask);
}

// The cell indices a key was packed from.
using VoxelCell = Eigen::Matrix<int64_t, 3, 1>;
inline VoxelCell UnpackVoxelKey(uint64_t key) {
  constexpr uint64_t kMask = (uint64_t{1} << 21) - 1;
  return VoxelCell(static_cast<int64_t>((key >> 42) & kMask) - kVoxelKeyOffset,
                   static_cast<int64_t>((key >> 21) & kMask) - kVoxelKeyOffset,
                   static_cast<int64_t>(key & kMask) - kVoxelKeyOffset);
}

// The key of the voxel (edge 1 / inv_voxel) that holds p.
inline uint64_t VoxelKeyOf(const Eigen::Vector3f& p, double inv_voxel) {
  auto cell = [inv_voxel](float v) { return static_cast<int64_t>(std::floor(v * inv_voxel)); };
  return PackVoxelKey(cell(p.x()), cell(p.y()), cell(p.z()));
}

}  // namespace nsl
