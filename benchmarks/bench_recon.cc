// Reconstruction micro-benchmark: one 848x480 depth frame of a room corner (two walls and a
// floor, 1.5-4 m away) fused into the voxel cloud per iteration, the camera moving 1 cm and 0.5
// degrees a frame, as in a hand-held run; a new cloud every 30 frames (a backend segment).
#include <benchmark/benchmark.h>

#include <cmath>

#include "nslslam/recon/depth_fusion.h"

namespace {

using nsl::DepthImage;
using nsl::PinholeCamera;
using nsl::SE3;

DepthImage RoomCorner(const PinholeCamera& cam) {
  DepthImage depth(cam.width, cam.height);
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const double rx = (x - cam.cx) / cam.fx, ry = (y - cam.cy) / cam.fy;
      // Walls at x = +-2 m and z = 4 m, a floor at y = 1.2 m: the nearest along the ray.
      double z = 4.0;
      if (rx > 1e-6) z = std::min(z, 2.0 / rx);
      if (rx < -1e-6) z = std::min(z, -2.0 / rx);
      if (ry > 1e-6) z = std::min(z, 1.2 / ry);
      depth(x, y) = static_cast<float>(z);
    }
  return depth;
}

void BM_VoxelCloudAddFrame(benchmark::State& state) {
  const PinholeCamera cam(550, 550, 423.5, 239.5, 848, 480);
  const DepthImage depth = RoomCorner(cam);
  nsl::recon::FusionOptions o;
  o.stride = static_cast<int>(state.range(0));
  nsl::recon::VoxelCloud cloud(o);
  int frame = 0;
  for (auto _ : state) {
    if (frame % 30 == 0) cloud = nsl::recon::VoxelCloud(o);
    const double a = 0.5 * M_PI / 180 * frame;
    const SE3 world_from_cam(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(),
                             Eigen::Vector3d(0.01 * frame, 0, 0));
    cloud.AddFrame(depth, nullptr, cam, world_from_cam);
    benchmark::DoNotOptimize(cloud.size());
    ++frame;
  }
  state.SetItemsProcessed(state.iterations() * cam.width * cam.height / (o.stride * o.stride));
}
BENCHMARK(BM_VoxelCloudAddFrame)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
