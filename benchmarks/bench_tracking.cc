// Micro-benchmarks of tracking: source preparation from an 848x480 depth frame (downsampling,
// k-NN, covariances) and GICP of ~4k source points against a prepared ~25k-Gaussian target, on 2
// threads (the 8 ms bar), plus ~16k vs ~100k, target preparation, ORB extraction and
// matching. Clouds: benchmarks/tracking_clouds.h (the analytic box room, 6 cm / 3 deg of motion,
// identity start, no motion model). The CPU column is the whole process's CPU time (all threads).
// err_mm / err_deg: the final pose against the true one (bench_open3d reports the same).

#include <benchmark/benchmark.h>

#include "nslslam/tracking/anchors.h"
#include "nslslam/tracking/gicp.h"
#include "tracking_clouds.h"

namespace nsl::tracking {
namespace {

using bench::kCam;
using bench::TestFrames;

void PrepPlusAlign(benchmark::State& state, bool include_prep) {
  const int src_points = static_cast<int>(state.range(0));
  const int tgt_points = static_cast<int>(state.range(1));
  ThreadPool pool(2);
  GicpOptions go;
  AlignOptions ao;
  ao.gates = go.Gates(false);
  const PreparedTarget target(bench::Snapshot(bench::TargetCloud(tgt_points, pool)), ao.gates);
  PreparedCloud src = bench::SourceCloud(src_points, pool);
  GicpResult r;
  for (auto _ : state) {
    if (include_prep) src = bench::SourceCloud(src_points, pool);
    r = AlignGicp(src, target, {}, SE3(), go, ao, &pool);
    benchmark::DoNotOptimize(r);
  }
  const SE3 err = TestFrames().pose_b.Inverse() * r.world_from_source;
  state.counters["source_pts"] = static_cast<double>(src.size());
  state.counters["target_pts"] = static_cast<double>(target.gaussians().size());
  state.counters["iterations"] = r.iterations;
  state.counters["err_mm"] = err.TranslationNorm() * 1e3;
  state.counters["err_deg"] = err.AngleRad() * 180 / M_PI;
}

void BM_SourcePrepPlusAlign(benchmark::State& s) { PrepPlusAlign(s, true); }
void BM_AlignOnly(benchmark::State& s) { PrepPlusAlign(s, false); }
BENCHMARK(BM_SourcePrepPlusAlign)
    ->Args({4000, 25000})
    ->Args({16000, 100000})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AlignOnly)
    ->Args({4000, 25000})
    ->Args({16000, 100000})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

void BM_SourcePrep(benchmark::State& state) {
  ThreadPool pool(2);
  size_t n = 0;
  for (auto _ : state) n = bench::SourceCloud(4000, pool).size();
  state.counters["source_pts"] = static_cast<double>(n);
}
BENCHMARK(BM_SourcePrep)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_TargetPrepare(benchmark::State& state) {
  ThreadPool pool(2);
  const auto snap = bench::Snapshot(bench::TargetCloud(25000, pool));
  GicpOptions go;
  for (auto _ : state) benchmark::DoNotOptimize(PreparedTarget(snap, go.Gates(true)));
  state.counters["target_pts"] = static_cast<double>(snap->gaussians.size());
}
BENCHMARK(BM_TargetPrepare)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_FeatureExtract(benchmark::State& state, tracking::Detector detector) {
  AnchorOptions o;
  o.detector = detector;
  FeatureExtractor fx(o);
  size_t n = 0;
  for (auto _ : state) n = fx.Extract(TestFrames().ca, TestFrames().da, kCam).size();
  state.counters["features"] = static_cast<double>(n);
}
BENCHMARK_CAPTURE(BM_FeatureExtract, orb, tracking::Detector::kOrb)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FeatureExtract, akaze, tracking::Detector::kAkaze)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FeatureExtract, sift, tracking::Detector::kSift)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// ORB features of one frame matched against another's (ratio test + mutual check), 2 threads.
void BM_OrbMatch(benchmark::State& state) {
  ThreadPool pool(2);
  AnchorOptions o;
  FeatureExtractor fx(o);
  const FeatureSet a = fx.Extract(TestFrames().ca, TestFrames().da, kCam);
  // The same image shifted by a few pixels stands in for a second view.
  ImageRgb8 cb(TestFrames().ca.width(), TestFrames().ca.height());
  for (int y = 0; y < cb.height(); ++y)
    for (int x = 0; x < cb.width(); ++x)
      cb(x, y) = TestFrames().ca(std::min(cb.width() - 1, x + 5), y);
  const FeatureSet b = fx.Extract(cb, TestFrames().da, kCam);
  size_t n = 0;
  for (auto _ : state) n = MatchFeatures(b, a, o.ratio, o.mutual, &pool).size();
  state.counters["features"] = static_cast<double>(a.size());
  state.counters["matches"] = static_cast<double>(n);
}
BENCHMARK(BM_OrbMatch)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace nsl::tracking

BENCHMARK_MAIN();
