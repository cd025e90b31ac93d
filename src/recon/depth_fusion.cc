#include "nslslam/recon/depth_fusion.h"

#include <algorithm>
#include <cmath>

#include "frame_checks.h"
#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"

namespace nsl::recon {

void FusionOptions::Validate() const {
  Require(std::isfinite(voxel_size) && voxel_size >= 1e-4, "voxel_size must be >= 1e-4 m");
  Require(min_depth >= 0 && max_depth > min_depth, "max_depth must exceed min_depth");
  Require(stride >= 1 && stride <= 64, "stride must be in [1, 64]");
  Require(std::isfinite(segment_memory_mb) && segment_memory_mb >= 0,
          "segment_memory_mb must be >= 0");
  if (mesh) tsdf.Validate();
}

VoxelCloud::VoxelCloud(const FusionOptions& options) : options_(options) { options_.Validate(); }

void VoxelCloud::AddFrame(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& cam,
                          const SE3& world_from_cam) {
  RequireFrameInput("reconstruction", depth, rgb, cam, world_from_cam);
  for (int y = 0; y < cam.height; y += options_.stride) {
    for (int x = 0; x < cam.width; x += options_.stride) {
      const float z = depth(x, y);
      if (!(z > options_.min_depth && z < options_.max_depth)) continue;
      const Vec3 p = world_from_cam * cam.Backproject(x, y, z);
      Voxel* v = VoxelAt(p);
      if (!v) continue;
      v->sum += p;
      if (rgb) {
        const Rgb8& c = (*rgb)(x, y);
        v->color += Eigen::Vector3d(c.r, c.g, c.b);
      }
      ++v->count;
    }
  }
}

VoxelCloud::Voxel* VoxelCloud::VoxelAt(const Vec3& p) {
  const Vec3 q = p / options_.voxel_size;
  const double limit = static_cast<double>(kVoxelKeyOffset - 1);
  if (!(std::abs(q.x()) <= limit && std::abs(q.y()) <= limit && std::abs(q.z()) <= limit))
    return nullptr;
  const uint32_t slot = slots_.Insert(PackVoxelKey(static_cast<int64_t>(std::floor(q.x())),
                                                   static_cast<int64_t>(std::floor(q.y())),
                                                   static_cast<int64_t>(std::floor(q.z()))));
  if (slot == voxels_.size()) voxels_.emplace_back();
  return &voxels_[slot];
}

void VoxelCloud::AddPoints(const std::vector<FusedPoint>& points, const SE3& world_from_points) {
  Require(world_from_points.AllFinite(), "reconstruction: pose is not finite");
  for (const FusedPoint& f : points) {
    const Vec3 p = world_from_points * f.mean.cast<double>();
    Voxel* v = VoxelAt(p);
    if (!v) continue;
    v->sum += f.count * p;
    v->color += f.count * f.color.cast<double>();
    v->count += f.count;
  }
}

std::vector<uint32_t> VoxelCloud::SlotsByKey() const {
  const std::vector<uint64_t>& keys = slots_.keys();
  std::vector<uint32_t> order(keys.size());
  for (uint32_t s = 0; s < order.size(); ++s) order[s] = s;
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return keys[a] < keys[b]; });
  return order;
}

std::vector<FusedPoint> VoxelCloud::Points() const {
  std::vector<FusedPoint> out;
  out.reserve(voxels_.size());
  for (uint32_t slot : SlotsByKey()) {
    const Voxel& v = voxels_[slot];
    out.push_back({(v.sum / v.count).cast<float>(), (v.color / v.count).cast<float>(), v.count});
  }
  return out;
}

SegmentedCloud::SegmentedCloud(const FusionOptions& options)
    : options_(options), open_cloud_(options) {}

void SegmentedCloud::StartSegment(int key, const SE3& world_from_key) {
  Require(world_from_key.AllFinite(), "reconstruction: segment pose is not finite");
  open_.points = open_cloud_.Points();
  if (!open_.points.empty()) {
    closed_points_ += open_.points.size();
    closed_.push_back(std::move(open_));
  }
  const double max_points = options_.segment_memory_mb * 1e6 / sizeof(FusedPoint);
  while (first_kept_ < closed_.size() && static_cast<double>(closed_points_) > max_points) {
    Segment& old = closed_[first_kept_++];
    closed_points_ -= old.points.size();
    std::vector<FusedPoint>().swap(old.points);  // `= {}` would keep the capacity
    dropped_.push_back(old.key);
  }
  open_ = Segment{key, world_from_key, {}};
  open_cloud_ = VoxelCloud(options_);
}

size_t SegmentedCloud::ClosedBytes() const {
  size_t bytes = 0;
  for (const Segment& s : closed_) bytes += s.points.capacity() * sizeof(FusedPoint);
  return bytes;
}

bool SegmentedCloud::Dropped(int key) const {
  return std::find(dropped_.begin(), dropped_.end(), key) != dropped_.end();
}

void SegmentedCloud::AddFrame(const DepthImage& depth, const ImageRgb8* rgb,
                              const PinholeCamera& camera, const SE3& world_from_cam) {
  open_cloud_.AddFrame(depth, rgb, camera, open_.world_from_key.Inverse() * world_from_cam);
}

VoxelCloud SegmentedCloud::Place(
    const std::function<SE3(int key, const SE3& world_from_key)>& place) const {
  VoxelCloud out(options_);
  for (size_t i = first_kept_; i < closed_.size(); ++i)
    out.AddPoints(closed_[i].points, place(closed_[i].key, closed_[i].world_from_key));
  out.AddPoints(open_cloud_.Points(), place(open_.key, open_.world_from_key));
  return out;
}

void VoxelCloud::Extract(std::vector<Eigen::Vector3f>* points,
                         std::vector<std::array<uint8_t, 3>>* colors) const {
  points->clear();
  if (colors) colors->clear();
  for (uint32_t slot : SlotsByKey()) {
    const Voxel& v = voxels_[slot];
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
