#pragma once
// A trajectory: time-stamped poses world_from_cam, sorted by timestamp (seconds).

#include <vector>

#include "nslslam/core/se3.h"

namespace nsl {

struct StampedPose {
  double timestamp = 0.0;
  SE3 world_from_cam;
};

using Trajectory = std::vector<StampedPose>;

}  // namespace nsl
