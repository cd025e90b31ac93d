#include "nslslam/pipeline/pipeline.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/pipeline/decoder_source.h"
#include "nslslam/pipeline/optimized_gaussian_map.h"
#include "nslslam/pipeline/run_report.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::pipeline {
namespace {

class PipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    synth::SynthOptions o;
    o.preset = "office1";
    o.frames = 16;
    o.width = 212;
    o.height = 120;
    ThreadPool pool(2);
    synth::Synthesize(o, *dir_ / "seq", pool);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static test::TempDir* dir_;
};
test::TempDir* PipelineTest::dir_ = nullptr;

// A depth source that blanks some frames (a decoder that failed, a covered lens).
class BlankingSource : public DepthSource {
 public:
  explicit BlankingSource(std::vector<int> blank) : blank_(std::move(blank)) {}
  std::string name() const override { return "blanking"; }
  unsigned parts() const override { return io::kDepthGt; }
  DepthImage Depth(const io::Frame& f) override {
    for (int b : blank_)
      if (b == f.index) return DepthImage(f.depth_gt.width(), f.depth_gt.height(), 0.0f);
    return f.depth_gt;
  }

 private:
  std::vector<int> blank_;
};

TEST_F(PipelineTest, RegistryHasBuiltinsAndExplainsMissingDecoders) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(1);
  DepthSourceRegistry reg = DepthSourceRegistry::WithBuiltins();
  EXPECT_EQ(reg.Names(), (std::vector<std::string>{"gt", "sensor"}));
  EXPECT_EQ(reg.Create("gt", seq, pool)->name(), "gt");
  test::ExpectErrorContaining([&] { reg.Create("sgm", seq, pool); },
                              {"'sgm'", "not built in this build", "nslslam::depth"});
  test::ExpectErrorContaining([&] { reg.Create("sensor", seq, pool); }, {"sensor_depth"});
  // The application registers the decoders: then "sgm" decodes the IR images.
  RegisterDecoderSources(&reg, depth::DepthOptions{});
  const io::Frame f = seq.Load(0, reg.Create("sgm", seq, pool)->parts() | io::kDepthGt);
  const DepthImage d = reg.Create("sgm", seq, pool)->Depth(f);
  size_t valid = 0, close = 0;
  for (size_t k = 0; k < d.size(); ++k) {
    if (d.data()[k] <= 0 || f.depth_gt.data()[k] <= 0) continue;
    ++valid;
    close += std::abs(d.data()[k] - f.depth_gt.data()[k]) <
             0.1f * f.depth_gt.data()[k];  // 212x120: ~6 px disparities
  }
  EXPECT_GT(valid, d.size() / 2);
  EXPECT_GT(close, valid * 8 / 10);
  test::ExpectErrorContaining([&] { reg.Create("magic", seq, pool); }, {"unknown", "magic"});
  reg.Register("blanking", "test", [](const io::Sequence&, ThreadPool&) {
    return std::make_unique<BlankingSource>(std::vector<int>{});
  });
  EXPECT_TRUE(reg.Has("blanking"));
}

TEST_F(PipelineTest, LostFramesAreReportedAndThePipelineContinues) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  BlankingSource src({6, 7});
  PipelineConfig cfg;
  int callbacks = 0;
  PipelineCallbacks cb;
  cb.on_frame = [&](const tracking::TrackingResult&) { ++callbacks; };
  const PipelineResult r = RunPipeline(seq, src, cfg, pool, cb);
  EXPECT_EQ(callbacks, seq.size());
  ASSERT_EQ(r.trajectory.size(), static_cast<size_t>(seq.size()));
  EXPECT_EQ(r.lost_frames, 2);
  EXPECT_EQ(r.frames[6].status, tracking::TrackingStatus::kLost);
  EXPECT_EQ(r.frames[7].status, tracking::TrackingStatus::kLost);
  EXPECT_EQ(r.frames[8].status, tracking::TrackingStatus::kOk) << r.frames[8].lost_detail;
  EXPECT_TRUE(r.frames[8].relocalized);
  const RunMetrics m = EvaluateRun(seq, r, eval::AteOptions(), eval::ReconOptions(), pool);
  EXPECT_EQ(m.lost_frame_indices, (std::vector<int>{6, 7}));
  EXPECT_EQ(m.status_counts.at("lost"), 2);
  EXPECT_TRUE(m.has_groundtruth);
  EXPECT_LT(m.ate_first_frame.rmse, 0.02);
  EXPECT_TRUE(m.has_scene);
  EXPECT_GT(m.recon.precision, 0.9);
  const io::GaussianCloud g = gsmap::ToGaussianCloud(r.gaussians);
  EXPECT_EQ(g.size(), r.gaussians.size());
  EXPECT_GT(g.size(), 100u);
}

