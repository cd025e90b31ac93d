// Open3D's RegistrationGeneralizedICP on the same clouds (benchmarks/tracking_clouds.h),
// covariances and gating schedule as bench_tracking's BM_AlignOnly / BM_SourcePrepPlusAlign
// (benchmark-only optional dependency: Debian libopen3d-dev). Open3D runs one registration per
// gate, coarse to fine, 30 iterations at most each, with our normalised covariances (so only the
// solver and its KD-tree differ), and separately with its own covariance estimation (k = 10
// neighbours, as ours).

#include <benchmark/benchmark.h>

#include <open3d/Open3D.h>

#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/gicp.h"
#include "tracking_clouds.h"

namespace nsl::tracking {
namespace {

struct Clouds {
  PreparedCloud src, tgt;
};

Clouds Make(int src_points, int tgt_points) {
  ThreadPool pool(2);
  return Clouds{bench::SourceCloud(src_points, pool), bench::TargetCloud(tgt_points, pool)};
}

const Clouds& Data(int src_points, int tgt_points) {
  static const Clouds small = [] { return Make(4000, 25000); }();
  static const Clouds large = [] { return Make(16000, 100000); }();
  return bench::Large(src_points) || tgt_points > 50000 ? large : small;
}

std::shared_ptr<open3d::geometry::PointCloud> ToOpen3d(const PreparedCloud& c, bool with_cov) {
  auto pc = std::make_shared<open3d::geometry::PointCloud>();
  for (size_t i = 0; i < c.size(); ++i) {
    pc->points_.push_back(c.points[i].cast<double>());
    if (with_cov) pc->covariances_.push_back(c.covariances[i].cast<double>());
  }
  return pc;
}

void BM_Open3dGicp(benchmark::State& state, bool own_covariances) {
  const Clouds& c = Data(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const auto src = ToOpen3d(c.src, !own_covariances);
  const auto tgt = ToOpen3d(c.tgt, !own_covariances);
  if (own_covariances) tgt->EstimateCovariances(open3d::geometry::KDTreeSearchParamKNN(10));
  GicpOptions go;
  const std::vector<double> gates = go.Gates(false);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (auto _ : state) {
    if (own_covariances) {
      src->covariances_.clear();
      src->EstimateCovariances(open3d::geometry::KDTreeSearchParamKNN(10));
    }
    T = Eigen::Matrix4d::Identity();
    for (double g : gates) {
      const auto r = open3d::pipelines::registration::RegistrationGeneralizedICP(
          *src, *tgt, g, T,
          open3d::pipelines::registration::TransformationEstimationForGeneralizedICP(),
          open3d::pipelines::registration::ICPConvergenceCriteria(1e-6, 1e-6, 30));
      T = r.transformation_;
    }
    benchmark::DoNotOptimize(T);
  }
  const SE3 err = bench::TestFrames().pose_b.Inverse() * SE3::FromMatrix(T);
  state.counters["source_pts"] = static_cast<double>(c.src.size());
  state.counters["target_pts"] = static_cast<double>(c.tgt.size());
  state.counters["err_mm"] = err.TranslationNorm() * 1e3;
  state.counters["err_deg"] = err.AngleRad() * 180 / M_PI;
}

void BM_Open3dGicpSharedCov(benchmark::State& s) { BM_Open3dGicp(s, false); }
void BM_Open3dGicpOwnCov(benchmark::State& s) { BM_Open3dGicp(s, true); }
BENCHMARK(BM_Open3dGicpSharedCov)
    ->Args({4000, 25000})
    ->Args({16000, 100000})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Open3dGicpOwnCov)
    ->Args({4000, 25000})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace nsl::tracking

BENCHMARK_MAIN();
