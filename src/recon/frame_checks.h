#pragma once
// The checks of a frame handed to a reconstruction (the voxel cloud, the TSDF mesh); `what` names
// the one that refuses it.

#include "nslslam/core/camera.h"
#include "nslslam/core/error.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl::recon {

inline void RequireFrameInput(const char* what, const DepthImage& depth, const ImageRgb8* rgb,
                              const PinholeCamera& cam, const SE3& world_from_cam) {
  Require(depth.SameSize(cam.width, cam.height), what, ": depth is ", depth.width(), "x",
          depth.height(), ", camera is ", cam.width, "x", cam.height);
  Require(rgb == nullptr || rgb->SameSize(depth), what, ": colour and depth sizes differ");
  Require(world_from_cam.AllFinite(), what, ": pose is not finite");
}

}  // namespace nsl::recon
