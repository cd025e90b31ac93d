#pragma once
// What tracking aligns against: a versioned, immutable snapshot of the map's Gaussians (those of
// the latest `window` keyframes), published by whoever owns the map.
//
// THREADING CONTRACT. A MapTarget is written by one mapper and read by any number of trackers.
// Snapshot() copies a shared_ptr under a short lock and never waits for a map update in progress:
// the writer builds the next snapshot off to the side and swaps it in. A snapshot never changes
// after publication, so a tracker may keep using an old one while a new one is built; Version()
// grows by one with every publication (0 = nothing published yet).
//
// The optimised Gaussian map (gsmap, a later issue) implements MapTarget with its own Gaussians
// (covariance from its rotation and scales, normalised by NormalizedCovarianceFromScales); until
// then KeyframeGaussianMap below fills it from keyframe depth.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/cloud.h"
#include "nslslam/tracking/options.h"

namespace nsl::tracking {

// Gaussians in the world frame. Every non-empty array has size() entries.
struct GaussianSet {
  std::vector<Vec3f> means;
  std::vector<Mat3f> covariances;             // normalised for tracking (see cloud.h)
  std::vector<Vec3f> normals;                 // optional
  std::vector<Vec3f> colors;                  // optional, linear RGB 0..1
  std::vector<Vec3f> scales;                  // optional, metric per-axis std-dev
  std::vector<Eigen::Quaternionf> rotations;  // optional, axes of `scales`
  std::vector<float> opacities;               // optional, activated 0..1
  size_t size() const { return means.size(); }
  // Throws nsl::Error naming the array whose size is wrong or the first non-finite mean.
  void Validate() const;
};

struct MapSnapshot {
  uint64_t version = 0;
  std::vector<int> keyframe_frames;  // frame indices of the keyframes it holds, oldest first
  std::vector<SE3> keyframe_poses;   // their world_from_cam
  GaussianSet gaussians;
};

class MapTarget {
 public:
  virtual ~MapTarget() = default;
  // The latest published snapshot (never null; version 0 and empty before the first keyframe).
  virtual std::shared_ptr<const MapSnapshot> Snapshot() const = 0;
  virtual uint64_t Version() const = 0;
};

// The interim map: each keyframe's depth becomes Gaussians (one per downsampled point, covariance
// from its k neighbours: MapOptions), and the snapshot is the union of the latest `window`
// keyframes, deduplicated on a target_voxel grid with the newest keyframe first. All keyframes are
// kept for export (ToGaussianSet).
class KeyframeGaussianMap : public MapTarget {
 public:
  KeyframeGaussianMap(const MapOptions& options, int window, ThreadPool* pool);

  // Adds a keyframe and publishes a new snapshot. rgb may be null. Thread-safe against readers.
  void AddKeyframe(int frame_index, const DepthImage& depth, const ImageRgb8* rgb,
                   const PinholeCamera& camera, const SE3& world_from_cam);

  std::shared_ptr<const MapSnapshot> Snapshot() const override;
  uint64_t Version() const override;
  int num_keyframes() const;
  // Every keyframe's Gaussians in the world frame, deduplicated like a snapshot, for export.
  GaussianSet AllGaussians() const;

 private:
  struct Keyframe {
    int frame = 0;
    SE3 world_from_cam;
    PreparedCloud world;  // Gaussians in the world frame
  };
  // Union of keyframes_[first..], newest first, one Gaussian per target voxel. Needs write_mutex_.
  GaussianSet Merge(size_t first) const;
  MapOptions options_;
  int window_;
  ThreadPool* pool_;
  mutable std::mutex write_mutex_;  // serialises writers (and AllGaussians)
  std::vector<Keyframe> keyframes_;
  mutable std::mutex snapshot_mutex_;  // guards only the pointer swap
  std::shared_ptr<const MapSnapshot> snapshot_;
};

}  // namespace nsl::tracking
