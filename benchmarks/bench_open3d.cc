// Open3D's RegistrationGeneralizedICP on the same clouds, covariances and gating schedule as
// bench_tracking's BM_AlignOnly / BM_SourcePrepPlusAlign (benchmark-only optional dependency:
// Debian libopen3d-dev). Open3D runs one registration per gate, coarse to fine, 30 iterations
// at most each, with our normalised covariances (so only the solver and its KD-tree differ), and
// separately with its own covariance estimation (k = 10 neighbours, as ours).

#include <benchmark/benchmark.h>

#include <open3d/Open3D.h>

#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/gicp.h"
#include "tracking/scene_util.h"

namespace nsl::tracking {
namespace {

const PinholeCamera kCam(552, 552, 423.5, 239.5, 848, 480);

struct Clouds {
  PreparedCloud src, tgt;
  SE3 pose_b;
};

Clouds Make(int src_points, int tgt_points);

const Clouds& Data(int src_points, int tgt_points) {
  static const Clouds small = [] { return Make(4000, 25000); }();
  static const Clouds large = [] { return Make(16000, 100000); }();
  return src_points > 8000 || tgt_points > 50000 ? large : small;
}

Clouds Make(int src_points, int tgt_points) {
  const test::BoxScene scene;
  Clouds c;
  c.pose_b = SE3::Exp((Vec6() << 0.02, -0.04, 0.015, 0.04, -0.03, 0.03).finished());
  DepthImage da, db;
  scene.Render(kCam, SE3(), &da);
  scene.Render(kCam, c.pose_b, &db);
  ThreadPool pool(2);
  CloudOptions so;
  so.pixel_stride = 4;
  so.voxel_size = src_points > 8000 ? 0.025 : 0.05;
  so.max_points = src_points;
  c.src = PrepareDepthCloud(db, nullptr, kCam, so, &pool);
  CloudOptions to;
  to.pixel_stride = 1;
  to.voxel_size = tgt_points > 50000 ? 0.008 : 0.016;
  to.max_points = tgt_points;
  c.tgt = PrepareDepthCloud(da, nullptr, kCam, to, &pool);
  return c;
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
          *src, *tgt, g, T, open3d::pipelines::registration::TransformationEstimationForGeneralizedICP(),
          open3d::pipelines::registration::ICPConvergenceCriteria(1e-6, 1e-6, 30));
      T = r.transformation_;
    }
    benchmark::DoNotOptimize(T);
  }
  const SE3 err = c.pose_b.Inverse() * SE3::FromMatrix(T);
  state.counters["source_pts"] = static_cast<double>(c.src.size());
  state.counters["target_pts"] = static_cast<double>(c.tgt.size());
  state.counters["err_mm"] = err.TranslationNorm() * 1e3;
  state.counters["err_deg"] = err.AngleRad() * 180 / M_PI;
}

void BM_Open3dGicpSharedCov(benchmark::State& s) { BM_Open3dGicp(s, false); }
void BM_Open3dGicpOwnCov(benchmark::State& s) { BM_Open3dGicp(s, true); }
BENCHMARK(BM_Open3dGicpSharedCov)->Args({4000, 25000})->Args({16000, 100000})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Open3dGicpOwnCov)->Args({4000, 25000})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace nsl::tracking

BENCHMARK_MAIN();
