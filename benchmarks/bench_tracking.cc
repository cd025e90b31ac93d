// Micro-benchmarks of tracking: source preparation from an 848x480 depth frame (downsampling,
// k-NN, covariances) and GICP of ~4k source points against a prepared ~25k-Gaussian target, on 2
// threads (the 8 ms bar), plus 16k vs 100k, target preparation and ORB extraction.
// The scene is the analytic box room of the tracking tests; the motion between the frames is
// 6 cm / 3 deg, the initial guess the identity (no motion model).

#include <benchmark/benchmark.h>

#include "nslslam/tracking/anchors.h"
#include "nslslam/tracking/gicp.h"
#include "tracking/scene_util.h"

namespace nsl::tracking {
namespace {

const PinholeCamera kCam(552, 552, 423.5, 239.5, 848, 480);

struct Fixture {
  DepthImage da, db;
  ImageRgb8 ca;
  SE3 pose_b;
  explicit Fixture() {
    const test::BoxScene scene;
    pose_b = SE3::Exp((Vec6() << 0.02, -0.04, 0.015, 0.04, -0.03, 0.03).finished());
    scene.Render(kCam, SE3(), &da, &ca);
    scene.Render(kCam, pose_b, &db);
  }
};

const Fixture& Data() {
  static const Fixture f;  // built once, read-only afterwards
  return f;
}

CloudOptions SourceOpts(int points) {
  CloudOptions o;
  o.pixel_stride = 4;
  o.voxel_size = points > 8000 ? 0.025 : 0.05;
  o.max_points = points;
  return o;
}

std::shared_ptr<MapSnapshot> Target(int points, ThreadPool& pool) {
  CloudOptions o;
  o.pixel_stride = 1;
  o.voxel_size = points > 50000 ? 0.008 : 0.016;
  o.max_points = points;
  const PreparedCloud c = PrepareDepthCloud(Data().da, nullptr, kCam, o, &pool);
  auto snap = std::make_shared<MapSnapshot>();
  snap->version = 1;
  snap->gaussians.means = c.points;
  snap->gaussians.covariances = c.covariances;
  return snap;
}

void PrepPlusAlign(benchmark::State& state, bool include_prep) {
  const int src_points = static_cast<int>(state.range(0));
  const int tgt_points = static_cast<int>(state.range(1));
  ThreadPool pool(2);
  GicpOptions go;
  AlignOptions ao;
  ao.gates = go.Gates(false);
  const PreparedTarget target(Target(tgt_points, pool), ao.gates);
  PreparedCloud src = PrepareDepthCloud(Data().db, nullptr, kCam, SourceOpts(src_points), &pool);
  GicpResult r;
  for (auto _ : state) {
    if (include_prep) src = PrepareDepthCloud(Data().db, nullptr, kCam, SourceOpts(src_points), &pool);
    r = AlignGicp(src, target, {}, SE3(), go, ao, &pool);
    benchmark::DoNotOptimize(r);
  }
  const SE3 err = Data().pose_b.Inverse() * r.world_from_source;
  state.counters["source_pts"] = static_cast<double>(src.size());
  state.counters["target_pts"] = static_cast<double>(target.gaussians().size());
  state.counters["iterations"] = r.iterations;
  state.counters["err_mm"] = err.TranslationNorm() * 1e3;
  state.counters["err_deg"] = err.AngleRad() * 180 / M_PI;
}

void BM_SourcePrepPlusAlign(benchmark::State& s) { PrepPlusAlign(s, true); }
void BM_AlignOnly(benchmark::State& s) { PrepPlusAlign(s, false); }
BENCHMARK(BM_SourcePrepPlusAlign)->Args({4000, 25000})->Args({16000, 100000})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AlignOnly)->Args({4000, 25000})->Args({16000, 100000})->Unit(benchmark::kMillisecond);

void BM_SourcePrep(benchmark::State& state) {
  ThreadPool pool(2);
  size_t n = 0;
  for (auto _ : state) n = PrepareDepthCloud(Data().db, nullptr, kCam, SourceOpts(4000), &pool).size();
  state.counters["source_pts"] = static_cast<double>(n);
}
BENCHMARK(BM_SourcePrep)->Unit(benchmark::kMillisecond);

void BM_TargetPrepare(benchmark::State& state) {
  ThreadPool pool(2);
  const auto snap = Target(25000, pool);
  GicpOptions go;
  for (auto _ : state) benchmark::DoNotOptimize(PreparedTarget(snap, go.Gates(true)));
}
BENCHMARK(BM_TargetPrepare)->Unit(benchmark::kMillisecond);

void BM_FeatureExtract(benchmark::State& state, const char* detector) {
  AnchorOptions o;
  o.detector = detector;
  FeatureExtractor fx(o);
  size_t n = 0;
  for (auto _ : state) n = fx.Extract(Data().ca, Data().da, kCam).size();
  state.counters["features"] = static_cast<double>(n);
}
BENCHMARK_CAPTURE(BM_FeatureExtract, orb, "orb")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FeatureExtract, akaze, "akaze")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FeatureExtract, sift, "sift")->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace nsl::tracking

BENCHMARK_MAIN();
