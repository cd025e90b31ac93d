#pragma once
// The optimised Gaussian map (gsmap) as the tracking target: a tracking::MapTarget whose
// snapshots hold the Gaussians the latest keyframes see (GaussianMap::VisibleInLatestKeyframes),
// at most one per voxel of MapOptions::target_voxel (means, covariances R diag(s^2) R^T normalised
// as tracking expects), built on the mapper's thread and swapped in under a short lock.
//
// The mapper runs behind tracking: a keyframe queued now is seeded into the map only when the
// mapper thread gets to it (after the optimisation step in progress). So that tracking never
// registers against a map that lacks the keyframe it just asked for, each queued keyframe also
// enters the snapshot at once as interim Gaussians (its own depth points with neighbour
// covariances, as tracking::KeyframeGaussianMap builds them); they leave the snapshot when the
// mapper publishes a map that contains that keyframe's optimised Gaussians.

#include <memory>
#include <mutex>
#include <vector>

#include "nslslam/gsmap/mapper.h"
#include "nslslam/tracking/map_target.h"

namespace nsl::pipeline {

// The map's Gaussians (those with a non-zero entry in `select`, or all), with covariances
// normalised as tracking expects.
tracking::GaussianSet MapGaussians(const gsmap::GaussianMap& map, double eigen_floor,
                                   const std::vector<char>* select = nullptr);

class GsMapTarget : public tracking::MapTarget {
 public:
  // interim: how a queued keyframe's depth becomes interim Gaussians (tracking's map options);
  // pool: used by AddKeyframe on the caller's thread.
  GsMapTarget(const gsmap::MapOptions& map, const gsmap::MapperOptions& mapper,
              const tracking::MapOptions& interim, int window, double eigen_floor,
              ThreadPool* pool);

  // Queues a keyframe for the mapper (rgb is required: the map is photometric) and publishes a
  // snapshot that includes it at once (as interim Gaussians until the mapper has seeded it).
  void AddKeyframe(int frame_index, const DepthImage& depth, const ImageRgb8& rgb,
                   const PinholeCamera& camera, const SE3& world_from_cam);
  std::shared_ptr<const tracking::MapSnapshot> Snapshot() const override;
  uint64_t Version() const override;
  // Drains the mapper and runs its final steps; the map is readable afterwards.
  void Finish();
  const gsmap::GaussianMap& map() const { return mapper_->map(); }
  gsmap::MapStats stats() const { return mapper_->stats(); }
  // Keyframes queued but not yet in a map the mapper published (for tests and diagnostics).
  int pending_keyframes() const;

 private:
  struct Pending {
    int frame = 0;
    SE3 world_from_cam;
    tracking::GaussianSet gaussians;  // world frame
  };
  void Build(const gsmap::GaussianMap& map);
  void PublishLocked();  // needs mutex_: optimised part + pending keyframes -> snapshot_

  tracking::MapOptions interim_;
  int window_;
  float eigen_floor_;
  ThreadPool* pool_;
  mutable std::mutex mutex_;  // guards everything below except mapper_
  uint64_t version_ = 0;
  std::shared_ptr<const tracking::MapSnapshot> optimized_;  // the mapper's latest, version unset
  std::vector<int> integrated_;                             // frames the mapper has seeded
  std::vector<Pending> pending_;
  std::shared_ptr<const tracking::MapSnapshot> snapshot_;
  std::unique_ptr<gsmap::Mapper> mapper_;  // last: its thread uses the members above
};

}  // namespace nsl::pipeline
