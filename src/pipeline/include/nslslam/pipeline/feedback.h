#pragma once
// The bookkeeping of backend feedback (backend.feedback soft | hard). After a backend solve that
// moved keyframes, the map's keyframes go to their poses along the backend and the tracker's world
// moves with the latest correction, so that tracking continues where the corrected map expects
// it. The backend and the reconstruction keep seeing the front end's odometry: the tracked poses
// with the corrections taken out again, continuous across each correction (the backend's
// relative-pose factors and a frame's pose relative to its keyframe stay the front end's).

#include <optional>
#include <vector>

#include "nslslam/backend/backend.h"
#include "nslslam/core/map.h"
#include "nslslam/core/se3.h"

namespace nsl::pipeline {

class FeedbackLedger {
 public:
  // Keyframes whose correction moves them less than min_m and min_deg stay where they are.
  FeedbackLedger(double min_m, double min_deg) : min_m_(min_m), min_deg_(min_deg) {}

  // The odometry of a pose tracked since the latest correction.
  SE3 Odometry(const SE3& tracked_world_from_cam) const {
    return odometry_from_world_ * tracked_world_from_cam;
  }
  // A keyframe the map was given at its tracked pose.
  void AddMapKeyframe(int frame, const SE3& tracked_world_from_cam);

  struct Correction {
    std::vector<KeyframePose> keyframes;  // the map keyframes that move, to their new poses
    SE3 new_world_from_old;               // how the tracker's world moves
  };
  // The correction a new state of the backend asks for (nullopt when `corrections` is the state
  // taken last, or older); last_frame and last_tracked: the latest tracked frame.
  std::optional<Correction> Take(const backend::KeyframeCorrections& corrections, int last_frame,
                                 const SE3& last_tracked);

 private:
  struct MapKeyframe {
    int frame = -1;
    SE3 odometry, world_from_cam;
  };
  double min_m_, min_deg_;
  std::vector<MapKeyframe> keyframes_;
  SE3 odometry_from_world_;  // identity until the first correction
  uint64_t version_ = 0;     // of the corrections taken last
};

}  // namespace nsl::pipeline
