// The window bundle adjustment's solve on a problem shaped like the backend's on 7-Scenes (36
// keyframes of which the 16 older ones are fixed, landmarks seen by 6 consecutive keyframes each,
// reprojection and range factors, odometry between consecutive keyframes), 5 iterations as
// backend.window_iterations. Argument: the landmarks (backend.window_max_landmarks).
#include <benchmark/benchmark.h>

#include <random>

#include "nslslam/backend/bundle_adjustment.h"

namespace nsl::backend {
namespace {

BaProblem WindowProblem(int landmarks) {
  const PinholeCamera cam(585, 585, 320, 240, 640, 480);
  const int keyframes = 36, fixed = 16, track = 6;
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 1);
  BaProblem p;
  p.camera = cam;
  std::vector<SE3> truth;
  for (int k = 0; k < keyframes; ++k) {
    const double s = 0.1 * k;
    truth.push_back(SE3(so3::Exp(Vec3(0.02 * std::sin(s), 0.3 * s, 0.01 * s)),
                        Vec3(0.25 * s, 0.03 * std::sin(2 * s), 0.05 * s)));
    Vec6 d;
    for (int i = 0; i < 6; ++i) d[i] = (k < fixed ? 0 : 0.005) * n(rng);
    p.poses.push_back(SE3::Exp(d) * truth.back());
    p.fixed.push_back(k < fixed);
  }
  for (int j = 0; j < landmarks; ++j) {
    // Seen first by keyframe `first`, at 1.5-4 m in front of it.
    const int first = j % (keyframes - track + 1);
    const Vec2 px(20 + 600 * (n(rng) * 0.2 + 0.5), 20 + 440 * (n(rng) * 0.2 + 0.5));
    const double z = 1.5 + 2.5 * std::abs(n(rng)) / 2;
    const Vec3 ray((px.x() - cam.cx) / cam.fx, (px.y() - cam.cy) / cam.fy, 1.0);
    const Vec3 L = truth[static_cast<size_t>(first)] * (z * ray);
    p.landmarks.push_back(L + 0.01 * Vec3(n(rng), n(rng), n(rng)));
    for (int k = first; k < first + track; ++k) {
      const Vec3 c = truth[static_cast<size_t>(k)].Inverse() * L;
      if (c.z() < 0.3) continue;
      BaObservation o;
      o.keyframe = k;
      o.landmark = j;
      o.pixel = cam.Project(c) + 0.7 * Vec2(n(rng), n(rng));
      o.range = c.norm() * (1 + 0.003 * n(rng));
      p.observations.push_back(o);
    }
  }
  for (int k = fixed - 1; k + 1 < keyframes; ++k) {
    BaRelativePose r;
    r.i = k;
    r.j = k + 1;
    r.i_from_j = truth[static_cast<size_t>(k)].Inverse() * truth[static_cast<size_t>(k + 1)];
    r.sqrt_information.diagonal() << Vec3::Constant(200), Vec3::Constant(100);
    p.relative_poses.push_back(r);
  }
  return p;
}

void BM_WindowBundleAdjustment(benchmark::State& state) {
  const BaProblem p = WindowProblem(static_cast<int>(state.range(0)));
  BaOptions o;
  o.max_iterations = 5;
  for (auto _ : state) benchmark::DoNotOptimize(SolveBundleAdjustment(p, o));
  state.counters["observations"] = static_cast<double>(p.observations.size());
}
BENCHMARK(BM_WindowBundleAdjustment)->Arg(400)->Arg(600)->Arg(1200)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace nsl::backend

BENCHMARK_MAIN();
