#pragma once
// The optimised Gaussian map (gsmap) as the tracking target: a tracking::MapTarget whose
// snapshots are built on the mapper's thread from the Gaussians of the latest keyframes (means,
// covariances R diag(s^2) R^T normalised as tracking expects) and swapped in under a short lock.

#include <memory>
#include <mutex>

#include "nslslam/gsmap/mapper.h"
#include "nslslam/tracking/map_target.h"

namespace nsl::pipeline {

// The map's Gaussians owned by keyframes >= first_keyframe, with covariances normalised as
// tracking expects.
tracking::GaussianSet MapGaussians(const gsmap::GaussianMap& map, double eigen_floor,
                                   int first_keyframe = 0);

class GsMapTarget : public tracking::MapTarget {
 public:
  GsMapTarget(const gsmap::MapOptions& map, const gsmap::MapperOptions& mapper, int window,
              double eigen_floor);

  // Queues a keyframe for the mapper (rgb is required: the map is photometric).
  void AddKeyframe(int frame_index, const DepthImage& depth, const ImageRgb8& rgb,
                   const PinholeCamera& camera, const SE3& world_from_cam);
  std::shared_ptr<const tracking::MapSnapshot> Snapshot() const override;
  uint64_t Version() const override;
  // Drains the mapper and runs its final steps; the map is readable afterwards.
  void Finish();
  const gsmap::GaussianMap& map() const { return mapper_->map(); }

 private:
  void Build(const gsmap::GaussianMap& map, uint64_t version);
  int window_;
  float eigen_floor_;
  mutable std::mutex mutex_;
  std::shared_ptr<const tracking::MapSnapshot> snapshot_;
  std::unique_ptr<gsmap::Mapper> mapper_;  // last: its thread uses the members above
};

}  // namespace nsl::pipeline
