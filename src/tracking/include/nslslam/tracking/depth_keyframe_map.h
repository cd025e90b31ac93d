#pragma once
// The depth keyframe map: a Map (core/map.h) whose Gaussians are the keyframes' own depth points
// (one per downsampled point, covariance from its k neighbours: DepthMapOptions), unoptimised.
// The snapshot is the union of the latest `window` keyframes and of the older ones seen from
// near the newest one's pose (revisits), deduplicated on a target_voxel grid with the newest
// keyframe first. Every keyframe is kept for export and pose correction.
// It works without colour, needs no mapper thread, and is the default tracking target.

#include <memory>
#include <mutex>
#include <vector>

#include "nslslam/core/map.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/cloud.h"
#include "nslslam/tracking/options.h"

namespace nsl::tracking {

class DepthKeyframeMap : public Map {
 public:
  DepthKeyframeMap(const DepthMapOptions& options, int window, ThreadPool* pool);

  void InsertKeyframe(const KeyframeInput& keyframe) override;
  std::shared_ptr<const MapSnapshot> Snapshot() const override;
  // Each keyframe's Gaussians move rigidly with its pose.
  void CorrectKeyframePoses(const std::vector<KeyframePose>& corrected) override;
  // `gaussians` counts the points the keyframes hold (the window's whole clouds, the older
  // keyframes' thinned ones), before Gaussians() deduplicates them.
  MapStatistics Statistics() const override;
  void Finish() override {}
  // Every keyframe's Gaussians in the world frame, deduplicated like a snapshot.
  GaussianSet Gaussians() const override;
  std::optional<MapQuality> Quality(const GroundTruthDepth&, ThreadPool&) const override {
    return std::nullopt;
  }
  const char* name() const override { return "depth keyframes"; }

 private:
  struct Keyframe {
    int frame = 0;
    SE3 world_from_cam;
    PreparedCloud world;  // Gaussians in the world frame
  };
  // Builds and swaps in the next snapshot. Needs write_mutex_.
  void PublishLocked();
  // Keyframes older than the window only serve Gaussians() and pose corrections, and of each
  // target voxel Gaussians() keeps one Gaussian (options_.keep). Drops every other point of those
  // keyframes, so that they hold about one point per voxel of surface seen, however long the run.
  // Needs write_mutex_.
  void ThinArchivedLocked();
  // The first keyframe of the tracking window (the ones before it are archived).
  size_t WindowStart() const;
  // keyframes_[first, end) in the order options_.keep gives a voxel to.
  std::vector<size_t> KeepOrder(size_t first, size_t end) const;
  // The keyframes older than the window that the snapshot also holds (DepthMapOptions'
  // revisits), in keep order. Needs write_mutex_.
  std::vector<size_t> RevisitedLocked() const;
  // Union of the keyframes in `order`, one Gaussian per target voxel: the first keyframe in
  // `order` with a point in a voxel gives it. Needs write_mutex_.
  GaussianSet Merge(const std::vector<size_t>& order) const;
  DepthMapOptions options_;
  int window_;
  ThreadPool* pool_;
  mutable std::mutex write_mutex_;  // serialises writers (and Gaussians)
  std::vector<Keyframe> keyframes_;
  mutable std::mutex snapshot_mutex_;  // guards only the pointer swap
  std::shared_ptr<const MapSnapshot> snapshot_;
};

}  // namespace nsl::tracking
