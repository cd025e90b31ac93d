#pragma once
// The clouds shared by bench_tracking and bench_open3d: two 848x480 depth frames of the analytic
// box room (tests/tracking/scene_util.h) 6 cm / 3 deg apart, a source from frame b and a target
// (the "map") from frame a, at two sizes: ~4k source vs ~25k target Gaussians (the 8 ms
// case) and ~16k vs ~100k. Voxel sizes were chosen to land on those counts.

#include <memory>

#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/cloud.h"
#include "nslslam/tracking/gicp.h"
#include "tracking/scene_util.h"

namespace nsl::bench {

inline const PinholeCamera kCam(552, 552, 423.5, 239.5, 848, 480);

struct Frames {
  DepthImage da, db;
  ImageRgb8 ca;
  SE3 pose_b;  // world_from_cam of frame b; frame a is the world
  Frames() {
    const test::BoxScene scene;
    pose_b = SE3::Exp((Vec6() << 0.02, -0.04, 0.015, 0.04, -0.03, 0.03).finished());
    scene.Render(kCam, SE3(), &da, &ca);
    scene.Render(kCam, pose_b, &db);
  }
};

inline const Frames& TestFrames() {
  static const Frames f;  // built once, read-only afterwards
  return f;
}

inline bool Large(int src_points) { return src_points > 8000; }

// Source options: ~4000 points (stride 4, 4 cm voxels) or ~16000 (stride 2, 1.6 cm).
inline tracking::CloudOptions SourceOptions(int src_points) {
  tracking::CloudOptions o;
  o.pixel_stride = Large(src_points) ? 2 : 4;
  o.voxel_size = Large(src_points) ? 0.0158 : 0.04;
  o.max_points = src_points;
  return o;
}

// Target options: ~25000 Gaussians (1.3 cm voxels) or ~100000 (6.1 mm).
inline tracking::CloudOptions TargetOptions(int tgt_points) {
  tracking::CloudOptions o;
  o.pixel_stride = 1;
  o.voxel_size = tgt_points > 50000 ? 0.0061 : 0.013;
  o.max_points = tgt_points;
  return o;
}

inline tracking::PreparedCloud SourceCloud(int src_points, ThreadPool& pool) {
  return tracking::PrepareDepthCloud(TestFrames().db, nullptr, kCam, SourceOptions(src_points),
                                     &pool);
}

inline tracking::PreparedCloud TargetCloud(int tgt_points, ThreadPool& pool) {
  return tracking::PrepareDepthCloud(TestFrames().da, nullptr, kCam, TargetOptions(tgt_points),
                                     &pool);
}

inline std::shared_ptr<MapSnapshot> Snapshot(const tracking::PreparedCloud& c) {
  auto snap = std::make_shared<MapSnapshot>();
  snap->version = 1;
  snap->gaussians.means = c.points;
  snap->gaussians.covariances = c.covariances;
  return snap;
}

}  // namespace nsl::bench