// A keyframe is in the tracking target the moment it is queued, before the mapper thread seeds it.
TEST_F(PipelineTest, QueuedKeyframesAreInTheTargetAtOnce) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  gsmap::MapperOptions mo;
  mo.async = true;
  gsmap::MapOptions map_options;
  map_options.target_voxel = 0.1;  // coarse enough to thin this small map
  OptimizedGaussianMap target(map_options, mo, tracking::DepthMapOptions{}, 30, 1e-3, &pool);
  EXPECT_EQ(target.Snapshot()->gaussians.size(), 0u);
  const io::Frame f = seq.Load(0, io::kRgb | io::kDepthGt);
  target.InsertKeyframe({0, &f.depth_gt, &f.rgb, seq.rig.rgb, *seq.GroundTruthPose(0)});
  const auto snap = target.Snapshot();
  EXPECT_GT(snap->gaussians.size(), 100u);
  EXPECT_EQ(snap->gaussians.covariances.size(), snap->gaussians.size());
  EXPECT_EQ(snap->keyframe_frames, std::vector<int>{0});
  target.Finish();
  // The mapper's own Gaussians replaced the interim ones.
  EXPECT_EQ(target.pending_keyframes(), 0);
  EXPECT_EQ(target.Snapshot()->keyframe_frames, std::vector<int>{0});
  // ...thinned to the target voxel: one keyframe, so every Gaussian is visible.
  const gsmap::GaussianParams& p = target.map().params();
  const std::vector<char> thinned =
      gsmap::ThinOnVoxels(p, std::vector<char>(p.size(), 1), map_options.target_voxel);
  EXPECT_EQ(target.Snapshot()->gaussians.size(),
            static_cast<size_t>(std::count(thinned.begin(), thinned.end(), 1)));
  EXPECT_LT(target.Snapshot()->gaussians.size(), p.size());
  EXPECT_GT(target.Version(), snap->version);
}

// Tracking on the calling thread against snapshots the asynchronous mapper publishes from its own
// thread (the configuration the ThreadSanitizer build checks).
TEST_F(PipelineTest, TrackingAgainstTheAsyncMapperRunsConcurrently) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  DepthSourceRegistry reg = DepthSourceRegistry::WithBuiltins();
  const auto src = reg.Create("gt", seq, pool);
  PipelineConfig cfg;
  cfg.mapping.enabled = true;
  cfg.mapper.async = true;
  cfg.mapper.threads = 2;
  cfg.mapper.final_steps = 5;
  cfg.tracker.keyframes.mapping_interval = 4;
  std::vector<uint64_t> versions;
  PipelineCallbacks cb;
  cb.on_frame = [&](const tracking::TrackingResult& t) { versions.push_back(t.map_version); };
  const PipelineResult r = RunPipeline(seq, *src, cfg, pool, cb);
  ASSERT_EQ(r.frames.size(), static_cast<size_t>(seq.size()));
  EXPECT_EQ(r.lost_frames, 0);
  EXPECT_EQ(r.map_kind, MapKind::kOptimizedGaussians);
  ASSERT_TRUE(r.map_quality.has_value());
  EXPECT_GT(r.map_quality->steps, 0u);
  EXPECT_GT(r.gaussians.size(), 100u);
  EXPECT_GE(r.map_quality->keyframes, 4);
  // Tracking saw the map grow: later frames register against newer published versions.
  ASSERT_FALSE(versions.empty());
  EXPECT_GT(versions.back(), versions.front());
  const RunMetrics m = EvaluateRun(seq, r, eval::AteOptions(), eval::ReconOptions(), pool);
  EXPECT_LT(m.ate_first_frame.rmse, 0.03);
}

}  // namespace
}  // namespace nsl::pipeline
