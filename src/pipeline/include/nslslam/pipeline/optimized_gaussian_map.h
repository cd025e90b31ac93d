#pragma once
// The optimised 3D Gaussian map (gsmap) as a Map (core/map.h): its snapshots hold the Gaussians
// the latest keyframes see (GaussianMap::TargetSelection: at most one per voxel of
// MapOptions::target_voxel, covariances normalised as tracking expects), built on the mapper's
// thread and swapped in under a short lock.
//
// The mapper runs behind tracking: a keyframe inserted now is seeded into the map only when the
// mapper thread gets to it (after the optimisation step in progress). So that tracking never
// registers against a map that lacks the keyframe it just asked for, each inserted keyframe also
// enters the snapshot at once as interim Gaussians (its own depth points with neighbour
// covariances, as tracking::DepthKeyframeMap builds them); they leave the snapshot when the
// mapper publishes a map that contains that keyframe's optimised Gaussians.

#include <memory>
#include <mutex>
#include <vector>

#include "nslslam/core/map.h"
#include "nslslam/gsmap/mapper.h"
#include "nslslam/tracking/cloud.h"
#include "nslslam/tracking/options.h"

namespace nsl::pipeline {

class OptimizedGaussianMap : public Map {
 public:
  // interim: how an inserted keyframe's depth becomes interim Gaussians (tracking.map);
  // window: keyframes in the tracking target; pool: used by InsertKeyframe on the caller's thread.
  OptimizedGaussianMap(const gsmap::MapOptions& map, const gsmap::MapperOptions& mapper,
                       const tracking::DepthMapOptions& interim, int window, double eigen_floor,
                       ThreadPool* pool);

  // Queues the keyframe for the mapper (rgb is required: the map is photometric).
  void InsertKeyframe(const KeyframeInput& keyframe) override;
  std::shared_ptr<const MapSnapshot> Snapshot() const override;
  // Queues the corrected poses for the mapper, which applies MapOptions::feedback to them.
  void CorrectKeyframePoses(const std::vector<KeyframePose>& corrected) override;
  MapStatistics Statistics() const override;
  // Drains the mapper and runs its final steps; the map is readable afterwards.
  void Finish() override;
  GaussianSet Gaussians() const override;  // after Finish
  // PSNR / SSIM / depth L1 at the keyframes that still hold images; with ground truth also the
  // rendered depth's error next to the input depth's. After Finish.
  std::optional<MapQuality> Quality(const GroundTruthDepth& ground_truth,
                                    ThreadPool& pool) const override;
  const char* name() const override { return "optimised Gaussian map"; }

  const gsmap::GaussianMap& map() const { return mapper_->map(); }  // after Finish
  // Keyframes queued but not yet in a map the mapper published (for tests and diagnostics).
  int pending_keyframes() const;

 private:
  struct Pending {
    int frame = 0;
    SE3 world_from_cam;
    tracking::PreparedCloud world;  // its depth points with neighbour covariances, world frame
  };
  void Build(const gsmap::GaussianMap& map);
  void PublishLocked();  // needs mutex_: optimised part + pending keyframes -> snapshot_

  tracking::DepthMapOptions interim_;
  int window_;
  float eigen_floor_;
  ThreadPool* pool_;
  mutable std::mutex mutex_;  // guards everything below except mapper_
  uint64_t version_ = 0;
  std::shared_ptr<const MapSnapshot> optimized_;  // the mapper's latest, version unset
  std::vector<int> integrated_;                   // frames the mapper has seeded
  std::vector<Pending> pending_;
  std::vector<int> keyframe_ids_;  // mapper keyframe id by insertion order -> frame (caller)
  std::shared_ptr<const MapSnapshot> snapshot_;
  std::unique_ptr<gsmap::Mapper> mapper_;  // last: its thread uses the members above
};

}  // namespace nsl::pipeline
