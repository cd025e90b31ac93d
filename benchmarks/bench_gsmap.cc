// Rasterizer forward + backward at 212x120 with 100k Gaussians on 2 threads (issue bar: median
// <= 40 ms), and the Gaussian-pixel evaluation throughput.

#include <benchmark/benchmark.h>

#include <random>

#include "nslslam/gsmap/rasterizer.h"

namespace nsl::gsmap {
namespace {

// Gaussians on the surfaces of a room seen by the camera: a back wall at 4 m, a floor, a side
// wall and a box, 1-2.5 cm in size, as a map built from keyframe depth would hold them.
GaussianParams RoomGaussians(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  GaussianParams g;
  for (int i = 0; i < n; ++i) {
    Vec3f p;
    const float r = u(rng);
    if (r < 0.45f)
      p = Vec3f(-3 + 6 * u(rng), -1.6f + 2.6f * u(rng), 4.0f);  // back wall
    else if (r < 0.75f)
      p = Vec3f(-3 + 6 * u(rng), 1.0f, 0.5f + 3.5f * u(rng));  // floor
    else if (r < 0.9f)
      p = Vec3f(-1.8f, -1.6f + 2.6f * u(rng), 0.5f + 3.5f * u(rng));
    else
      p = Vec3f(0.2f + 0.6f * u(rng), 0.3f + 0.7f * u(rng), 2.0f);  // a box face
    const float s = std::log(0.01f + 0.015f * u(rng));
    g.Append(p, Vec3f(s, s, std::log(0.004f)), Vec4f(1, 0.2f * u(rng), 0.2f * u(rng), 0),
             1.0f + 2.0f * u(rng), Vec3f(u(rng), u(rng), u(rng)));
  }
  return g;
}

RenderView BenchView() {
  RenderView view;
  view.camera = PinholeCamera(150, 150, 105.5, 59.5, 212, 120);
  return view;
}

// Gaussian-pixel evaluations (forward) per second of the measured time, and per iteration.
void SetEvalCounters(benchmark::State& state, uint64_t evals) {
  state.counters["gauss_px_evals_per_s"] =
      benchmark::Counter(static_cast<double>(evals), benchmark::Counter::kIsRate);
  state.counters["evals_per_frame"] =
      benchmark::Counter(static_cast<double>(evals), benchmark::Counter::kAvgIterations);
}

void BM_ForwardBackward212x120(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  ThreadPool pool(2);
  const GaussianParams g = RoomGaussians(n, 1);
  const RenderView view = BenchView();
  RasterOptions o;
  o.tile_size = static_cast<int>(state.range(1));
  Rasterizer r(o);
  Image<Vec3f> dc(212, 120, Vec3f(0.1f, -0.2f, 0.05f));
  ImageF32 dd(212, 120, 0.1f), da(212, 120, -0.05f);
  GaussianGrads grads;
  uint64_t evals = 0;
  for (auto _ : state) {
    r.Forward(g, view, pool);
    r.Backward(g, view, dc, dd, da, &grads, pool);
    evals += r.evaluations();
  }
  SetEvalCounters(state, evals);
}
BENCHMARK(BM_ForwardBackward212x120)
    ->Args({100000, 16})
    ->Args({100000, 8})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_Forward212x120(benchmark::State& state) {
  ThreadPool pool(2);
  const GaussianParams g = RoomGaussians(static_cast<int>(state.range(0)), 1);
  const RenderView view = BenchView();
  Rasterizer r;
  uint64_t evals = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(r.Forward(g, view, pool));
    evals += r.evaluations();
  }
  SetEvalCounters(state, evals);
}
BENCHMARK(BM_Forward212x120)->Arg(100000)->Unit(benchmark::kMillisecond)->UseRealTime();

// Backward alone (the forward pass it needs runs outside the timing).
void BM_Backward212x120(benchmark::State& state) {
  ThreadPool pool(2);
  const GaussianParams g = RoomGaussians(static_cast<int>(state.range(0)), 1);
  const RenderView view = BenchView();
  Rasterizer r;
  Image<Vec3f> dc(212, 120, Vec3f(0.1f, -0.2f, 0.05f));
  ImageF32 dd(212, 120, 0.1f), da(212, 120, -0.05f);
  GaussianGrads grads;
  for (auto _ : state) {
    state.PauseTiming();
    r.Forward(g, view, pool);
    state.ResumeTiming();
    r.Backward(g, view, dc, dd, da, &grads, pool);
  }
}
BENCHMARK(BM_Backward212x120)->Arg(100000)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace nsl::gsmap

BENCHMARK_MAIN();
