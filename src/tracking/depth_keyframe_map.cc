#include "nslslam/tracking/depth_keyframe_map.h"

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"

namespace nsl::tracking {
void DepthMapOptions::Validate() const {
  CloudOptions::Validate();
  Require(std::isfinite(target_voxel) && target_voxel >= 0 && target_voxel <= 1.0,
          "target_voxel must be in [0, 1] m");
  Require(revisit_keyframes >= 0 && revisit_keyframes <= 1000,
          "revisit_keyframes must be in [0, 1000]");
  Require(std::isfinite(revisit_radius) && revisit_radius > 0 && revisit_radius <= 100,
          "revisit_radius must be in (0, 100] m");
  Require(std::isfinite(revisit_angle_deg) && revisit_angle_deg > 0 && revisit_angle_deg <= 180,
          "revisit_angle_deg must be in (0, 180] deg");
}

DepthKeyframeMap::DepthKeyframeMap(const DepthMapOptions& options, int window, ThreadPool* pool)
    : options_(options),
      window_(window),
      pool_(pool),
      snapshot_(std::make_shared<const MapSnapshot>()) {
  options_.Validate();
  Require(window >= 1, "depth keyframe map: the keyframe window must be at least 1, got ", window);
}

void DepthKeyframeMap::InsertKeyframe(const KeyframeInput& kf) {
  Require(kf.depth != nullptr, "depth keyframe map: keyframe ", kf.frame, " has no depth");
  Require(kf.world_from_cam.AllFinite(), "depth keyframe map: pose of frame ", kf.frame,
          " is not finite");
  PreparedCloud cam = PrepareDepthCloud(*kf.depth, kf.rgb, kf.camera, options_, pool_);
  std::lock_guard<std::mutex> lock(write_mutex_);
  keyframes_.push_back(
      Keyframe{kf.frame, kf.world_from_cam, TransformCloud(cam, kf.world_from_cam)});
  ThinArchivedLocked();
  PublishLocked();
}

void DepthKeyframeMap::CorrectKeyframePoses(const std::vector<KeyframePose>& corrected) {
  std::lock_guard<std::mutex> lock(write_mutex_);
  for (const KeyframePose& c : corrected) {
    Require(c.world_from_cam.AllFinite(), "depth keyframe map: corrected pose of frame ", c.frame,
            " is not finite");
    auto it = std::find_if(keyframes_.begin(), keyframes_.end(),
                           [&](const Keyframe& k) { return k.frame == c.frame; });
    Require(it != keyframes_.end(), "depth keyframe map: frame ", c.frame, " is no keyframe");
    it->world = TransformCloud(it->world, c.world_from_cam * it->world_from_cam.Inverse());
    it->world_from_cam = c.world_from_cam;
  }
  if (corrected.empty()) return;
  ThinArchivedLocked();  // moved Gaussians may share voxels they did not share before
  PublishLocked();
}

size_t DepthKeyframeMap::WindowStart() const {
  return keyframes_.size() > static_cast<size_t>(window_) ? keyframes_.size() - window_ : 0;
}

std::vector<size_t> DepthKeyframeMap::KeepOrder(size_t first, size_t end) const {
  std::vector<size_t> order;
  for (size_t k = first; k < end; ++k) order.push_back(k);
  if (options_.keep == KeepInVoxel::kNewest) std::reverse(order.begin(), order.end());
  return order;
}

void DepthKeyframeMap::ThinArchivedLocked() {
  const size_t end = WindowStart();
  if (options_.target_voxel <= 0 || end == 0) return;
  // Gaussians() visits the archived keyframes after the window's (kNewest) or before them
  // (kOldest), in the same order as here, so the point it keeps in each voxel is never one dropped
  // here.
  const double inv = 1.0 / options_.target_voxel;
  std::unordered_set<uint64_t> used;
  std::vector<size_t> keep;
  for (size_t k : KeepOrder(0, end)) {
    PreparedCloud& c = keyframes_[k].world;
    keep.clear();
    for (size_t i = 0; i < c.size(); ++i)
      if (used.insert(VoxelKeyOf(c.points[i], inv)).second) keep.push_back(i);
    if (keep.size() < c.size()) c = SelectPoints(c, keep);
  }
}

std::vector<size_t> DepthKeyframeMap::RevisitedLocked() const {
  const size_t end = WindowStart();
  const int wanted = options_.revisit_keyframes;
  if (wanted == 0 || end == 0) return {};
  const SE3& newest = keyframes_.back().world_from_cam;
  const double min_cos = std::cos(options_.revisit_angle_deg * M_PI / 180.0);
  std::vector<std::pair<double, size_t>> near;
  for (size_t k = 0; k < end; ++k) {
    const SE3& pose = keyframes_[k].world_from_cam;
    const double distance = (pose.Translation() - newest.Translation()).norm();
    const double cos = pose.Rotation().col(2).dot(newest.Rotation().col(2));
    if (distance <= options_.revisit_radius && cos >= min_cos) near.emplace_back(distance, k);
  }
  const size_t n = std::min(near.size(), static_cast<size_t>(wanted));
  std::partial_sort(near.begin(), near.begin() + n, near.end());
  std::vector<size_t> chosen;
  for (size_t j = 0; j < n; ++j) chosen.push_back(near[j].second);
  // In the order a voxel is given (options_.keep), as Gaussians() and the thinning visit them.
  std::sort(chosen.begin(), chosen.end(), [this](size_t a, size_t b) {
    return options_.keep == KeepInVoxel::kNewest ? a > b : a < b;
  });
  return chosen;
}

void DepthKeyframeMap::PublishLocked() {
  // Build the next snapshot off to the side: one Gaussian per voxel (options_.keep).
  auto snap = std::make_shared<MapSnapshot>();
  snap->version = Version() + 1;
  const size_t first = WindowStart();
  std::vector<size_t> order = KeepOrder(first, keyframes_.size());
  // Older keyframes come after the window's where the newest wins a voxel, before them otherwise.
  const std::vector<size_t> revisited = RevisitedLocked();
  order.insert(options_.keep == KeepInVoxel::kNewest ? order.end() : order.begin(),
               revisited.begin(), revisited.end());
  std::vector<size_t> held = order;
  std::sort(held.begin(), held.end());
  for (size_t k : held) {
    snap->keyframe_frames.push_back(keyframes_[k].frame);
    snap->keyframe_poses.push_back(keyframes_[k].world_from_cam);
  }
  snap->gaussians = Merge(order);
  std::lock_guard<std::mutex> swap(snapshot_mutex_);
  snapshot_ = std::move(snap);
}

std::shared_ptr<const MapSnapshot> DepthKeyframeMap::Snapshot() const {
  std::lock_guard<std::mutex> lock(snapshot_mutex_);
  return snapshot_;
}

MapStatistics DepthKeyframeMap::Statistics() const {
  MapStatistics s;
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    s.keyframes = static_cast<int>(keyframes_.size());
    for (const Keyframe& k : keyframes_) s.gaussians += k.world.size();
  }
  s.keyframes_with_images = s.keyframes;
  s.target_gaussians = Snapshot()->gaussians.size();
  return s;
}

GaussianSet DepthKeyframeMap::Gaussians() const {
  std::lock_guard<std::mutex> lock(write_mutex_);
  return Merge(KeepOrder(0, keyframes_.size()));
}

GaussianSet DepthKeyframeMap::Merge(const std::vector<size_t>& order) const {
  const double inv = options_.target_voxel > 0 ? 1.0 / options_.target_voxel : 0.0;
  std::unordered_set<uint64_t> used;
  size_t total = 0;
  for (size_t k : order) total += keyframes_[k].world.size();
  used.reserve(total);
  GaussianSet g;
  for (size_t k : order) {
    const PreparedCloud& c = keyframes_[k].world;
    for (size_t i = 0; i < c.size(); ++i) {
      if (inv > 0 && !used.insert(VoxelKeyOf(c.points[i], inv)).second) continue;
      AppendAsGaussian(c, i, /*with_normals=*/true, &g);
    }
  }
  return g;
}

}  // namespace nsl::tracking
