#include "nslslam/recon/depth_fusion.h"

#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"

namespace nsl::recon {

void FusionOptions::Validate() const {
  Require(std::isfinite(voxel_size) && voxel_size >= 1e-4, "voxel_size must be >= 1e-4 m");
  Require(min_depth >= 0 && max_depth > min_depth, "max_depth must exceed min_depth");
  Require(stride >= 1 && stride <= 64, "stride must be in [1, 64]");
}

VoxelCloud::VoxelCloud(const FusionOptions& options) : options_(options) { options_.Validate(); }

void VoxelCloud::AddFrame(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& cam,
                          const SE3& world_from_cam) {
  Require(depth.SameSize(cam.width, cam.height), "reconstruction: depth is ", depth.width(), "x",
          depth.height(), ", camera is ", cam.width, "x", cam.height);
  Require(rgb == nullptr || rgb->SameSize(depth), "reconstruction: colour and depth sizes differ");
  Require(world_from_cam.AllFinite(), "reconstruction: pose is not finite");
  const double inv = 1.0 / options_.voxel_size;
  const double limit = static_cast<double>(kVoxelKeyOffset - 1);
  for (int y = 0; y < cam.height; y += options_.stride) {
    for (int x = 0; x < cam.width; x += options_.stride) {
      const float z = depth(x, y);
      if (!(z > options_.min_depth && z < options_.max_depth)) continue;
      const Vec3 p = world_from_cam * cam.Backproject(x, y, z);
      const Vec3 q = p * inv;
      if (std::abs(q.x()) > limit || std::abs(q.y()) > limit || std::abs(q.z()) > limit) continue;
      Voxel& v = voxels_[PackVoxelKey(static_cast<int64_t>(std::floor(q.x())),
                                      static_cast<int64_t>(std::floor(q.y())),
                                      static_cast<int64_t>(std::floor(q.z())))];
      v.sum += p;
      if (rgb) {
        const Rgb8& c = (*rgb)(x, y);
        v.color += Eigen::Vector3d(c.r, c.g, c.b);
      }
      ++v.count;
    }
  }
}

void VoxelCloud::Extract(std::vector<Eigen::Vector3f>* points,
                         std::vector<std::array<uint8_t, 3>>* colors) const {
  std::vector<uint64_t> keys;
  keys.reserve(voxels_.size());
  for (const auto& kv : voxels_) keys.push_back(kv.first);
  std::sort(keys.begin(), keys.end());
  points->clear();
  if (colors) colors->clear();
  for (uint64_t k : keys) {
    const Voxel& v = voxels_.at(k);
    points->push_back((v.sum / v.count).cast<float>());
    if (colors) {
      const Eigen::Vector3d c = v.color / v.count;
      colors->push_back({static_cast<uint8_t>(std::lround(std::clamp(c.x(), 0.0, 255.0))),
                         static_cast<uint8_t>(std::lround(std::clamp(c.y(), 0.0, 255.0))),
                         static_cast<uint8_t>(std::lround(std::clamp(c.z(), 0.0, 255.0)))});
    }
  }
}

}  // namespace nsl::recon
