#include <algorithm>
#include <cmath>
#include <unordered_set>

#include "nslslam/core/error.h"
#include "nslslam/tracking/map_target.h"

namespace nsl::tracking {
namespace {

template <typename T>
void RequireSize(const std::vector<T>& v, size_t n, const char* name) {
  Require(v.empty() || v.size() == n, "gaussians: ", name, " has ", v.size(), " entries, means ",
          n);
}

void Append(GaussianSet& g, const PreparedCloud& c, size_t i) {
  g.means.push_back(c.points[i]);
  g.covariances.push_back(c.covariances[i]);
  g.normals.push_back(c.normals[i]);
  g.colors.push_back(i < c.colors.size() ? c.colors[i] : Vec3f::Constant(0.5f));
  g.scales.push_back(c.scales[i]);
  g.rotations.push_back(c.rotations[i]);
  g.opacities.push_back(0.9f);
}

}  // namespace

void GaussianSet::Validate() const {
  const size_t n = means.size();
  Require(covariances.size() == n, "gaussians: covariances has ", covariances.size(),
          " entries, means ", n);
  RequireSize(normals, n, "normals");
  RequireSize(colors, n, "colors");
  RequireSize(scales, n, "scales");
  RequireSize(rotations, n, "rotations");
  RequireSize(opacities, n, "opacities");
  for (size_t i = 0; i < n; ++i)
    Require(means[i].allFinite(), "gaussians: mean ", i, " is not finite");
}

void MapOptions::Validate() const {
  CloudOptions::Validate("tracking.map");
  Require(std::isfinite(target_voxel) && target_voxel >= 0 && target_voxel <= 1.0,
          "tracking.map.target_voxel must be in [0, 1] m");
}

KeyframeGaussianMap::KeyframeGaussianMap(const MapOptions& options, int window, ThreadPool* pool)
    : options_(options),
      window_(window),
      pool_(pool),
      snapshot_(std::make_shared<const MapSnapshot>()) {
  options_.Validate();
  Require(window >= 1, "tracking.keyframes.window must be at least 1");
}

void KeyframeGaussianMap::AddKeyframe(int frame_index, const DepthImage& depth,
                                      const ImageRgb8* rgb, const PinholeCamera& camera,
                                      const SE3& world_from_cam) {
  Require(world_from_cam.AllFinite(), "keyframe map: pose of frame ", frame_index,
          " is not finite");
  PreparedCloud cam = PrepareDepthCloud(depth, rgb, camera, options_, pool_);
  std::lock_guard<std::mutex> lock(write_mutex_);
  keyframes_.push_back(Keyframe{frame_index, world_from_cam, TransformCloud(cam, world_from_cam)});
  const uint64_t version = Version() + 1;

  // Build the next snapshot off to the side: newest keyframe first, one Gaussian per voxel.
  auto snap = std::make_shared<MapSnapshot>();
  snap->version = version;
  const size_t first =
      keyframes_.size() > static_cast<size_t>(window_) ? keyframes_.size() - window_ : 0;
  for (size_t k = first; k < keyframes_.size(); ++k) {
    snap->keyframe_frames.push_back(keyframes_[k].frame);
    snap->keyframe_poses.push_back(keyframes_[k].world_from_cam);
  }
  snap->gaussians = Merge(first);
  std::lock_guard<std::mutex> swap(snapshot_mutex_);
  snapshot_ = std::move(snap);
}

std::shared_ptr<const MapSnapshot> KeyframeGaussianMap::Snapshot() const {
  std::lock_guard<std::mutex> lock(snapshot_mutex_);
  return snapshot_;
}

uint64_t KeyframeGaussianMap::Version() const { return Snapshot()->version; }

int KeyframeGaussianMap::num_keyframes() const {
  std::lock_guard<std::mutex> lock(write_mutex_);
  return static_cast<int>(keyframes_.size());
}

GaussianSet KeyframeGaussianMap::AllGaussians() const {
  std::lock_guard<std::mutex> lock(write_mutex_);
  return Merge(0);
}

GaussianSet KeyframeGaussianMap::Merge(size_t first) const {
  const double inv = options_.target_voxel > 0 ? 1.0 / options_.target_voxel : 0.0;
  std::unordered_set<uint64_t> used;
  size_t total = 0;
  for (size_t k = first; k < keyframes_.size(); ++k) total += keyframes_[k].world.size();
  used.reserve(total);
  GaussianSet g;
  for (size_t k = keyframes_.size(); k-- > first;) {
    const PreparedCloud& c = keyframes_[k].world;
    for (size_t i = 0; i < c.size(); ++i) {
      if (inv > 0) {
        const Vec3f& p = c.points[i];
        auto cell = [inv](float v) {
          return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v * inv)) + (1 << 20));
        };
        const uint64_t key = (cell(p.x()) << 42) | (cell(p.y()) << 21) | cell(p.z());
        if (!used.insert(key).second) continue;
      }
      Append(g, c, i);
    }
  }
  return g;
}

}  // namespace nsl::tracking
